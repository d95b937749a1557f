"""Path enumeration: Yen's algorithm against brute force, boundedness on cyclic graphs, and the
search restricted to the blocks between a query's nodes."""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest
from helpers import brute_force_paths, multigraph_gsv, multigraphs
from hypothesis import given, settings
from hypothesis import strategies as st

import gsv
from gsv.search import _blocks, candidate_paths, fewest_hop_paths, simple_paths
from gsv.search import _simple as _search


@given(multigraphs())
def test_yen_enumerates_exactly_the_simple_paths_fewest_hops_first(case):
    n, edges = case
    g = multigraph_gsv(n, edges)
    adj = g._adjacency()
    got = [tuple((h.edge.id, h.forward) for h in p) for p in simple_paths(adj, "n0", f"n{n - 1}")]
    expected = brute_force_paths(adj, "n0", f"n{n - 1}")
    assert sorted(got) == sorted(expected)
    assert len(set(got)) == len(got)
    lengths = [len(p) for p in got]
    assert lengths == sorted(lengths)
    for p in simple_paths(adj, "n0", f"n{n - 1}"):
        nodes = ["n0"] + [h.end for h in p]
        assert len(set(nodes)) == len(nodes)  # simple: no node (hence no edge) twice


def grid(k: int) -> gsv.BasisGSV:
    g = gsv.BasisGSV("grid", gsv.Offset)
    for i in range(k):
        for j in range(k):
            if i + 1 < k:
                g.add_edge(f"{i},{j}", f"{i + 1},{j}", gsv.Offset(1.0, 0.01))
            if j + 1 < k:
                g.add_edge(f"{i},{j}", f"{i},{j + 1}", gsv.Offset(1.0, 0.01))
    return g


def test_enumeration_is_bounded_on_a_graph_with_many_cycles(monkeypatch):
    """A 12x12 grid has astronomically many simple corner-to-corner paths (more than 10^20);
    a query enumerates only max_paths of them, shortest first, and says it was not exhaustive.
    The work is bounded: at most 1 + K·L breadth-first searches for K paths of length <= L."""
    calls = []
    real = _search.shortest_path

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(_search, "shortest_path", counting)
    g = grid(12)
    ds = g.derivations("0,0", "11,11", n=3, max_paths=20)
    assert ds.tried == 20 and not ds.exhaustive
    assert all(len(d) == 22 for d in ds)  # the shortest corner-to-corner paths have 22 hops
    assert len(calls) <= 1 + 21 * 22


def test_paths_are_cached_by_topology_version():
    g = grid(4)
    first = candidate_paths(g, "0,0", "3,3", 10, g._path_cache)
    assert candidate_paths(g, "0,0", "3,3", 10, g._path_cache)[0] is first[0]
    g.add_edge("0,0", "3,3", gsv.Offset(6.0))
    again = candidate_paths(g, "0,0", "3,3", 10, g._path_cache)
    assert again[0] is not first[0]
    assert len(again[0][0]) == 1  # the new direct edge is now the shortest path


@pytest.mark.parametrize("k", [3, 4])
def test_every_path_found_when_limit_allows(k):
    g = grid(k)
    ds = g.derivations("0,0", f"{k - 1},{k - 1}", n=10_000, max_paths=100_000)
    assert ds.exhaustive
    assert len(ds) == len(brute_force_paths(g._adjacency(), "0,0", f"{k - 1},{k - 1}"))


