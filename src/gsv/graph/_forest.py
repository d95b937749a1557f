"""Connected components and the spanning forest of a graph: one structure for tree paths, cycle
bases and component sizes.

A :class:`SpanningForest` keeps, for every node, its component and a parent pointer towards its
component's root (the neighbour, the edge, and whether the hop neighbour → node is forward),
with depths. It is maintained incrementally as edges come and go (a basis graph's tables, at the
cost of the smaller side of a merge or split), or built whole from an adjacency
(:meth:`SpanningForest.build`, for a cycle basis that leaves some edges out).

- tree paths: in a component without cycles (edges = nodes - 1) the only simple path between
  two nodes runs up the parent pointers to their common ancestor and down (:meth:`walk`);
- cycle basis: one cycle per edge off the forest (:meth:`fundamental_cycles`);
- components: their node sets and edge counts, hence sizes and cycle ranks.

The forest is not thread-safe by itself: its owner mutates it under its lock and readers check
the owner's version around a read (see :class:`gsv.graph.BasisGraph`).
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

from ._edge import Edge, Hop

__all__ = [
    "Adjacency", "Component", "Neighbours", "SpanningForest", "closed_side", "linked",
    "reachable", "unlinked",
]

Adjacency = Mapping[Any, Sequence[tuple[Edge, Any, bool]]]

#: a node with this many edges keeps them in :class:`Neighbours` (below, a plain tuple)
HUB_DEGREE = 128
_CHUNK = 128


class Neighbours(Sequence[tuple[Edge, Any, bool]]):
    """The immutable neighbour list of a hub node, in chunks of at most 128 entries: readers
    iterate it (and take its length) as they do a tuple, without a lock; a writer makes a
    changed copy that shares every chunk but the one it changes, so adding or removing one
    edge of a node of degree d costs O(128 + d / 128), not O(d)."""

    __slots__ = ("_chunks", "_len")

    def __init__(
        self, chunks: tuple[tuple[tuple[tuple[Edge, Any, bool], ...], frozenset[int]], ...],
        length: int,
    ) -> None:
        #: (entries, ids of their edges) per chunk, in order
        self._chunks = chunks
        self._len = length

    @classmethod
    def of(cls, entries: Sequence[tuple[Edge, Any, bool]]) -> Neighbours:
        parts = [tuple(entries[i:i + _CHUNK]) for i in range(0, len(entries), _CHUNK)]
        return cls(tuple((p, frozenset(x[0].id for x in p)) for p in parts), len(entries))

    def __iter__(self) -> Iterator[tuple[Edge, Any, bool]]:
        return itertools.chain.from_iterable(c[0] for c in self._chunks)

    def __len__(self) -> int:
        return self._len

    def __bool__(self) -> bool:
        return self._len > 0

    @overload
    def __getitem__(self, i: int) -> tuple[Edge, Any, bool]: ...
    @overload
    def __getitem__(self, i: slice) -> tuple[tuple[Edge, Any, bool], ...]: ...
    def __getitem__(self, i: int | slice) -> Any:
        return tuple(self)[i]  # (not used on a hot path: readers iterate)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Neighbours | tuple):
            return tuple(self) == tuple(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(tuple(self))

    def __repr__(self) -> str:
        return f"Neighbours({tuple(self)!r})"

    def appended(self, entry: tuple[Edge, Any, bool]) -> Neighbours:
        """A copy with ``entry`` at the end."""
        chunks = self._chunks
        if chunks and len(chunks[-1][0]) < _CHUNK:
            last = chunks[-1]
            chunks = (*chunks[:-1], ((*last[0], entry), last[1] | {entry[0].id}))
        else:
            chunks = (*chunks, ((entry,), frozenset((entry[0].id,))))
        return Neighbours(chunks, self._len + 1)

    def without(self, edge: Edge) -> Neighbours:
        """A copy without ``edge``'s entries (order kept)."""
        for i, (part, ids) in enumerate(self._chunks):
            if edge.id in ids:
                kept = tuple(x for x in part if x[0] is not edge)
                rest = ((kept, ids - {edge.id}),) if kept else ()
                return Neighbours((*self._chunks[:i], *rest, *self._chunks[i + 1:]),
                                  self._len - (len(part) - len(kept)))
        return self


