"""gsv: Graph State Variables (Bennett & Rasmussen, JPL Mission Data System, 2002).

Relative states are typed, invertible, transitive relationships on the directed edges of a graph
whose nodes are points of reference. An edge from ``A`` to ``B`` holds ``R_A_B``, the state of B
relative to A; ``R_A_C = R_A_B @ R_B_C`` and ``R_B_A = R_A_B.inv()``.

Layers, imports flowing one way: ``gsv.relations`` (the algebra) → ``gsv.timelines`` (state
variables, relationships over time) → ``gsv.graph`` (structure) → ``gsv.search`` (paths) →
``gsv.derive`` (derivations, arbitration, queries) → ``gsv.analysis`` (fusion, consistency) →
``gsv.api`` (the public graph classes) → ``gsv.io`` (readers and writers of real data, which
build those classes) → ``gsv.deploy`` → ``gsv.cli``. This module is the one public facade.
"""

from . import covariance, deploy, io, model, time  # gsv.covariance, .deploy, .io, .model, .time
from .analysis import ConsistencyReport, Fusion, Residual, compare, consistency_report, fuse
from .api import GSV, BasisGSV, CompositeGSV, ImplicitGSV
from .deploy import Deployment, ProxyGSV
from .derive import (
    Budget,
    Derivation,
    Derivations,
    budget,
    most_certain,
    native_available,
    native_enabled,
    use_native,
)
from .errors import (
    ArgumentTypeError,
    BatchShapeError,
    CallbackError,
    CovarianceError,
    GSVError,
    IndexOutOfRangeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    InvalidTimeError,
    InvalidValueError,
    NoAcceptableDerivationError,
    NonFiniteError,
    NoPathError,
    NotOnManifoldError,
    SearchBudgetError,
    ShapeError,
    TimelineBackwardError,
    TimelineForwardError,
    TimelineRangeError,
    TimeRequiredError,
    TopologyError,
    UnknownEdgeError,
    UnknownNodeError,
    UnsupportedOperationError,
    WriteAccessError,
)
from .graph import Edge, EdgeProvider, Hop
from .model import load_model
from .relations import (
    Gain,
    Link,
    Offset,
    Point,
    Relationship,
    RelationshipCore,
    Tensor,
    Transform,
    Traversability,
    Twist,
    Vector,
    Wrench,
    check_type,
)
from .timelines import (
    ChebyshevTimeline,
    ConstantRateRotation,
    ConstantTimeline,
    DerivedStateVariable,
    KeplerConic,
    LagrangeTimeline,
    MatrixTimeline,
    PiecewiseTimeline,
    PolynomialTimeline,
    ProxyStateVariable,
    SampledTimeline,
    StateVariable,
    Timeline,
    Writer,
)

__version__ = "0.1.0"

__all__ = [
    "GSV",
    "ArgumentTypeError",
    "BasisGSV",
    "BatchShapeError",
    "Budget",
    "CallbackError",
    "ChebyshevTimeline",
    "CompositeGSV",
    "ConsistencyReport",
    "ConstantRateRotation",
    "ConstantTimeline",
    "CovarianceError",
    "Deployment",
    "Derivation",
    "Derivations",
    "DerivedStateVariable",
    "Edge",
    "EdgeProvider",
    "Fusion",
    "GSVError",
    "Gain",
    "Hop",
    "ImplicitGSV",
    "IndexOutOfRangeError",
    "InvalidArgumentError",
    "InvalidRelationshipError",
    "InvalidTimeError",
    "InvalidValueError",
    "KeplerConic",
    "LagrangeTimeline",
    "Link",
    "MatrixTimeline",
    "NoAcceptableDerivationError",
    "NoPathError",
    "NonFiniteError",
    "NotOnManifoldError",
    "Offset",
    "PiecewiseTimeline",
    "Point",
    "PolynomialTimeline",
    "ProxyGSV",
    "ProxyStateVariable",
    "Relationship",
    "RelationshipCore",
    "Residual",
    "SampledTimeline",
    "SearchBudgetError",
    "ShapeError",
    "StateVariable",
    "Tensor",
    "TimeRequiredError",
    "Timeline",
    "TimelineBackwardError",
    "TimelineForwardError",
    "TimelineRangeError",
    "TopologyError",
    "Transform",
    "Traversability",
    "Twist",
    "UnknownEdgeError",
    "UnknownNodeError",
    "UnsupportedOperationError",
    "Vector",
    "Wrench",
    "WriteAccessError",
    "Writer",
    "__version__",
    "budget",
    "check_type",
    "compare",
    "consistency_report",
    "covariance",
    "deploy",
    "fuse",
    "io",
    "load_model",
    "model",
    "most_certain",
    "native_available",
    "native_enabled",
    "time",
    "use_native",
]


def _public_home() -> None:
    """Every exported class and function reports ``gsv`` as its module (reprs and tracebacks
    show ``gsv.BasisGSV``; pickles name the public path), as httpx does."""
    for name in __all__:
        obj = globals()[name]
        if callable(obj) and getattr(obj, "__module__", "").startswith("gsv."):
            obj.__module__ = "gsv"


_public_home()