@given(st.integers(2, 60), st.integers(0, 2**31 - 1), st.booleans())
def test_tree_fast_path_equals_search(n, seed, add_cycle):
    """In a tree component the only path is found by walking to the common ancestor; with a
    cycle the graph is searched. Both agree with the search without caches."""
    rng = np.random.default_rng(seed)
    g = gsv.BasisGSV("tree", gsv.Offset)
    for i in range(1, n):
        p = int(rng.integers(0, i))
        if rng.random() < 0.5:
            g.add_edge(f"n{p}", f"n{i}", gsv.Offset(float(i)))
        else:
            g.add_edge(f"n{i}", f"n{p}", gsv.Offset(float(i)))
    if add_cycle and n > 2:
        g.add_edge("n0", f"n{n - 1}", gsv.Offset(0.5))
    g.add_node("alone")
    for _ in range(5):
        a, b = (f"n{int(x)}" for x in rng.choice(n, 2, replace=False))
        fast = g.derivations(a, b, n=2)
        g.cache = False
        slow = g.derivations(a, b, n=2)
        g.cache = True
        assert [d.path for d in fast] == [d.path for d in slow]
        assert np.allclose([float(d.value.value) for d in fast],
                           [float(d.value.value) for d in slow])
    with pytest.raises(gsv.NoPathError):
        g.relationship("n0", "alone")


def _cost_grid(n, seed):
    """An n×n 4-connected grid of Traversability costs, each move stored in both directions
    with its own random cost; and the same costs as a scipy sparse matrix."""
    from scipy.sparse import lil_matrix

    rng = np.random.default_rng(seed)
    g = gsv.BasisGSV("grid", gsv.Traversability)
    w = lil_matrix((n * n, n * n))
    for i in range(n):
        for j in range(n):
            for a, b in ((i + 1, j), (i, j + 1), (i - 1, j), (i, j - 1)):
                if 0 <= a < n and 0 <= b < n:
                    c = float(rng.uniform(0.1, 10.0))
                    g.add_edge(f"{i},{j}", f"{a},{b}", gsv.Traversability(c))
                    w[i * n + j, a * n + b] = c
    return g, w.tocsr()


@pytest.mark.parametrize("seed", range(4))
def test_the_default_route_of_least_cost_is_dijkstras(seed):
    """A route type's default query finds the route of best utility, not the best of the 64
    fewest-hop candidates: on 6×6 grids of random costs (each move stored both ways, edges
    walked forward only) it equals scipy's Dijkstra (it was up to 20 % more expensive)."""
    from scipy.sparse.csgraph import dijkstra

    g, w = _cost_grid(6, seed)
    want = dijkstra(w, indices=0)[35]
    assert float(g.relationship("0,0", "5,5").cost) == pytest.approx(want, rel=1e-12)
    ds = g.derivations("0,0", "5,5", n=3)
    assert float(ds[0].value.cost) == pytest.approx(want, rel=1e-12)
    # the 64 shortest, and the 3 best routes that are not among them
    assert not ds.exhaustive and 64 <= len(ds.candidates) <= 67


def test_the_default_link_route_is_the_widest():
    """A relay chain of six 1 Mbit/s hops beats 70 two-hop routes of 1 kbit/s (more than the
    64 fewest-hop candidates): the default query answers 1 Mbit/s (it answered 1 kbit/s)."""
    g = gsv.BasisGSV("net", gsv.Link)
    g.add_edge("rover", "DSN", gsv.Link(1e3, symmetric=True))
    prev = "rover"
    for k in range(6):
        g.add_edge(prev, f"relay{k}", gsv.Link(1e6, symmetric=True))
        prev = f"relay{k}"
    g.add_edge(prev, "DSN", gsv.Link(1e6, symmetric=True))
    for k in range(70):
        g.add_edge("rover", f"h{k}", gsv.Link(2e3, symmetric=True))
        g.add_edge(f"h{k}", "DSN", gsv.Link(1e3, symmetric=True))
    assert float(g.relationship("rover", "DSN").rate) == 1e6
    assert float(g.relationship("DSN", "rover").rate) == 1e6
    assert g.derivation("rover", "DSN").path[1] == "relay0"


class _Lattice:
    """An infinite lattice whose moves go +i (cost 1) and +j (cost 2) only."""

    version = 0

    def has_node(self, node):
        return isinstance(node, tuple)

    def edges_from(self, node):
        i, j = node
        return [((i + 1, j), gsv.Traversability(1.0)), ((i, j + 1), gsv.Traversability(2.0))]


