"""The best route of a route type: Dijkstra over partial paths, by the type's utility.

Routes (a :class:`~gsv.Link`'s data rate, a :class:`~gsv.Traversability`'s cost) are not
estimates of one relationship: each path has its own value, and the best is the point. The
fewest-hop candidates of a query (at most ``max_paths``) need not hold it: on a 6×6 grid of
random costs the cheapest of the 64 shortest paths cost 38 where the best route costs 29.
:func:`best_route` finds it best first, expanding each node once: exact when the utility of a
partial route never rises as it extends and its best extension does not depend on how it got
there (a sum of non-negative costs; a bottleneck rate at one time), as Dijkstra's algorithm
needs.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from typing import Any

from ..errors import TimelineRangeError, TimeRequiredError
from ..graph import GraphView, Hop
from ._best_first import PartialPath, SearchStats, best_first_paths
from ._simple import path_key, search_adjacency

__all__ = ["best_route", "best_routes"]

#: how a route search samples a hop, composes values and scores a partial route
_Parts = tuple[Callable[[Hop, Any], Any], Callable[[Any, Any], Any],
               Callable[[PartialPath], float]]


def _route_parts(view: GraphView, utility: Callable[[Any], float]) -> _Parts:
    """How a route search samples a hop, composes values and scores a partial route."""
    core = view.relation_type.core

    def sample(hop: Hop, tt: Any) -> Any:
        return hop.edge.value_at(tt, inverted=not hop.forward)

    def compose(a: Any, f: Any) -> Any:
        # on the parameters alone: a route utility reads no covariance
        return core.new(core.compose_params(a.params, f.params), None,
                        a.is_known and f.is_known)

    def cost(p: PartialPath) -> float:
        try:
            u = utility(p.value)
        except (TimelineRangeError, TimeRequiredError):
            return math.inf
        return math.inf if u == -math.inf or math.isnan(u) else -u

    return sample, compose, cost


def _route_cost(frm: Any, path: tuple[Hop, ...], t: Any, parts: _Parts) -> float:
    """Minus the utility of route ``path`` from ``frm`` (inf: unknown); ``parts`` from
    :func:`_route_parts`."""
    sample, compose, cost = parts
    p = PartialPath(frm, None, None, t, sample, compose)
    c = math.inf
    for h in path:
        p = PartialPath(frm, p, h, t, sample, compose)
        c = cost(p)
    return c


def best_route(
    view: GraphView,
    frm: Any,
    to: Any,
    t: Any,
    utility: Callable[[Any], float],
    budget: int,
    *,
    screen: Callable[[PartialPath], bool] | None = None,
    banned_nodes: frozenset[str] | set[str] = frozenset(),
    banned_edges: frozenset[int] | set[int] = frozenset(),
) -> tuple[Hop, ...] | None:
    """The route from ``frm`` to ``to`` of highest ``utility(value)`` (a number; ``-inf``:
    unknown) at ``t``, found best first within ``budget`` expanded nodes; None when there is no
    route with a known value, or the budget ran out first. A hop without a value at ``t``
    bars the routes through it; so do ``screen`` (a partial path it refuses is dropped with
    what lies beyond: the best route whose every prefix passes it) and the banned nodes and
    edges (a query's ``avoid``)."""
    parts = _route_parts(view, utility)
    sample, compose, cost = parts
    stats = SearchStats()
    first: tuple[Hop, ...] | None = None
    for path in best_first_paths(search_adjacency(view), frm, to, t=t, sample=sample,
                                 screen=screen, priority=cost, stats=stats,
                                 max_expansions=budget, first_visit_only=True, compose=compose,
                                 banned_nodes=banned_nodes, banned_edges=banned_edges):
        first = path
        break
    if first is None:
        return None
    # the first route popped is the best; with an infinite cost, none has a known value
    return None if _route_cost(frm, first, t, parts) == math.inf else first


def best_routes(
    view: GraphView,
    frm: Any,
    to: Any,
    t: Any,
    utility: Callable[[Any], float],
    budget: int,
    k: int,
) -> list[tuple[Hop, ...]]:
    """The ``k`` routes of highest utility, best first (Yen's algorithm with a
    :func:`best_route` for each spur: exact where the best extension of a route does not
    depend on how it got there, as for :func:`best_route`); fewer when fewer routes exist."""
    first = best_route(view, frm, to, t, utility, budget)
    if first is None:
        return []
    parts = _route_parts(view, utility)
    key = path_key
    found = [first]
    seen = {key(first)}
    heap: list[tuple[float, int, tuple[Hop, ...]]] = []
    order = 0
    while len(found) < k:
        last = found[-1]
        nodes = [frm, *(h.end for h in last)]
        for i in range(len(last)):
            root = last[:i]
            banned_edges = {p[i].edge.id for p in found if len(p) > i and key(p[:i]) == key(root)}
            spur = best_route(view, nodes[i], to, t, utility, budget,
                              banned_nodes=set(nodes[:i]), banned_edges=banned_edges)
            if spur is None:
                continue
            candidate = root + spur
            if key(candidate) in seen:
                continue
            seen.add(key(candidate))
            heapq.heappush(heap, (_route_cost(frm, candidate, t, parts), order, candidate))
            order += 1
        if not heap:
            break
        c, _, best = heapq.heappop(heap)
        if c == math.inf:
            break
        found.append(best)
    return found
