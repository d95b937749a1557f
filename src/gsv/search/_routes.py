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

import math
from collections.abc import Callable
from typing import Any

from ..errors import TimelineRangeError, TimeRequiredError
from ..graph import GraphView, Hop
from ._best_first import PartialPath, SearchStats, best_first_paths
from ._simple import search_adjacency

__all__ = ["best_route"]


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
    p = PartialPath(frm, None, None, t, sample, compose)
    c = math.inf
    for h in first:
        p = PartialPath(frm, p, h, t, sample, compose)
        c = cost(p)
    return None if c == math.inf else first
