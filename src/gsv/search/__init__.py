"""Path search over graphs: simple paths (Yen), best-first search with hints, candidates.

Reads graphs only through :class:`gsv.graph.GraphView`.
"""

from ._best_first import PartialPath, SearchStats, best_first_paths, distances_to, fewest_hop_paths
from ._callbacks import bool_result, number_result, per_time_result
from ._candidates import DEFAULT_MAX_PATHS, PathCache, candidate_paths
from ._collect import take
from ._hints import (
    DEFAULT_SEARCH_BUDGET,
    HINTS,
    PathSource,
    check_hint_names,
    enumeration_budget,
    hinted_paths,
    nonempty,
)
from ._routes import best_route, best_routes
from ._simple import path_key, shortest_path, simple_paths, with_new_paths

__all__ = [
    "DEFAULT_MAX_PATHS",
    "DEFAULT_SEARCH_BUDGET",
    "HINTS",
    "PartialPath",
    "PathCache",
    "PathSource",
    "SearchStats",
    "best_first_paths",
    "best_route",
    "best_routes",
    "bool_result",
    "candidate_paths",
    "check_hint_names",
    "distances_to",
    "enumeration_budget",
    "fewest_hop_paths",
    "hinted_paths",
    "nonempty",
    "number_result",
    "path_key",
    "per_time_result",
    "shortest_path",
    "simple_paths",
    "take",
    "with_new_paths",
]
