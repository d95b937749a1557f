"""Blocks (biconnected components) and the block-cut tree, so that a search stays where paths are.

Every simple path from ``u`` to ``v`` passes through the same blocks and cut vertices, those on
the path from ``u`` to ``v`` in the block-cut tree; the simple paths are exactly the
concatenations of simple paths inside each of those blocks between its entry and exit vertices.
A block is a bridge (one edge), a set of parallel edges between two nodes, or a 2-connected
piece with its cycles. So:

- a query whose blocks are all bridges has exactly one path, read off the tree (no search);
- the paths through blocks of cycle ranks ``r_1, r_2, ...`` number at most ``2**(r_1 + r_2 +
  ...)`` (two paths within a block differ by an element of its cycle space), a bound that does
  not grow with cycles elsewhere in the component;
- a search restricted to the nodes of those blocks (:class:`Within`) finds the same paths as one
  over the whole graph and in the same order: a partial path that leaves them is a dead end
  (it would have to come back through the cut vertex it left by), and the hop distances to the
  goal of the nodes inside are the same (a shortest path never leaves them either).

The structure of a graph is computed lazily, one component at a time (Tarjan's algorithm, one
depth-first search), for one topology version: :func:`block_tree` keeps it per graph, keyed by
the graph's version, so it cannot go stale. It reads the adjacency only as ``adj.get(node, ())``
(explicit graphs, every edge listed at both ends).
"""

from __future__ import annotations

import bisect
import threading
import weakref
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..graph import Adjacency, Edge, GraphView, Hop
from ._best_first import fewest_hop_paths
from ._collect import take
from ._simple import simple_paths

__all__ = ["BlockTree", "Chain", "Within", "block_tree", "chain_paths"]


@dataclass(frozen=True)
class Chain:
    """The blocks every simple path from ``frm`` to ``to`` passes through, in order."""

    #: block indices, ``frm``'s first
    blocks: tuple[int, ...]
    #: the vertex each block is entered by (``frm``, then the cut vertices)
    entries: tuple[Any, ...]
    #: the vertex each block is left by (the cut vertices, then ``to``)
    exits: tuple[Any, ...]
    #: the sum of the blocks' cycle ranks (0: all bridges, exactly one path)
    rank: int