def test_the_default_search_of_an_infinite_implicit_graph_ends():
    """Yen's spur searches on an infinite implicit graph never ended where no spur path was
    left (a query that never returned); each now stops at a multiple of the first search's
    work, and the whole search at its budget: both routes of (0,0)→(1,1) come back, not
    exhaustive; an unreachable node is a SearchBudgetError, not a hang."""
    g = gsv.ImplicitGSV("lattice", gsv.Traversability, _Lattice())
    ds = g.derivations((0, 0), (1, 1), n=2)
    assert sorted(d.path for d in ds) == [((0, 0), (0, 1), (1, 1)), ((0, 0), (1, 0), (1, 1))]
    assert not ds.exhaustive
    assert float(g.relationship((0, 0), (2, 1)).cost) == 4.0
    with pytest.raises(gsv.SearchBudgetError, match="expanded 3000 nodes without finding"):
        g.relationship((5, 5), (0, 0), search_budget=3000)
    with pytest.raises(gsv.SearchBudgetError, match="budget of 3000 expanded nodes"):
        g.relationship((5, 5), (0, 0), avoid=[(9, 9)], search_budget=3000)


def test_avoid_and_prefer_take_an_implicit_graphs_tuple_nodes():
    """avoid=/prefer= name an implicit graph's nodes as it does, tuples included (refused as
    'not node names' before); a basis graph still refuses a tuple."""
    g = gsv.ImplicitGSV("lattice", gsv.Traversability, _Lattice())
    d = g.derivation((0, 0), (1, 1), avoid=[(1, 0)])
    assert d.path == ((0, 0), (0, 1), (1, 1))
    assert g.derivation((0, 0), (1, 1), prefer=[(0, 1)]).path == ((0, 0), (0, 1), (1, 1))
    b = gsv.BasisGSV("b", gsv.Traversability)
    b.add_edge("x", "y", gsv.Traversability(1.0))
    with pytest.raises(gsv.ArgumentTypeError, match="takes node names"):
        b.derivation("x", "y", avoid=[(1, 0)])


def test_a_hinted_search_of_an_infinite_implicit_graph_stops_when_no_more_paths_come():
    """prefer= on an infinite lattice enumerated partial paths best first until the whole
    budget (100 000 expansions, 5 s) was spent looking for 62 more paths that do not exist; it
    now stops after 20x the first path's work (at least 1000) without a new one, as Yen's spur
    searches do: both paths, not exhaustive."""
    g = gsv.ImplicitGSV("lattice", gsv.Traversability, _Lattice())
    ds = g.derivations((0, 0), (1, 1), n=4, prefer=[(0, 1)])
    assert sorted(d.path for d in ds) == [((0, 0), (0, 1), (1, 1)), ((0, 0), (1, 0), (1, 1))]
    assert ds[0].path == ((0, 0), (0, 1), (1, 1))  # the preferred one (cost 3 against 3)
    assert not ds.exhaustive
    stats = ds.search_stats
    assert stats is not None and stats.stalled and stats.budget_hit
    assert stats.expanded <= 1100  # the last path came after a few; then 1000 without one
    # a priority that leads to the goal: still the cheapest route, found first
    far = g.derivations((0, 0), (3, 2), n=1, prefer=[(1, 0)],
                        priority=lambda p: float(p.value.cost))
    assert float(far[0].value.cost) == 7.0


@pytest.mark.parametrize("t", [None, 0.0])
def test_the_fast_lane_does_not_skip_the_best_route(t):
    """relationship(max_paths=1) of a route type bound the one fewest-hop candidate (rate 1)
    where the query's route search finds the best (rate 100), so the answer depended on the
    cache; now the fast lane leaves a truncated route query to the search."""
    g = gsv.BasisGSV("net", gsv.Link)
    g.add_edge("A", "B", gsv.Link(1.0, symmetric=True))
    g.add_edge("A", "X", gsv.Link(100.0, symmetric=True))
    g.add_edge("X", "B", gsv.Link(100.0, symmetric=True))
    for _ in range(2):  # and again, from whatever was cached
        assert float(g.relationship("A", "B", t, max_paths=1).rate) == 100.0
    g.cache = False
    assert float(g.relationship("A", "B", t, max_paths=1).rate) == 100.0


