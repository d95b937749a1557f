"""gsv: Graph State Variables (Bennett & Rasmussen, JPL Mission Data System, 2002).

Relative states are typed, invertible, transitive relationships on the directed edges of a graph
whose nodes are points of reference. An edge from ``A`` to ``B`` holds ``R_A_B``, the state of B
relative to A; ``R_A_C = R_A_B @ R_B_C`` and ``R_B_A = R_A_B.inv()``.

Layers, imports flowing one way: ``gsv.relations`` (the algebra) → ``gsv.timelines`` (state
variables) → ``gsv.graph`` (GSVs, derivations, arbitration).
"""

from .errors import (
    BatchShapeError,
    CovarianceError,
    GSVError,
    InvalidRelationshipError,
    InvalidTimeError,
    InvalidValueError,
    NoAcceptableDerivationError,
    NonFiniteError,
    NoPathError,
    NotOnManifoldError,
    ShapeError,
    TimelineBackwardError,
    TimelineForwardError,
    TimelineRangeError,
    TimeRequiredError,
    TopologyError,
    UnknownEdgeError,
    UnknownNodeError,
    WriteAccessError,
)
from .graph import (
    GSV,
    BasisGSV,
    CompositeGSV,
    Derivation,
    Derivations,
    Edge,
    Hop,
    most_certain,
)
from .relations import Link, Offset, Relationship, Transform
from .timelines import (
    ChebyshevTimeline,
    ConstantRateRotation,
    ConstantTimeline,
    DerivedStateVariable,
    KeplerConic,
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
    "BasisGSV",
    "BatchShapeError",
    "ChebyshevTimeline",
    "CompositeGSV",
    "ConstantRateRotation",
    "ConstantTimeline",
    "CovarianceError",
    "Derivation",
    "Derivations",
    "DerivedStateVariable",
    "Edge",
    "GSVError",
    "Hop",
    "InvalidRelationshipError",
    "InvalidTimeError",
    "InvalidValueError",
    "KeplerConic",
    "Link",
    "NoAcceptableDerivationError",
    "NoPathError",
    "NonFiniteError",
    "NotOnManifoldError",
    "Offset",
    "PiecewiseTimeline",
    "PolynomialTimeline",
    "ProxyStateVariable",
    "Relationship",
    "SampledTimeline",
    "ShapeError",
    "StateVariable",
    "TimeRequiredError",
    "Timeline",
    "TimelineBackwardError",
    "TimelineForwardError",
    "TimelineRangeError",
    "TopologyError",
    "Transform",
    "UnknownEdgeError",
    "UnknownNodeError",
    "WriteAccessError",
    "Writer",
    "__version__",
    "most_certain",
]