class BlockTree:
    """The blocks of the components computed so far of one adjacency at one ``version``.

    Each block has a *head*, the vertex the depth-first search entered it from (its parent in
    the block-cut tree); every other vertex of a block has it as its *home* (each vertex but a
    component's root has exactly one home: the block of the tree edge that reached it). So a
    vertex lies in block ``b`` iff its home is ``b`` or it is ``b``'s head, and the block-cut
    tree is: vertex → its home block → that block's head → ... up to the root.

    It holds node names and numbers only, no edges (they would keep the graph alive from a
    cache keyed weakly by the graph): the adjacency is passed to each method that reads it."""

    def __init__(self, version: Any) -> None:
        self.version = version
        #: vertex -> its home block (-1: the root of its component)
        self.home: dict[Any, int] = {}
        #: per block: head, edges, non-head vertices, depth in the tree, and for a bridge its
        #: other end (None for a block with cycles)
        self.head: list[Any] = []
        self.edges: list[int] = []
        self.size: list[int] = []
        self.depth: list[int] = []
        self.far: list[Any] = []
        #: work counter (vertices visited by the depth-first searches), for tests
        self.visits = 0
        self._lock = threading.Lock()

    def rank(self, b: int) -> int:
        """Block ``b``'s cycle rank: its edges - its vertices + 1."""
        return self.edges[b] - self.size[b]

    def has(self, node: Any) -> bool:
        return node in self.home

    # ------------------------------------------------------------------ building
    def add_component(self, adj: Adjacency, root: Any) -> None:
        """Compute the blocks of ``root``'s component (if not yet done): Tarjan's algorithm,
        iterative, parallel edges told apart by edge id (two of them between the same nodes
        close a cycle)."""
        with self._lock:
            if root in self.home:
                return
            self._tarjan(adj, root)

    def _tarjan(self, adj: Adjacency, root: Any) -> None:
        # vertices are numbered in discovery order; per-vertex tables are lists by number
        get = adj.get
        base = len(self.head)
        number: dict[Any, int] = {root: 0}
        nodes: list[Any] = [root]
        low: list[int] = [0]
        up: list[int] = [0]  # edges from a vertex to vertices discovered before it
        homes: list[int] = [-1]
        heads: list[Any] = []
        edges: list[int] = []
        sizes: list[int] = []
        fars: list[Any] = []
        stack: list[int] = [0]  # increasing: the open vertices not yet in a block
        work: list[tuple[int, Any, Iterator[tuple[Edge, Any, bool]], int]] = [
            (0, root, iter(get(root, ())), -1)]
        while work:
            dx, x, it, in_id = work[-1]
            for e, y, _ in it:
                eid = e.id
                if eid == in_id:
                    continue  # the tree edge back to the parent (a parallel edge is not it)
                dy = number.get(y)
                if dy is None:
                    dy = len(nodes)
                    number[y] = dy
                    nodes.append(y)
                    ys = get(y, ())
                    if len(ys) == 1:  # a leaf: a bridge, its own block (no descent)
                        low.append(dy)
                        up.append(1)
                        homes.append(base + len(heads))
                        heads.append(x)
                        edges.append(1)
                        sizes.append(1)
                        fars.append(y)
                        continue
                    low.append(dy)
                    up.append(1)
                    homes.append(-1)
                    stack.append(dy)
                    work.append((dy, y, iter(ys), eid))
                    break
                if dy < dx:  # an edge back to an ancestor (seen from its lower end only)
                    up[dx] += 1
                    if dy < low[dx]:
                        low[dx] = dy
            else:
                work.pop()
                if not work:
                    break
                dp = work[-1][0]
                lx = low[dx]
                if lx < low[dp]:
                    low[dp] = lx
                if lx >= dp:  # the parent separates x's subtree: one block, headed by it
                    b = base + len(heads)
                    at = bisect.bisect_left(stack, dx)
                    m = 0
                    for z in stack[at:]:
                        homes[z] = b
                        m += up[z]
                    sizes.append(len(stack) - at)
                    del stack[at:]
                    heads.append(work[-1][1])
                    edges.append(m)
                    fars.append(nodes[dx] if m == 1 else None)
        self.visits += len(nodes)
        # depths: blocks were closed children first, so the block holding a head comes later
        depths = [0] * len(heads)
        for k in range(len(heads) - 1, -1, -1):
            h = homes[number[heads[k]]]
            depths[k] = 1 if h < 0 else depths[h - base] + 2
        self.head += heads
        self.edges += edges
        self.size += sizes
        self.depth += depths
        self.far += fars
        # last: a vertex is "computed" once its blocks are in place
        self.home.update(zip(nodes, homes, strict=True))

    # ------------------------------------------------------------------ reading
    def chain(self, frm: Any, to: Any) -> Chain | None:
        """The blocks from ``frm`` to ``to`` (both computed, different); None when they are in
        different components. The work is the length of the block-cut tree path."""
        home, head, depth = self.home, self.head, self.depth
        # a position in the tree: a vertex (is_block False) or a block index (True)
        left: list[tuple[bool, Any]] = []
        right: list[tuple[bool, Any]] = []
        a: tuple[bool, Any] = (False, frm)
        b: tuple[bool, Any] = (False, to)

        def level(node: Any) -> int:
            h = home[node]
            return 0 if h < 0 else depth[h] + 1

        def parent(pos: tuple[bool, Any]) -> tuple[bool, Any] | None:
            if pos[0]:
                return (False, head[pos[1]])
            h = home[pos[1]]
            return None if h < 0 else (True, h)

        la, lb = level(frm), level(to)
        while a != b:
            if la >= lb:
                left.append(a)
                pa = parent(a)
                if pa is None:
                    return None  # two roots: two components
                a, la = pa, la - 1
            else:
                right.append(b)
                pb = parent(b)
                if pb is None:
                    return None
                b, lb = pb, lb - 1
        walk = [*left, a, *reversed(right)]
        blocks = tuple(int(pos[1]) for pos in walk if pos[0])
        entries = tuple(walk[i - 1][1] for i, pos in enumerate(walk) if pos[0])
        exits = tuple(walk[i + 1][1] for i, pos in enumerate(walk) if pos[0])
        return Chain(blocks, entries, exits, sum(self.rank(k) for k in blocks))

    def bridge_path(self, adj: Adjacency, chain: Chain) -> tuple[Hop, ...]:
        """The only path along a chain of bridges (``chain.rank`` 0): each bridge's edge found
        in the shorter adjacency list of its two ends."""
        hops = []
        for k, entry in zip(chain.blocks, chain.entries, strict=True):
            ends = (self.head[k], self.far[k])
            lists = (adj.get(ends[0], ()), adj.get(ends[1], ()))
            side = 0 if len(lists[0]) <= len(lists[1]) else 1
            edge, fwd = next((e, f) for e, nbr, f in lists[side] if nbr == ends[1 - side])
            hops.append(Hop(edge, fwd if entry == ends[side] else not fwd))
        return tuple(hops)

    def within(self, adj: Adjacency, chain: Chain) -> Within:
        """The adjacency restricted to the vertices of the chain's blocks."""
        return Within(adj, self.home, frozenset(chain.blocks),
                      frozenset(self.head[k] for k in chain.blocks))


