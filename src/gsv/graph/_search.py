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
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Iterator, Mapping, Sequence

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
    """Fewest-hop path from ``src`` to ``dst`` avoiding the banned edges (ids) and nodes."""
    if src == dst:
        return []
    parent: dict[str, tuple[str, Hop]] = {}
    seen = {src} | set(banned_nodes)
    queue = deque([src])
    while queue:
        node = queue.popleft()
        for edge, nbr, fwd in adj.get(node, ()):
            if nbr in seen or edge.id in banned_edges:
                continue
            seen.add(nbr)
            parent[nbr] = (node, Hop(edge, fwd))
            if nbr == dst:
                hops: list[Hop] = []
                cur = dst
                while cur != src:
                    prev, hop = parent[cur]
                    hops.append(hop)
                    cur = prev
                hops.reverse()
                return hops
            queue.append(nbr)
    return None


def _key(hops: Sequence[Hop]) -> tuple[tuple[int, bool], ...]:
    return tuple((h.edge.id, h.forward) for h in hops)


def simple_paths(adj: Adjacency, src: str, dst: str) -> Iterator[tuple[Hop, ...]]:
    """Yield the simple paths from ``src`` to ``dst``, fewest hops first (Yen's algorithm)."""
    first = shortest_path(adj, src, dst)
    if first is None:
        return
    accepted: list[list[Hop]] = [first]
    seen = {_key(first)}
    yield tuple(first)
    candidates: list[tuple[int, int, list[Hop]]] = []
    counter = 0
    while True:
        prev = accepted[-1]
        nodes = [src] + [h.end for h in prev]
        for i in range(len(prev)):
            root = prev[:i]
            root_key = _key(root)
            banned_edges = {
                p[i].edge.id for p in accepted if len(p) > i and _key(p[:i]) == root_key
            }
            spur = shortest_path(adj, nodes[i], dst, banned_edges, set(nodes[:i]))
            if spur is None:
                continue
            path = root + spur
            key = _key(path)
            if key in seen:
                continue
            seen.add(key)
            heapq.heappush(candidates, (len(path), counter, path))
            counter += 1
        if not candidates:
            return
        _, _, best = heapq.heappop(candidates)
        accepted.append(best)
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
