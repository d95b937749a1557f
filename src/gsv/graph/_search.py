"""Path search: shortest paths and lazy enumeration of simple paths (Yen's algorithm).

The graph is a multigraph whose edges may be walked in either direction (backward = inverted).
A *path* visits no node twice (so no edge twice either): a path that revisits a node contains a
loop, which adds uncertainty and nothing else. Parallel edges between the same two nodes give
distinct paths.

:func:`simple_paths` yields simple paths from ``src`` to ``dst`` in nondecreasing number of hops,
ties in a deterministic order (edge insertion order), using Yen's k-shortest-paths algorithm with a
breadth-first search for each spur. Finding the k-th path costs at most ``L`` breadth-first searches
(``L`` its length), each O(V + E), so enumerating the first K paths is O(K·L·(V + E)) however
many cycles the graph has; it never lists all simple paths first.

:func:`fewest_hop_paths` gives the same paths in the same (nondecreasing) length order by an A*
enumeration whose lower bound is the exact hop distance to ``dst``: on a grid with thousands of
equally short paths it costs a few expansions per path instead of a search per spur node.
:func:`best_first_paths` serves search hints, with a budget of expansions it reports reaching.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ._edge import Edge, Hop

Adjacency = Mapping[str, Sequence[tuple[Edge, str, bool]]]
"""node -> [(edge, neighbour, forward)], in insertion order."""


def shortest_path(
    adj: Adjacency,
    src: str,
    dst: str,
    banned_edges: frozenset[int] | set[int] = frozenset(),
    banned_nodes: frozenset[str] | set[str] = frozenset(),
) -> list[Hop] | None:
    """Fewest-hop path from ``src`` to ``dst`` avoiding the banned edges (ids) and nodes.

    Bidirectional breadth-first search: the two frontiers grow level by level, the smaller one
    first, until they meet; this explores far fewer nodes than a one-sided search. Ties are
    broken deterministically (adjacency order)."""
    if src == dst:
        return []
    if src in banned_nodes or dst in banned_nodes:
        return None
    # forward parents: node -> (previous node, hop into node); backward: node -> (next, hop out)
    # parents: node -> (neighbour towards the root, edge, direction of the hop as walked)
    fwd_parent: dict[str, tuple[str, Edge, bool] | None] = {src: None}
    bwd_parent: dict[str, tuple[str, Edge, bool] | None] = {dst: None}
    fwd_depth = {src: 0}
    bwd_depth = {dst: 0}
    fwd_frontier = [src]
    bwd_frontier = [dst]
    while fwd_frontier and bwd_frontier:
        forward = len(fwd_frontier) <= len(bwd_frontier)
        frontier = fwd_frontier if forward else bwd_frontier
        mine = fwd_parent if forward else bwd_parent
        depth = fwd_depth if forward else bwd_depth
        other_depth = bwd_depth if forward else fwd_depth
        nxt: list[str] = []
        meet: str | None = None
        best = -1
        # expand the whole level; among the meetings keep the shortest (first found on ties)
        for node in frontier:
            d_node = depth[node] + 1
            for edge, nbr, fwd in adj.get(node, ()):
                if nbr in mine or nbr in banned_nodes or edge.id in banned_edges:
                    continue
                # a hop walked from node to nbr; the backward search stores the hop nbr -> node
                mine[nbr] = (node, edge, fwd if forward else not fwd)
                depth[nbr] = d_node
                if nbr in other_depth:
                    total = d_node + other_depth[nbr]
                    if meet is None or total < best:
                        meet, best = nbr, total
                    continue
                nxt.append(nbr)
        if meet is not None:
            hops: list[Hop] = []
            cur = meet
            while (pf := fwd_parent[cur]) is not None:
                hops.append(Hop(pf[1], pf[2]))
                cur = pf[0]
            hops.reverse()
            cur = meet
            while (pb := bwd_parent[cur]) is not None:
                hops.append(Hop(pb[1], pb[2]))
                cur = pb[0]
            return hops
        if forward:
            fwd_frontier = nxt
        else:
            bwd_frontier = nxt
    return None


def _key(hops: Sequence[Hop]) -> tuple[tuple[int, bool], ...]:
    return tuple((h.edge.id, h.forward) for h in hops)


def simple_paths(
    adj: Adjacency,
    src: str,
    dst: str,
    banned_edges: frozenset[int] | set[int] = frozenset(),
    banned_nodes: frozenset[str] | set[str] = frozenset(),
) -> Iterator[tuple[Hop, ...]]:
    """Yield the simple paths from ``src`` to ``dst``, fewest hops first (Yen's algorithm),
    leaving out exactly the paths through ``banned_edges`` (ids) or ``banned_nodes``.

    Spur searches start at the node where a path deviated from the path it was derived from
    (Lawler's refinement: earlier spurs were searched for that parent already)."""
    first = shortest_path(adj, src, dst, banned_edges, banned_nodes)
    if first is None:
        return
    accepted: list[list[Hop]] = [first]
    deviation: list[int] = [0]
    seen = {_key(first)}
    # root prefix (as a key) -> ids of the edges accepted paths take right after it
    after: dict[tuple[tuple[int, bool], ...], set[int]] = {}

    def record(path: list[Hop]) -> None:
        key = _key(path)
        for i in range(len(path)):
            after.setdefault(key[:i], set()).add(key[i][0])

    record(first)
    yield tuple(first)
    candidates: list[tuple[int, int, list[Hop], int]] = []
    counter = 0
    base_nodes = set(banned_nodes)
    while True:
        prev = accepted[-1]
        nodes = [src] + [h.end for h in prev]
        prev_key = _key(prev)
        for i in range(deviation[-1], len(prev)):
            root = prev[:i]
            banned = set(after.get(prev_key[:i], ()))
            banned.update(banned_edges)
            spur = shortest_path(adj, nodes[i], dst, banned, base_nodes | set(nodes[:i]))
            if spur is None:
                continue
            path = root + spur
            key = _key(path)
            if key in seen:
                continue
            seen.add(key)
            heapq.heappush(candidates, (len(path), counter, path, i))
            counter += 1
        if not candidates:
            return
        _, _, best, dev = heapq.heappop(candidates)
        accepted.append(best)
        deviation.append(dev)
        record(best)
        yield tuple(best)


def component(adj: Adjacency, node: str) -> set[str]:
    """The nodes connected to ``node`` (walking edges either way)."""
    seen = {node}
    queue = deque([node])
    while queue:
        cur = queue.popleft()
        for _, nbr, _ in adj.get(cur, ()):
            if nbr not in seen:
                seen.add(nbr)
                queue.append(nbr)
    return seen


# ---------------------------------------------------------------------- best-first with hints


class PartialPath:
    """A path under construction, given to search hints: its ``hops``, ``nodes``, end ``node``,
    and its relationship so far, ``value`` (composed on demand, at the query time)."""

    __slots__ = ("_nodes", "_sample", "_value", "bonus", "depth", "frm", "hop", "parent", "t")

    def __init__(
        self,
        frm: str,
        parent: PartialPath | None,
        hop: Hop | None,
        t: Any,
        sample: Callable[[Hop, Any], Any],
    ) -> None:
        self.frm = frm
        self.parent = parent
        self.hop = hop
        self.t = t
        self._sample = sample
        self._value: Any = None
        self._nodes: frozenset[str] | None = None
        #: preferred hops so far (set by a ``prefer`` hint's priority)
        self.bonus = 0.0
        #: hops so far
        self.depth: int = 0 if parent is None or hop is None else parent.depth + 1

    @property
    def node(self) -> str:
        return self.frm if self.hop is None else self.hop.end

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
        if self._nodes is None:
            base = frozenset({self.frm}) if self.parent is None else self.parent.nodes
            self._nodes = base | {self.node}
        return self._nodes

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
            self._value = factor if self.parent is None or self.parent.hop is None else (
                self.parent.value @ factor)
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
) -> Iterator[tuple[Hop, ...]]:
    """Simple paths from ``src`` to ``dst``, explored best first.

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
    """
    st = stats if stats is not None else SearchStats()
    if heuristic and priority is None:
        # a bounded lower-bound search: labels beyond it fall back to an admissible floor
        dist, floor = distances_to(adj, dst, _DISTANCE_LABELS, {src, *banned_nodes}, hop_cost)
        if floor >= 1 << 30 and not any(
                nbr in dist or nbr == dst for _, nbr, _ in adj.get(src, ())):
            st.exhausted = True
            return  # not connected

        def key(p: PartialPath) -> tuple[float, float]:
            n = p.depth
            if hop_cost is not None:
                assert p.hop is not None
                base = 0.0 if p.parent is None else p.parent.bonus
                p.bonus = base + hop_cost(p.hop)  # the cost so far
                return (p.bonus + dist.get(p.node, floor), -float(n))
            return (float(n + dist.get(p.node, floor)), -float(n))
    else:
        prio = priority or (lambda p: float(len(p)))

        def key(p: PartialPath) -> tuple[float, float]:
            return (float(prio(p)), 0.0)
    root = PartialPath(src, None, None, t, sample)
    heap: list[tuple[tuple[float, float], int, PartialPath]] = [((0.0, 0.0), 0, root)]
    counter = 1
    closed: set[str] = set()
    while heap:
        _, _, p = heapq.heappop(heap)
        node = p.node
        if node == dst and p.hop is not None:
            yield p.hops
            continue
        if first_visit_only:
            if node in closed:
                continue
            closed.add(node)
        if st.expanded >= max_expansions:
            st.budget_hit = True
            return
        st.expanded += 1
        for edge, nbr, fwd in adj.get(node, ()):
            if nbr in p.nodes or (first_visit_only and nbr in closed):
                continue
            if (banned_nodes or banned_edges) and (
                    nbr in banned_nodes or edge.id in banned_edges):
                continue
            child = PartialPath(src, p, Hop(edge, fwd), t, sample)
            if screen is not None and not screen(child):
                st.screened += 1
                continue
            st.generated += 1
            heapq.heappush(heap, (key(child), counter, child))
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