class Within(Mapping[Any, Sequence[tuple[Edge, Any, bool]]]):
    """An adjacency restricted to the vertices of some blocks: a vertex is kept iff its home is
    one of them or it heads one of them; each kept vertex's list is filtered once, on first
    reading, in the original order (so searches break ties as they do on the whole graph)."""

    def __init__(
        self, adj: Adjacency, home: dict[Any, int], blocks: frozenset[int], heads: frozenset[Any]
    ) -> None:
        self._adj = adj
        self._home = home
        self._blocks = blocks
        self._heads = heads
        self._lists: dict[Any, tuple[tuple[Edge, Any, bool], ...]] = {}

    def keeps(self, node: Any) -> bool:
        return self._home.get(node) in self._blocks or node in self._heads

    def __getitem__(self, node: Any) -> tuple[tuple[Edge, Any, bool], ...]:
        got = self._lists.get(node)
        if got is None:
            if not self.keeps(node):
                raise KeyError(node)
            keeps = self.keeps
            got = self._lists[node] = tuple(m for m in self._adj.get(node, ()) if keeps(m[1]))
        return got

    def __iter__(self) -> Iterator[Any]:
        return (n for n in self._adj if self.keeps(n))

    def __len__(self) -> int:
        return sum(1 for _ in self)


#: graph -> the block structure of its current version (computed lazily per component)
_TREES: weakref.WeakKeyDictionary[Any, BlockTree] = weakref.WeakKeyDictionary()


def block_tree(view: GraphView, adj: Adjacency, frm: Any, keep: bool) -> BlockTree | None:
    """The block structure of ``view`` at its current version with ``frm``'s component
    computed: kept per graph (``keep``; else computed afresh and not stored). None when a
    writer was busy or the topology changed meanwhile (the caller searches without it)."""
    version = view._version_key()
    if view._cycle_rank(frm) is None:
        return None  # a writer is busy (or frm is unknown)
    tree = _TREES.get(view) if keep else None
    if tree is None or tree.version != version:
        tree = BlockTree(version)
    fresh = not tree.has(frm)
    if fresh:
        tree.add_component(adj, frm)
    if view._cycle_rank(frm) is None or view._version_key() != version:
        return None  # read while the tables moved: not a consistent structure
    if keep and fresh:
        _TREES[view] = tree
    return tree


def blocks_known(view: GraphView, frm: Any) -> bool:
    """Whether the block structure of ``frm``'s component is kept for the current version."""
    tree = _TREES.get(view)
    return tree is not None and tree.version == view._version_key() and tree.has(frm)


def chain_paths(
    view: GraphView,
    adj: Adjacency,
    frm: Any,
    to: Any,
    max_paths: int,
    expansions: int,
    keep: bool,
    banned_edges: frozenset[int] | set[int] = frozenset(),
    banned_nodes: frozenset[Any] | set[Any] = frozenset(),
) -> tuple[list[tuple[Hop, ...]], bool] | None:
    """Up to ``max_paths`` simple paths from ``frm`` to ``to`` (not through the banned edges
    and nodes), fewest hops first, and whether that is all of them, searched only through the
    blocks every such path crosses: the paths and their order are those of
    :func:`fewest_hop_paths` over the whole graph (Yen's algorithm, :func:`simple_paths`, over
    the same blocks when it runs out of ``expansions``), and the enumeration is known to be
    complete after ``2**(sum of those blocks' cycle ranks)`` paths. A chain of bridges is its
    one path, without a search. None when the structure could not be read consistently (a
    writer was busy): search the whole graph instead."""
    tree = block_tree(view, adj, frm, keep)
    if tree is None:
        return None
    chain = tree.chain(frm, to) if tree.has(to) and frm != to else None
    if chain is None:
        found: tuple[list[tuple[Hop, ...]], bool] | None = ([], True) if frm != to else None
    elif chain.rank == 0:
        path = tree.bridge_path(adj, chain)
        barred = any(h.edge.id in banned_edges or h.end in banned_nodes for h in path)
        found = ([] if barred else [path]), True
    else:
        within = tree.within(adj, chain)
        at_most = 2**chain.rank if chain.rank <= 30 else None
        found = fewest_hop_paths(within, frm, to, max_paths, expansions, banned_edges,
                                 banned_nodes, at_most=at_most)
        if found is None:
            found = take(simple_paths(within, frm, to, banned_edges, banned_nodes), max_paths)
    if view._cycle_rank(frm) is None or view._version_key() != tree.version:
        return None  # the topology moved during the search
    return found