def test_a_search_budget_is_part_of_the_cached_answer():
    """The t=None result cache was keyed without search_budget: a small-budget query's answer
    (1 derivation) was served to the default query after it."""
    class Grid:
        def has_node(self, node):
            return isinstance(node, tuple) and all(0 <= x < 4 for x in node)

        def edges_from(self, node):
            i, j = node
            return [((a, b), gsv.Traversability(1.0)) for a, b in ((i + 1, j), (i, j + 1))
                    if a < 4 and b < 4]

    g = gsv.ImplicitGSV("grid", gsv.Traversability, Grid())
    small = g.derivations((0, 0), (3, 3), n=5, search_budget=20)
    full = g.derivations((0, 0), (3, 3), n=5)
    assert len(full) == 5 and full.tried > small.tried


def _keys(paths):
    return [tuple((h.edge.id, h.forward) for h in p) for p in paths]


@st.composite
def looped_multigraphs(draw: st.DrawFn) -> tuple[int, list[tuple[int, int]]]:
    """A random tree of 2 to 14 nodes plus up to 6 extra edges (loops, parallel edges), its
    edges in a random order and direction (ties between paths follow the insertion order)."""
    n = draw(st.integers(2, 14))
    edges = [(draw(st.integers(0, i - 1)), i) for i in range(1, n)]
    extra = st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda p: p[0] != p[1])
    edges += draw(st.lists(extra, max_size=6))
    edges = [(b, a) if draw(st.booleans()) else (a, b) for a, b in edges]
    return n, draw(st.permutations(edges))


@settings(max_examples=120, deadline=None)
@given(looped_multigraphs(), st.data())
def test_the_search_within_the_blocks_is_the_search_of_the_whole_graph(case, data):
    """Restricted to the blocks of the block-cut tree path, the enumeration gives the simple
    paths brute force finds, and exactly the paths, in the order, of the same enumeration over
    the whole graph; it knows it is complete once it has 2**(the blocks' cycle rank) paths;
    the blocks hold exactly the nodes of those paths, and their cycle ranks add up to the
    component's."""
    n, edges = case
    g = multigraph_gsv(n, edges)
    g.add_edge("x", "y", gsv.Offset(1.0))  # another component
    adj = g._adjacency()
    tree = _blocks.block_tree(g, adj, "n0", keep=True)
    assert tree is not None and not tree.has("x")
    assert sum(tree.rank(k) for k in range(len(tree.head))) == g._cycle_rank("n0")
    pairs = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(
        lambda p: p[0] != p[1]), min_size=1, max_size=6))
    for a, b in ((f"n{i}", f"n{j}") for i, j in pairs):
        expected = brute_force_paths(adj, a, b)
        chain = tree.chain(a, b)
        assert chain is not None
        assert set(tree.within(adj, chain)) == {a} | {e for p in expected
                                               for eid, fwd in p
                                               for e in (g._edge_map()[eid].frm,
                                                         g._edge_map()[eid].to)}
        assert len(expected) <= 2**chain.rank
        if chain.rank == 0:
            assert _keys([tree.bridge_path(adj, chain)]) == expected
        max_paths = data.draw(st.sampled_from([1, 2, 3, 1000]))
        got = _blocks.chain_paths(g, adj, a, b, max_paths, 100_000, keep=True)
        whole = fewest_hop_paths(adj, a, b, max_paths, 100_000)
        assert got is not None and whole is not None
        assert _keys(got[0]) == _keys(whole[0])  # the same paths in the same order
        assert [len(p) for p in got[0]] == sorted(len(p) for p in got[0])
        assert set(_keys(got[0])) <= set(expected)
        assert len(got[0]) == min(max_paths, len(expected))
        if got[1]:
            assert sorted(_keys(got[0])) == sorted(expected)
        assert got[1] or len(expected) >= max_paths
        assert got[1] or not whole[1]
        if len(expected) < max_paths:
            assert got[1]
    assert _blocks.chain_paths(g, adj, "n0", "x", 10, 100_000, keep=True) == ([], True)


