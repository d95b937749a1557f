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
from .timelines import StateVariable

__version__ = "0.1.0"

__all__ = [
    "GSV",
    "BasisGSV",
    "BatchShapeError",
    "CompositeGSV",
    "CovarianceError",
    "Derivation",
    "Derivations",
    "Edge",
    "GSVError",
    "Hop",
    "InvalidRelationshipError",
    "InvalidTimeError",
    "InvalidValueError",
    "Link",
    "NoAcceptableDerivationError",
    "NoPathError",
    "NonFiniteError",
    "NotOnManifoldError",
    "Offset",
    "Relationship",
    "ShapeError",
    "StateVariable",
    "TimeRequiredError",
    "TimelineBackwardError",
    "TimelineForwardError",
    "TimelineRangeError",
    "TopologyError",
    "Transform",
    "UnknownEdgeError",
    "UnknownNodeError",
    "__version__",
    "most_certain",
]
