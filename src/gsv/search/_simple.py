"""Shortest paths and lazy enumeration of simple paths (Yen's algorithm).

The graph is a multigraph whose edges may be walked in either direction (backward = inverted).
A *path* visits no node twice (so no edge twice either): a path that revisits a node contains a
loop, which adds uncertainty and nothing else. Parallel edges between the same two nodes give
distinct paths.

:func:`simple_paths` yields simple paths from ``src`` to ``dst`` in nondecreasing number of hops,
ties in a deterministic order (edge insertion order), using Yen's k-shortest-paths algorithm with a
breadth-first search for each spur. Finding the k-th path costs at most ``L`` breadth-first searches
(``L`` its length), each O(V + E), so enumerating the first K paths is O(K·L·(V + E)) however
many cycles the graph has; it never lists all simple paths first.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from ..graph import Adjacency, Edge, Hop

__all__ = ["ForwardOnly", "VisitBudget", "path_key", "search_adjacency", "shortest_path",
           "simple_paths", "with_new_paths"]


class ForwardOnly(Mapping[str, Sequence[tuple[Edge, str, bool]]]):
    """A graph's adjacency walked forward only (``directed``: each node lists the edges leaving
    it), for a relationship type without an inverse, whose edges walked backwards would only
    ever give unknown values."""

    directed = True

    def __init__(self, adj: Adjacency) -> None:
        self._adj = adj

    def __getitem__(self, node: str) -> list[tuple[Edge, str, bool]]:
        return [entry for entry in self._adj[node] if entry[2]]

    def __iter__(self) -> Iterator[str]:
        return iter(self._adj)

    def __len__(self) -> int:
        return len(self._adj)

    def __contains__(self, node: object) -> bool:
        return node in self._adj


def search_adjacency(view: Any) -> Any:
    """What path searches walk in ``view``: its adjacency, forward only for a relationship
    type without an inverse (``core.invertible`` False)."""
    adj = view._adjacency()
    if view.relation_type.core.invertible or getattr(adj, "directed", False):
        return adj
    return ForwardOnly(adj)


class VisitBudget:
    """How many nodes the breadth-first searches of one enumeration may still expand (an
    implicit graph may be infinite: a spur search with no path left would never end), and how
    many one search may (:meth:`start`). Once the whole budget is spent (``hit``) the searches
    give up; a search that reached its own cap gives up alone (``cut``). Either way a path not
    found is no proof that none exists."""

    __slots__ = ("cap", "cut", "hit", "left", "total")

    def __init__(self, total: int) -> None:
        self.total = total
        self.left = total
        self.cap = total
        self.hit = False
        self.cut = False

    def start(self, cap: int) -> None:
        """A new search, which may expand at most ``cap`` nodes."""
        self.cap = cap

    @property
    def used(self) -> int:
        return self.total - self.left

    def spend(self) -> bool:
        """One node expanded; False once the budget (``hit``) or the search's cap (``cut``)
        is spent."""
        if self.left <= 0:
            self.hit = True
            return False
        if self.cap <= 0:
            self.cut = True
            return False
        self.left -= 1
        self.cap -= 1
        return True


#: A spur search of a budgeted enumeration may expand this many times the nodes the first
#: search did (at least SPUR_FLOOR): on an infinite graph a spur with no path left stops there.
SPUR_FACTOR = 20
SPUR_FLOOR = 1000


def shortest_path(
    adj: Adjacency,
    src: str,
    dst: str,
    banned_edges: frozenset[int] | set[int] = frozenset(),
    banned_nodes: frozenset[str] | set[str] = frozenset(),
    budget: VisitBudget | None = None,
) -> list[Hop] | None:
    """Fewest-hop path from ``src`` to ``dst`` avoiding the banned edges (ids) and nodes.

    Bidirectional breadth-first search: the two frontiers grow level by level, the smaller one
    first, until they meet; this explores far fewer nodes than a one-sided search. Ties are
    broken deterministically (adjacency order). With a ``budget``, None also when it ran out
    (``budget.hit``)."""
    if src == dst:
        return []
    if src in banned_nodes or dst in banned_nodes:
        return None
    if getattr(adj, "directed", False):
        return _forward_shortest_path(adj, src, dst, banned_edges, banned_nodes, budget)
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
            if budget is not None and not budget.spend():
                return None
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
            hops = _back_to_root(fwd_parent, meet)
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


def _forward_shortest_path(
    adj: Adjacency,
    src: str,
    dst: str,
    banned_edges: frozenset[int] | set[int],
    banned_nodes: frozenset[str] | set[str],
    budget: VisitBudget | None = None,
) -> list[Hop] | None:
    """:func:`shortest_path` over a directed adjacency (``adj.directed``: each node lists
    only the edges leaving it, as an implicit graph's provider gives them): breadth first from
    ``src`` alone, every edge walked forward. (Searching back from ``dst`` would walk the edges
    leaving each node as if they arrived there: inverted edges, and paths missed.)"""
    parent: dict[str, tuple[str, Edge, bool] | None] = {src: None}
    frontier = [src]
    while frontier:
        nxt: list[str] = []
        for node in frontier:
            if budget is not None and not budget.spend():
                return None
            for edge, nbr, fwd in adj.get(node, ()):
                if nbr in parent or nbr in banned_nodes or edge.id in banned_edges:
                    continue
                parent[nbr] = (node, edge, fwd)
                if nbr == dst:
                    return _back_to_root(parent, nbr)
                nxt.append(nbr)
        frontier = nxt
    return None


def _back_to_root(parent: dict[str, tuple[str, Edge, bool] | None], node: str) -> list[Hop]:
    """The hops from a search's root to ``node``, following ``parent`` back (root first)."""
    hops: list[Hop] = []
    while (pf := parent[node]) is not None:
        hops.append(Hop(pf[1], pf[2]))
        node = pf[0]
    hops.reverse()
    return hops


def path_key(hops: Sequence[Hop]) -> tuple[tuple[int, bool], ...]:
    """What tells one path from another: its edges and the direction each is walked."""
    return tuple((h.edge.id, h.forward) for h in hops)


def with_new_paths(paths: list[tuple[Hop, ...]], more: Sequence[tuple[Hop, ...]]
                   ) -> list[tuple[Hop, ...]]:
    """``paths``, then each of ``more`` that is not among them yet."""
    seen = {path_key(p) for p in paths}
    out = list(paths)
    for p in more:
        key = path_key(p)
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def simple_paths(
    adj: Adjacency,
    src: str,
    dst: str,
    banned_edges: frozenset[int] | set[int] = frozenset(),
    banned_nodes: frozenset[str] | set[str] = frozenset(),
    budget: VisitBudget | None = None,
) -> Iterator[tuple[Hop, ...]]:
    """Yield the simple paths from ``src`` to ``dst``, fewest hops first (Yen's algorithm),
    leaving out exactly the paths through ``banned_edges`` (ids) or ``banned_nodes``.

    With a ``budget`` (node expansions of all its searches together; each spur search at most
    ``SPUR_FACTOR`` times the first search's), once it is spent the paths already found are
    yielded, fewest hops first, and the enumeration ends with ``budget.hit`` set; a spur search
    that reached its cap found nothing (``budget.cut``). Either way shorter paths than these
    may exist, and others beyond them.

    Spur searches start at the node where a path deviated from the path it was derived from
    (Lawler's refinement: earlier spurs were searched for that parent already)."""
    first = shortest_path(adj, src, dst, banned_edges, banned_nodes, budget)
    if first is None:
        return
    spur_cap = 0 if budget is None else max(SPUR_FLOOR, SPUR_FACTOR * budget.used)
    accepted: list[list[Hop]] = [first]
    deviation: list[int] = [0]
    seen = {path_key(first)}
    # root prefix (as a key) -> ids of the edges accepted paths take right after it
    after: dict[tuple[tuple[int, bool], ...], set[int]] = {}

    def record(path: list[Hop]) -> None:
        key = path_key(path)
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
        prev_key = path_key(prev)
        for i in range(deviation[-1], len(prev)):
            root = prev[:i]
            banned = set(after.get(prev_key[:i], ()))
            banned.update(banned_edges)
            if budget is not None:
                budget.start(spur_cap)
            spur = shortest_path(adj, nodes[i], dst, banned, base_nodes | set(nodes[:i]),
                                 budget)
            if budget is not None and budget.hit:
                break
            if spur is None:
                continue
            path = root + spur
            key = path_key(path)
            if key in seen:
                continue
            seen.add(key)
            heapq.heappush(candidates, (len(path), counter, path, i))
            counter += 1
        if budget is not None and budget.hit:
            while candidates:  # what was found, in order; the searches stop here
                yield tuple(heapq.heappop(candidates)[2])
            return
        if not candidates:
            return
        _, _, best, dev = heapq.heappop(candidates)
        accepted.append(best)
        deviation.append(dev)
        record(best)
        yield tuple(best)