def linked(
    entries: Sequence[tuple[Edge, Any, bool]], entry: tuple[Edge, Any, bool]
) -> Sequence[tuple[Edge, Any, bool]]:
    """A node's neighbour list with ``entry`` appended (a new object: the old one is
    unchanged): a tuple, or :class:`Neighbours` from :data:`HUB_DEGREE` entries on."""
    if isinstance(entries, Neighbours):
        return entries.appended(entry)
    if len(entries) + 1 >= HUB_DEGREE:
        return Neighbours.of((*entries, entry))
    return (*entries, entry)


def unlinked(
    entries: Sequence[tuple[Edge, Any, bool]], edge: Edge
) -> Sequence[tuple[Edge, Any, bool]]:
    """A node's neighbour list without ``edge`` (a new object: the old one is unchanged); a
    hub's becomes a tuple again below half of :data:`HUB_DEGREE`."""
    if isinstance(entries, Neighbours):
        out = entries.without(edge)
        return tuple(out) if len(out) < HUB_DEGREE // 2 else out
    return tuple(x for x in entries if x[0] is not edge)


@dataclass
class Component:
    """A connected component: its nodes and how many edges it holds."""

    nodes: set[str]
    edges: int
    #: its part of the spanning forest is stale (rebuilt when next needed)
    dirty: bool = False


