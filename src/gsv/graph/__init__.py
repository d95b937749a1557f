"""Graphs of relationships and derivations along their paths."""

from ._derivation import Derivation, most_certain
from ._edge import Edge, Hop
from ._gsv import DEFAULT_MAX_PATHS, GSV, BasisGSV, CompositeGSV, Derivations
from ._search import shortest_path, simple_paths

__all__ = [
    "DEFAULT_MAX_PATHS",
    "GSV",
    "BasisGSV",
    "CompositeGSV",
    "Derivation",
    "Derivations",
    "Edge",
    "Hop",
    "most_certain",
    "shortest_path",
    "simple_paths",
]
