"""Graphs of relationships and derivations along their paths."""

from ..relations import Point, Tensor, Vector
from ._analysis import (
    Budget,
    BudgetTerm,
    ConsistencyReport,
    Fusion,
    Residual,
    budget,
    compare,
    consistency_report,
    fundamental_cycles,
    fuse,
)
from ._derivation import Derivation, most_certain
from ._edge import Edge, Hop
from ._gsv import (
    CACHE_SIZE,
    DEFAULT_MAX_PATHS,
    DEFAULT_SEARCH_BUDGET,
    GSV,
    BasisGSV,
    CompositeGSV,
    Derivations,
)
from ._implicit import EdgeProvider, ImplicitGSV
from ._search import shortest_path, simple_paths

__all__ = [
    "CACHE_SIZE",
    "DEFAULT_MAX_PATHS",
    "DEFAULT_SEARCH_BUDGET",
    "GSV",
    "BasisGSV",
    "Budget",
    "BudgetTerm",
    "CompositeGSV",
    "ConsistencyReport",
    "Derivation",
    "Derivations",
    "Edge",
    "EdgeProvider",
    "Fusion",
    "Hop",
    "ImplicitGSV",
    "Point",
    "Residual",
    "Tensor",
    "Vector",
    "budget",
    "compare",
    "consistency_report",
    "fundamental_cycles",
    "fuse",
    "most_certain",
    "shortest_path",
    "simple_paths",
]