def _star_with_one_loop(leaves: int) -> gsv.BasisGSV:
    g = gsv.BasisGSV("star", gsv.Offset)
    for i in range(leaves):
        g.add_edge("root", f"n{i}", gsv.Offset(1.0))
    g.add_edge("n0", "n1", gsv.Offset(1.0))
    return g


def test_a_loop_elsewhere_leaves_a_query_to_its_own_blocks(monkeypatch):
    """A star of 2000 leaves with one edge between two of them: a query between two other
    leaves crosses bridges only, its one path read off the block-cut tree without a search;
    a query through the loop searches the loop's block and its bridge only and knows it has
    every path after two. The blocks are computed once per topology version."""
    g = _star_with_one_loop(2000)
    searched = []
    real = _blocks.fewest_hop_paths

    def counting(adj, src, dst, *args, **kwargs):
        searched.append((src, dst))
        return real(adj, src, dst, *args, **kwargs)

    read = []
    real_item = _blocks.Within.__getitem__

    def reading(self, node):
        read.append(node)
        return real_item(self, node)

    monkeypatch.setattr(_blocks, "fewest_hop_paths", counting)
    monkeypatch.setattr(_blocks.Within, "__getitem__", reading)
    paths, exhaustive = candidate_paths(g, "n5", "n36", 64, g._path_cache)
    assert exhaustive and [d.path for d in g.derivations("n5", "n36")] == [("n5", "root", "n36")]
    assert [[h.end for h in p] for p in paths] == [["root", "n36"]]
    assert searched == [] and read == []
    paths, exhaustive = candidate_paths(g, "n0", "n7", 2, g._path_cache)
    assert exhaustive and [[h.end for h in p] for p in paths] == [["root", "n7"],
                                                                  ["n1", "root", "n7"]]
    assert searched == [("n0", "n7")] and set(read) <= {"n0", "n1", "root", "n7"}
    for i in range(10, 40):
        g.relationship(f"n{i}", f"n{i + 50}")
    assert _blocks._TREES[g].visits == 2001  # one depth-first search of the component
    g.add_edge("n2", "n3", gsv.Offset(1.0))
    assert len(candidate_paths(g, "n2", "n9", 64, g._path_cache)[0]) == 2
    assert _blocks._TREES[g].visits == 2001  # a new version: computed afresh
    gone = weakref.ref(g)
    del g, paths
    gc.collect()
    assert gone() is None  # the structure kept for it holds no edge, nothing of the graph


def test_the_blocks_follow_the_topology():
    """Loops added and removed, in a basis GSV and across the GSVs of a composite: the paths
    are always those of the whole-graph search (no stale block structure)."""
    a = gsv.BasisGSV("a", gsv.Offset)
    b = gsv.BasisGSV("b", gsv.Offset)
    for i in range(5):
        a.add_edge(f"n{i}", f"n{i + 1}", gsv.Offset(1.0))
        b.add_edge(f"n{i + 5}", f"n{i + 6}", gsv.Offset(1.0))
    c = gsv.CompositeGSV("c", [a, b])

    def check(view, frm, to, count):
        adj = view._adjacency()
        got, exhaustive = candidate_paths(view, frm, to, 64, view._path_cache)
        assert exhaustive and len(got) == count
        assert _keys(got) == _keys(fewest_hop_paths(adj, frm, to, 64, 100_000)[0])
        assert sorted(_keys(got)) == sorted(brute_force_paths(adj, frm, to))

    check(c, "n0", "n10", 1)
    loop = a.add_edge("n1", "n4", gsv.Offset(1.0))
    check(a, "n0", "n5", 2)
    check(c, "n0", "n10", 2)
    across = b.add_edge("n3", "n7", gsv.Offset(1.0))  # n3 is a's: a loop through both GSVs
    check(c, "n0", "n10", 4)
    check(c, "n6", "n10", 3)  # n6 lies on the loops too
    check(b, "n6", "n10", 1)
    a.remove_edge(loop)
    check(c, "n0", "n10", 2)
    check(a, "n0", "n5", 1)
    b.remove_edge(across)
    check(c, "n0", "n10", 1)
