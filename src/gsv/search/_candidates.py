"""The candidate paths of a query without hints: simple paths, fewest hops first.

In a tree component the only path comes from the graph's spanning forest (no search); otherwise
only the blocks between the two nodes are searched (:func:`~gsv.search._blocks.chain_paths`: a
chain of bridges is its one path; else an A* enumeration with exact hop distances,
:func:`fewest_hop_paths`, complete after ``2**rank`` paths for the blocks' cycle rank, falling
back to Yen's algorithm, :func:`simple_paths`, on blocks full of dead ends). Path lists are
cached per node pair in a bounded LRU cache keyed by the graph's version, so they never go
stale.
"""

from __future__ import annotations

from typing import Any

from ..errors import SearchBudgetError
from ..graph import GraphView, Hop, LRUCache
from ._best_first import fewest_hop_paths
from ._blocks import blocks_known, chain_paths
from ._collect import take
from ._hints import DEFAULT_SEARCH_BUDGET, enumeration_budget
from ._simple import VisitBudget, search_adjacency, simple_paths

__all__ = ["DEFAULT_MAX_PATHS", "PathCache", "candidate_paths"]

#: Default bound on the number of candidate paths a query enumerates and evaluates.
DEFAULT_MAX_PATHS = 64

#: Expansions of the short whole-graph enumeration tried before a component's blocks are
#: computed (its exact hop-distance labels are bounded as well: 2048 nodes).
QUICK_EXPANSIONS = 256

#: (frm, to, max_paths, budget) -> (version key, paths, exhaustive)
PathCache = LRUCache[tuple[Any, Any, int, int], tuple[Any, list[tuple[Hop, ...]], bool]]


def candidate_paths(
    view: GraphView, frm: str, to: str, max_paths: int, cache: PathCache | None,
    budget: int = DEFAULT_SEARCH_BUDGET,
) -> tuple[list[tuple[Hop, ...]], bool]:
    """Up to ``max_paths`` simple paths from ``frm`` to ``to``, fewest hops first, and whether
    that is all of them (``cache`` None: neither read nor written, no forest shortcut, the blocks
    computed afresh). In an
    implicit graph (perhaps infinite) the searches expand at most ``budget`` nodes in all:
    :class:`~gsv.SearchBudgetError` when they found no path by then."""
    key = (frm, to, max_paths, budget)
    version = view._version_key()
    if cache is not None:
        hit = cache.get(key)
        if hit is not None and hit[0] == version:
            return hit[1], hit[2]
    if not view.relation_type.core.invertible and not getattr(view._adjacency(), "directed",
                                                              False):
        # a type without an inverse: its edges walked forward only (a path walking one
        # backwards would be unknown), Yen's algorithm over the forward adjacency
        visits = VisitBudget(budget)
        paths, exhaustive = take(simple_paths(search_adjacency(view), frm, to, budget=visits),
                                 max_paths)
        if visits.hit or visits.cut:
            exhaustive = False
        if cache is not None and view._version_key() == version:
            cache[key] = (version, paths, exhaustive)
        return paths, exhaustive
    tree = view._tree_path(frm, to) if cache is not None else None
    if tree is not None:
        found = [tree[0]] if tree[0] is not None else []
        if cache is not None:
            cache[key] = (version, found, True)
        return found, True
    adj = view._adjacency()
    if isinstance(adj, dict) and cache is not None and not blocks_known(view, frm):
        # the first query of a component since a change: a short enumeration bounded by the
        # component's cycle rank often completes at once (a loop the path crosses), where the
        # block structure would cost a search of the whole component
        rank = view._cycle_rank(frm)
        at_most = None if rank is None or rank > 30 else 2**rank
        quick = fewest_hop_paths(adj, frm, to, max_paths, QUICK_EXPANSIONS, at_most=at_most) \
            if at_most is not None else None
        if quick is not None and view._cycle_rank(frm) == rank \
                and view._version_key() == version:
            cache[key] = (version, *quick)
            return quick
    if isinstance(adj, dict):
        # only the blocks between frm and to hold paths (cached per version; afresh without
        # a cache, which it then bypasses)
        restricted = chain_paths(view, adj, frm, to, max_paths, enumeration_budget(max_paths),
                                 keep=cache is not None)
        if restricted is not None:
            if cache is not None:
                cache[key] = (version, *restricted)
            return restricted
    # a writer was busy, or an implicit graph (no blocks: it lists edges forward only)
    rank = view._cycle_rank(frm)
    at_most = None if rank is None or rank > 30 else 2**rank
    expansions = enumeration_budget(max_paths)
    fast = fewest_hop_paths(adj, frm, to, max_paths, expansions, at_most=at_most) \
        if isinstance(adj, dict) else None
    if at_most is not None and fast is not None and (
            view._cycle_rank(frm) != rank or view._version_key() != version):
        # the topology moved during the enumeration: the bound may not hold for what it saw,
        # so enumerate again without it
        fast = fewest_hop_paths(adj, frm, to, max_paths, expansions)
    if fast is not None:
        paths, exhaustive = fast
    elif isinstance(adj, dict):
        paths, exhaustive = take(simple_paths(adj, frm, to), max_paths)
    else:  # an implicit graph, perhaps infinite: every search within one budget
        visits = VisitBudget(budget)
        paths, exhaustive = take(simple_paths(adj, frm, to, budget=visits), max_paths)
        if visits.hit or visits.cut:
            if not paths:
                raise SearchBudgetError(
                    f"the default search from {frm!r} to {to!r} in GSV {view.name!r} expanded "
                    f"{visits.total} nodes without finding a path; a path may exist (an "
                    "implicit graph's breadth-first search expands every node nearer than the "
                    "goal): pass a priority that leads to the goal (an A* cost, e.g. cost so "
                    f"far plus a distance), a search=, or a search_budget= above {budget}",
                    explored=visits.total, budget=visits.total,
                )
            exhaustive = False
    if cache is not None:
        cache[key] = (version, paths, exhaustive)
    return paths, exhaustive