@dataclass
class SpanningForest:
    """Components and a breadth-first spanning forest of one graph (see the module doc)."""

    comp_of: dict[str, int] = field(default_factory=dict)
    comps: dict[int, Component] = field(default_factory=dict)
    #: node -> (neighbour towards the root, edge, whether the hop neighbour -> node is forward)
    parent: dict[str, tuple[str, Edge, bool] | None] = field(default_factory=dict)
    depth: dict[str, int] = field(default_factory=dict)
    #: work counters (nodes visited by maintenance and tree searches), for tests
    stats: dict[str, int] = field(
        default_factory=lambda: {"component_visits": 0, "tree_searches": 0})
    _ids: itertools.count[int] = field(default_factory=itertools.count)

    @classmethod
    def build(cls, adj: Adjacency, exclude: frozenset[int] = frozenset()) -> SpanningForest:
        """The forest of a whole adjacency (a consistent copy), leaving out the edges whose ids
        are in ``exclude``."""
        forest = cls()
        for root in adj:
            if root in forest.comp_of:
                continue
            forest.new_node(root)
            cid = forest.comp_of[root]
            reached = forest.span(adj, root, None, exclude)
            comp = forest.comps[cid]
            comp.nodes |= reached
            for node in reached:
                forest.comp_of[node] = cid
            ends = sum(1 for n in comp.nodes for e, _, _ in adj[n] if e.id not in exclude)
            comp.edges = ends // 2  # each edge is listed at both ends
        return forest

    # ------------------------------------------------------------------ maintenance
    def new_node(self, node: str) -> None:
        cid = next(self._ids)
        self.comps[cid] = Component({node}, 0)
        self.comp_of[node] = cid
        self.parent[node] = None
        self.depth[node] = 0

    def forget_node(self, node: str) -> None:
        """Take an isolated node out of the tables."""
        self.parent.pop(node, None)
        self.depth.pop(node, None)
        cid = self.comp_of.pop(node)
        comp = self.comps[cid]
        comp.nodes.discard(node)
        if not comp.nodes:
            del self.comps[cid]

    def copy_from(self, other: SpanningForest) -> None:
        """Become a copy of ``other`` (this forest being empty)."""
        remap: dict[int, int] = {}
        for cid, comp in other.comps.items():
            remap[cid] = new = next(self._ids)
            self.comps[new] = Component(set(comp.nodes), comp.edges, comp.dirty)
        self.comp_of.update({n: remap[c] for n, c in other.comp_of.items()})
        self.parent.update(other.parent)
        self.depth.update(other.depth)

    def span(
        self, adj: Adjacency, start: str, skip: Edge | None, exclude: frozenset[int] = frozenset()
    ) -> set[str]:
        """Parent pointers and depths for the nodes reachable from ``start`` (already placed),
        breadth first, not through ``skip`` nor the edges in ``exclude``; the nodes reached."""
        seen = {start}
        queue = deque([start])
        parent, depth = self.parent, self.depth
        while queue:
            u = queue.popleft()
            for e, v, fwd in adj[u]:
                if e is skip or v in seen or e.id in exclude:
                    continue
                seen.add(v)
                parent[v] = (u, e, fwd)
                depth[v] = depth[u] + 1
                queue.append(v)
        return seen

    def join(self, adj: Adjacency, a: str, b: str, edge: Edge) -> None:
        """Bookkeeping for a new edge a–b: one more edge inside a component, or two components
        merged (the smaller relabelled and re-rooted under the new edge)."""
        ca, cb = self.comp_of[a], self.comp_of[b]
        if ca == cb:
            self.comps[ca].edges += 1
            return
        if len(self.comps[ca].nodes) >= len(self.comps[cb].nodes):
            big, small, g_end, s_end = ca, cb, a, b
        else:
            big, small, g_end, s_end = cb, ca, b, a
        moved = self.comps.pop(small)
        keep = self.comps[big]
        for node in moved.nodes:
            self.comp_of[node] = big
        self.stats["component_visits"] += len(moved.nodes)
        keep.nodes |= moved.nodes
        keep.edges += moved.edges + 1
        keep.dirty = keep.dirty or moved.dirty
        if not keep.dirty:
            # hang the smaller part from the new edge: a breadth-first spanning tree of it
            self.parent[s_end] = (g_end, edge, edge.frm == g_end)
            self.depth[s_end] = self.depth[g_end] + 1
            self.span(adj, s_end, edge)

    def split(self, adj: Adjacency, a: str, b: str, edge: Edge) -> None:
        """Bookkeeping after removing an edge a–b (already out of ``adj``): still connected (one
        edge fewer), or split, the side found first to be closed off moving to a new component.
        The work is bounded by the smaller side (or by the detour that keeps a and b
        connected)."""
        cid = self.comp_of[a]
        comp = self.comps[cid]
        pa, pb = self.parent.get(a), self.parent.get(b)
        child = a if pa is not None and pa[1] is edge else (
            b if pb is not None and pb[1] is edge else None)
        if child is None and not comp.dirty:
            comp.edges -= 1  # an edge off the spanning tree: never a bridge
            return
        side, visits = closed_side(adj, a, b)
        self.stats["component_visits"] += visits
        if side is None:
            comp.edges -= 1
            comp.dirty = True  # a tree edge with a detour: the forest needs a repair
            return
        inner = sum(len(adj[n]) for n in side) // 2
        new = next(self._ids)
        self.comps[new] = Component(side, inner, comp.dirty)
        for node in side:
            self.comp_of[node] = new
        comp.nodes -= side
        comp.edges -= inner + 1
        # the child's subtree is its own tree now, rooted at the child (depths stay consistent)
        if child is not None:
            self.parent[child] = None

    def repair(self, adj: Adjacency, cid: int) -> bool:
        """Rebuild the forest of a component whose tree edge was removed while a detour kept it
        connected (O(component)); False when there was nothing to repair."""
        comp = self.comps.get(cid)
        if comp is None or not comp.dirty:
            return False
        root = next(iter(comp.nodes))
        self.parent[root] = None
        self.depth[root] = 0
        self.span(adj, root, None)
        self.stats["component_visits"] += len(comp.nodes)
        comp.dirty = False
        return True

    # ------------------------------------------------------------------ reading
    def component(self, node: str) -> tuple[int, Component] | tuple[None, None]:
        cid = self.comp_of.get(node)
        comp = None if cid is None else self.comps.get(cid)
        return (None, None) if cid is None or comp is None else (cid, comp)

    def component_size(self, node: str) -> int | None:
        comp = self.component(node)[1]
        return None if comp is None else len(comp.nodes)

    def cycle_rank(self, node: str) -> int | None:
        """Independent cycles of ``node``'s component (edges - nodes + 1)."""
        comp = self.component(node)[1]
        return None if comp is None else comp.edges - len(comp.nodes) + 1

    def walk(self, frm: str, to: str, bound: int) -> tuple[Hop, ...] | None:
        """The hops from ``frm`` up the forest to the common ancestor and down to ``to``
        (O(depth)); None if the pointers do not lead there within ``bound`` steps (a writer
        moved them meanwhile, or the nodes are in different trees)."""
        par, dep = self.parent, self.depth
        up: list[Hop] = []
        down: list[Hop] = []
        a, b = frm, to
        try:
            for _ in range(2 * bound + 2):
                if a == b:
                    return tuple(up + down[::-1])
                da, db = dep[a], dep[b]
                if da >= db:
                    pa = par[a]
                    if pa is None:
                        return None
                    up.append(Hop(pa[1], not pa[2]))
                    a = pa[0]
                if db > da or (da == db and a != b):
                    pb = par[b]
                    if pb is None:
                        return None
                    down.append(Hop(pb[1], pb[2]))
                    b = pb[0]
        except KeyError:
            return None
        return None

    def fundamental_cycles(
        self, adj: Adjacency, exclude: frozenset[int] = frozenset()
    ) -> list[tuple[str, tuple[Hop, ...]]]:
        """A cycle basis: one closed walk per edge off the forest, ``u`` → (tree) → ``v`` → the
        edge back to ``u`` (``adj`` the adjacency the forest was built from)."""
        tree = {p[1].id for p in self.parent.values() if p is not None}
        cycles: list[tuple[str, tuple[Hop, ...]]] = []
        seen: set[int] = set()
        for u in adj:
            for e, v, fwd in adj[u]:
                if e.id in exclude or e.id in tree or e.id in seen:
                    continue
                seen.add(e.id)
                inside = self.walk(u, v, len(self.comp_of))
                assert inside is not None  # u and v share a tree: e joins them
                cycles.append((u, (*inside, Hop(e, not fwd))))  # back from v to u
        return cycles


