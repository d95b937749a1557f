"""Best-first path search: A* over partial paths with hints, and the fewest-hops enumeration.

:func:`fewest_hop_paths` gives the same paths in the same (nondecreasing) length order as Yen's
algorithm by an A* enumeration whose lower bound is the exact hop distance to ``dst``: on a grid
with thousands of equally short paths it costs a few expansions per path instead of a search per
spur node. :func:`best_first_paths` serves search hints (screen, priority, prefer), with a
budget of expansions it reports reaching.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from ..graph import Adjacency, Hop

__all__ = ["PartialPath", "SearchStats", "best_first_paths", "distances_to", "fewest_hop_paths"]


class PartialPath:
    """A path under construction, given to search hints: its ``hops``, ``nodes``, end ``node``,
    and its relationship so far, ``value`` (composed on demand, at the query time)."""

    __slots__ = ("_compose", "_node", "_nodes", "_sample", "_value", "bonus", "depth", "frm", "hop",
                 "parent", "t")

    def __init__(
        self,
        frm: str,
        parent: PartialPath | None,
        hop: Hop | None,
        t: Any,
        sample: Callable[[Hop, Any], Any],
        compose: Callable[[Any, Any], Any] | None = None,
    ) -> None:
        self.frm = frm
        self.parent = parent
        self.hop = hop
        self.t = t
        self._sample = sample
        #: ``compose(value so far, next factor)`` (None: ``@``)
        self._compose = compose
        self._value: Any = None
        self._nodes: frozenset[str] | None = None
        #: preferred hops so far (set by a ``prefer`` hint's priority)
        self.bonus = 0.0
        #: hops so far
        self.depth: int = 0 if parent is None or hop is None else parent.depth + 1
        #: the end node, computed once (the search reads it for every push and pop)
        self._node: str = frm if hop is None else hop.end

    @property
    def node(self) -> str:
        return self._node

    @property
    def hops(self) -> tuple[Hop, ...]:
        out: list[Hop] = []
        p: PartialPath | None = self
        while p is not None and p.hop is not None:
            out.append(p.hop)
            p = p.parent
        return tuple(reversed(out))

    @property
    def nodes(self) -> frozenset[str]:
        out = self._nodes
        if out is None:
            base = frozenset({self.frm}) if self.parent is None else self.parent.nodes
            out = self._nodes = base | {self._node}
        return out

    @property
    def nodes_in_order(self) -> tuple[str, ...]:
        """The nodes visited so far, ``frm`` first."""
        return (self.frm, *(h.end for h in self.hops))

    def __repr__(self) -> str:
        return "PartialPath(" + " → ".join(map(repr, self.nodes_in_order)) + ")"

    def __len__(self) -> int:
        return self.depth

    @property
    def value(self) -> Any:
        """The relationship from ``frm`` to ``node`` along this partial path."""
        if self._value is None:
            assert self.hop is not None
            factor = self._sample(self.hop, self.t)
            if self.parent is None or self.parent.hop is None:
                self._value = factor
            elif self._compose is None:
                self._value = self.parent.value @ factor
            else:
                self._value = self._compose(self.parent.value, factor)
        return self._value


@dataclass
class SearchStats:
    """What a search did: partial paths expanded (popped), generated (pushed), screened out, and
    whether it stopped at its budget (``budget_hit``)."""

    expanded: int = 0
    generated: int = 0
    screened: int = 0
    budget_hit: bool = False
    #: True when the search ran out of partial paths (every path was found)
    exhausted: bool = False
    #: True when it stopped at its stall limit (``stall=``: no further path within that many
    #: expansions of the last one); ``budget_hit`` is then True too
    stalled: bool = False


#: Nodes a best-first search labels with exact distances to its goal (bounded work per query;
#: the rest get the radius reached, still a consistent lower bound).
_DISTANCE_LABELS = 2048


def _weighted_distances_to(
    adj: Adjacency,
    dst: str,
    limit: int,
    skip: frozenset[str] | set[str],
    hop_cost: Callable[[Hop], float],
) -> tuple[dict[str, int], int]:
    """As :func:`distances_to` with hops costing 0 or 1 (a 0-1 breadth-first search); the
    costs must not depend on the direction a hop is walked."""
    dist: dict[str, int] = {dst: 0}
    done: set[str] = set()
    queue: deque[tuple[int, str]] = deque([(0, dst)])
    while queue:
        d, node = queue.popleft()
        if node in done:
            continue
        if len(done) >= limit:
            return {n: dist[n] for n in done}, d  # final labels only; the rest are >= d
        done.add(node)
        for edge, nbr, fwd in adj.get(node, ()):
            if nbr in skip or nbr in done:
                continue
            w = 0 if hop_cost(Hop(edge, not fwd)) == 0 else 1
            if d + w < dist.get(nbr, 1 << 30):
                dist[nbr] = d + w
                if w == 0:
                    queue.appendleft((d, nbr))
                else:
                    queue.append((d + 1, nbr))
    return {n: dist[n] for n in done}, 1 << 30


def distances_to(
    adj: Adjacency,
    dst: str,
    limit: int,
    skip: frozenset[str] | set[str] = frozenset(),
    hop_cost: Callable[[Hop], float] | None = None,
) -> tuple[dict[str, int], int]:
    """Hop distances to ``dst`` (edges walked either way) by breadth-first search, level by
    level until ``limit`` nodes are labelled, never through the nodes in ``skip`` (the search's
    start, which no extension of a partial path revisits, and banned nodes): ``(distance,
    floor)``, where every unlabelled node is at least ``floor`` hops away.
    ``distance.get(n, floor)`` is then a consistent lower bound on the hops still needed from
    ``n`` by any simple path that does not pass through ``skip``."""
    if hop_cost is not None:
        return _weighted_distances_to(adj, dst, limit, skip, hop_cost)
    dist = {dst: 0}
    level = [dst]
    d = 0
    while level:
        if len(dist) >= limit:
            return dist, d + 1
        d += 1
        nxt: list[str] = []
        for node in level:
            for _, nbr, _ in adj.get(node, ()):
                if nbr not in dist and nbr not in skip:
                    dist[nbr] = d
                    nxt.append(nbr)
        level = nxt
    return dist, 1 << 30  # every node reachable is labelled; the rest cannot reach dst


def best_first_paths(
    adj: Adjacency,
    src: str,
    dst: str,
    *,
    t: Any,
    sample: Callable[[Hop, Any], Any],
    screen: Callable[[PartialPath], bool] | None = None,
    priority: Callable[[PartialPath], float] | None = None,
    stats: SearchStats | None = None,
    max_expansions: int = 100_000,
    first_visit_only: bool = False,
    heuristic: bool = False,
    banned_nodes: frozenset[str] | set[str] = frozenset(),
    banned_edges: frozenset[int] | set[int] = frozenset(),
    hop_cost: Callable[[Hop], float] | None = None,
    compose: Callable[[Any, Any], Any] | None = None,
    stall: tuple[int, int] | None = None,
) -> Iterator[tuple[Hop, ...]]:
    """Simple paths from ``src`` to ``dst``, explored best first.

    ``compose(value so far, factor)``: how partial paths compose their ``value`` (default:
    ``@``).

    ``priority(partial) -> float``: lower is explored first (default: the number of hops).
    ``screen(partial) -> bool``: partial paths for which it returns False are dropped with
    everything beyond them. With ``first_visit_only`` each node is expanded once (A*: with a
    consistent priority such as cost so far plus an admissible heuristic, the first complete path
    is the best one). With ``heuristic`` (default priority only) the hops so far plus a lower
    bound on the hops still needed order the search: paths still come fewest hops first, but
    only partial paths that can lead to the goal that soon are expanded; ties go deeper first.

    ``hop_cost(hop)`` (0 or 1, with ``heuristic``): the cost paths are ordered by instead of
    their hops (a preferred hop costs 0).

    ``banned_nodes`` and ``banned_edges`` (ids) are never walked (exactly the paths through
    them are left out).

    At most ``max_expansions`` partial paths are expanded; then the search stops and sets
    ``stats.budget_hit`` (it did not prove that no more paths exist).

    ``stall=(factor, floor)`` (an implicit graph, possibly infinite, where the enumeration of
    further paths never runs out of partial paths): once a path is found, the search also stops
    after ``max(floor, factor × the expansions the first path took)`` expansions without a new
    one (``stats.stalled`` and ``budget_hit``), as each spur search of Yen's algorithm does.
    """
    st = stats if stats is not None else SearchStats()
    if heuristic and priority is None:
        # a bounded lower-bound search: labels beyond it fall back to an admissible floor
        dist, floor = distances_to(adj, dst, _DISTANCE_LABELS, {src, *banned_nodes}, hop_cost)
        if floor >= 1 << 30 and not any(
                nbr in dist or nbr == dst for _, nbr, _ in adj.get(src, ())):
            st.exhausted = True
            return  # not connected

        if hop_cost is not None:
            cost = hop_cost

            def key(p: PartialPath) -> tuple[float, float]:
                assert p.hop is not None
                base = 0.0 if p.parent is None else p.parent.bonus
                p.bonus = base + cost(p.hop)  # the cost so far
                return (p.bonus + dist.get(p._node, floor), -float(p.depth))
        else:
            dget = dist.get

            def key(p: PartialPath) -> tuple[float, float]:
                n = p.depth
                return (float(n + dget(p._node, floor)), -float(n))
    else:
        prio = priority or (lambda p: float(len(p)))

        def key(p: PartialPath) -> tuple[float, float]:
            return (float(prio(p)), 0.0)
    root = PartialPath(src, None, None, t, sample, compose)
    heap: list[tuple[tuple[float, float], int, PartialPath]] = [((0.0, 0.0), 0, root)]
    counter = 1
    closed: set[str] = set()
    banned = bool(banned_nodes or banned_edges)
    pop, push = heapq.heappop, heapq.heappush
    patience = last = -1  # (stall) expansions allowed without a new path; when the last was
    while heap:
        _, _, p = pop(heap)
        node = p._node
        if node == dst and p.hop is not None:
            if stall is not None:
                if patience < 0:
                    patience = max(stall[1], stall[0] * max(st.expanded, 1))
                last = st.expanded
            yield p.hops
            continue
        if patience >= 0 and st.expanded - last >= patience:
            st.budget_hit = st.stalled = True
            return
        if first_visit_only:
            if node in closed:
                continue
            closed.add(node)
        if st.expanded >= max_expansions:
            st.budget_hit = True
            return
        st.expanded += 1
        visited = p.nodes  # one frozenset per expanded path, not one look-up per neighbour
        for edge, nbr, fwd in adj.get(node, ()):
            if nbr in visited or (first_visit_only and nbr in closed):
                continue
            if banned and (nbr in banned_nodes or edge.id in banned_edges):
                continue
            child = PartialPath(src, p, Hop(edge, fwd), t, sample, compose)
            if screen is not None and not screen(child):
                st.screened += 1
                continue
            st.generated += 1
            push(heap, (key(child), counter, child))
            counter += 1
    st.exhausted = True


def _no_value(hop: Hop, t: Any) -> Any:
    raise AssertionError("the default enumeration never composes values")


def fewest_hop_paths(
    adj: Adjacency,
    src: str,
    dst: str,
    max_paths: int,
    budget: int,
    banned_edges: frozenset[int] | set[int] = frozenset(),
    banned_nodes: frozenset[str] | set[str] = frozenset(),
    at_most: int | None = None,
) -> tuple[list[tuple[Hop, ...]], bool] | None:
    """The first ``max_paths`` simple paths, fewest hops first, by an A* enumeration whose
    lower bound is the exact hop distance to ``dst`` (one breadth-first search): only partial
    paths on the way to a path of the current length are expanded, so a grid with thousands of
    equally short paths costs a few expansions per path (Yen's algorithm would run a full
    search per spur node). ``(paths, exhaustive)``, or None when ``budget`` expansions were not
    enough (dead ends the lower bound cannot see): then use :func:`simple_paths`.

    ``at_most``: how many simple paths can exist at all (``2**r`` in a component of cycle rank
    ``r``: two paths differ by an element of the cycle space); once that many are found the
    enumeration is known to be exhaustive without searching the rest of the graph."""
    st = SearchStats()
    out: list[tuple[Hop, ...]] = []
    for p in best_first_paths(adj, src, dst, t=None, sample=_no_value, stats=st,
                              max_expansions=budget, heuristic=True,
                              banned_nodes=banned_nodes, banned_edges=banned_edges):
        out.append(p)
        if at_most is not None and len(out) >= at_most:
            return out, True
        if len(out) == max_paths:
            return out, False
    if st.budget_hit:
        return None
    return out, True