def closed_side(adj: Adjacency, a: str, b: str) -> tuple[set[str] | None, int]:
    """Whether ``a`` and ``b`` are connected: ``(None, visits)`` if so, else ``(side, visits)``
    with the nodes of the side that was closed off first. Two breadth-first searches take one
    node at a time, each time on the side whose next node leaves it with less work done
    (neighbours listed), so the work is at most about twice the smaller side's (or the
    detour's): a leaf cut off a hub is found closed before the hub's list is read."""
    seen = ({a}, {b})
    queues = (deque([a]), deque([b]))
    work = [0, 0]
    visits = 0
    while True:
        k = 0 if (work[0] + len(adj.get(queues[0][0], ()))
                  <= work[1] + len(adj.get(queues[1][0], ()))) else 1
        mine, other, q = seen[k], seen[1 - k], queues[k]
        u = q.popleft()
        visits += 1
        nbrs = adj.get(u, ())
        work[k] += len(nbrs)
        for _, v, _ in nbrs:
            if v in other:
                return None, visits
            if v not in mine:
                mine.add(v)
                q.append(v)
        if not q:
            return mine, visits


def reachable(adj: Adjacency, node: str) -> set[str]:
    """The nodes connected to ``node`` (walking edges either way), by a breadth-first search."""
    seen = {node}
    queue = deque([node])
    while queue:
        cur = queue.popleft()
        for _, nbr, _ in adj.get(cur, ()):
            if nbr not in seen:
                seen.add(nbr)
                queue.append(nbr)
    return seen
