"""Work counters, not times: topology changes, queries and unknown-node errors cost what the path
(or the name) costs, not what the graph costs."""

from __future__ import annotations

import gc
import itertools
import weakref

import numpy as np
import pytest

import gsv
from gsv.graph._args import _SUGGEST_ALL
from gsv.search import candidate_paths


class CountingDict(dict):
    """An adjacency that counts the lookups made in it."""

    lookups = 0

    def get(self, key, default=None):
        CountingDict.lookups += 1
        return super().get(key, default)

    def __contains__(self, key):
        CountingDict.lookups += 1
        return super().__contains__(key)

    def __getitem__(self, key):
        CountingDict.lookups += 1
        return super().__getitem__(key)


def _chain(n):
    g = gsv.BasisGSV("chain", gsv.Offset)
    # one value for every edge: values are immutable, and edges are independent unless a
    # dependency says otherwise, so this is the same graph as n - 1 equal values, built without
    # validating n - 1 new Offsets (which was most of the cost of the large chains)
    one = gsv.Offset(1.0, 0.01)
    for i in range(n - 1):
        g.add_edge(f"n{i}", f"n{i + 1}", one)
    g._adj = CountingDict(g._adj)
    return g


def _work_after_changes(n):
    """Counters for: a first query, then five rounds of (add a leaf edge, query, remove it,
    query), in the middle of a chain of ``n`` nodes."""
    g = _chain(n)
    mid = 200
    out = []
    CountingDict.lookups = 0
    assert float(g.relationship(f"n{mid}", f"n{mid + 6}").value) == pytest.approx(6.0)
    out.append(("first query", CountingDict.lookups))
    for k in range(5):
        before = dict(g.stats)
        CountingDict.lookups = 0
        e = g.add_edge(f"n{mid + 3}", f"leaf{k}", gsv.Offset(1.0))
        assert float(g.relationship(f"n{mid}", f"leaf{k}").value) == pytest.approx(4.0)
        g.remove_edge(e)
        assert float(g.relationship(f"n{mid}", f"n{mid + 6}").value) == pytest.approx(6.0)
        out.append((f"round {k}", CountingDict.lookups,
                    g.stats["component_visits"] - before["component_visits"]))
    return out


def test_topology_changes_and_queries_do_not_grow_with_the_graph():
    small = _work_after_changes(400)
    large = _work_after_changes(6000)
    assert small == large  # identical work, 15 times more nodes
    for row in small[1:]:
        assert row[1] < 60 and row[2] <= 4  # a few lookups and relabels per change


def test_adding_a_cycle_and_splitting_costs_the_smaller_side():
    g = _chain(3000)
    before = g.stats["component_visits"]
    e = g.add_edge("n10", "n14", gsv.Offset(4.0))  # a cycle: no relabelling
    assert g.stats["component_visits"] == before
    assert len(g.derivations("n10", "n14", n=2)) == 2
    g.remove_edge(e)  # still connected through the chain: found by a short detour search
    assert g.stats["component_visits"] - before < 20
    cut = next(x for x in g.edges if (x.frm, x.to) == ("n2990", "n2991"))
    before = g.stats["component_visits"]
    g.remove_edge(cut)  # splits off 9 nodes: only they are visited and relabelled
    assert g.stats["component_visits"] - before < 40
    with pytest.raises(gsv.NoPathError, match="one of 2991 nodes.*one of 9 nodes"):
        g.relationship("n0", "n2999")


@pytest.mark.parametrize("n", [_SUGGEST_ALL + 500, 6 * _SUGGEST_ALL])
def test_unknown_node_error_does_bounded_work(n):
    g = gsv.BasisGSV("big", gsv.Offset)
    for i in range(n):
        g.add_node(f"node{i}")
    g._adj = CountingDict(g._adj)
    CountingDict.lookups = 0
    with pytest.raises(gsv.UnknownNodeError) as info:
        g.relationship("node1", "nod1234")
    assert "node1234" in info.value.suggestions  # one edit away
    assert CountingDict.lookups < 3000  # independent of n (a fixed set of candidate names)
    with pytest.raises(gsv.UnknownNodeError, match=f"\\(\\+{n - 20} more\\)"):
        g.relationship("node1", "zzzz")


def _check_tables(g):
    """The incrementally kept components and forest agree with a recomputation from scratch."""
    comps = g.components()
    assert sorted(map(sorted, comps)) == sorted(sorted(c.nodes) for c in g._forest.comps.values())
    for c in g._forest.comps.values():
        edges = {e.id for n in c.nodes for e, _, _ in g._adj[n]}
        assert c.edges == len(edges)
    rng = np.random.default_rng(len(g.nodes))
    nodes = g.nodes
    for _ in range(20):
        a, b = (nodes[int(i)] for i in rng.integers(0, len(nodes), 2))
        ca = g._forest.comps[g._forest.comp_of[a]]
        if a == b or g._forest.comp_of[a] != g._forest.comp_of[b] or ca.edges != len(ca.nodes) - 1:
            continue
        walked = g._tree_path(a, b)
        if walked is None:  # a stale forest is repaired, then used
            walked = g._tree_path(a, b)
        assert walked is not None and walked[0] is not None
        hops = walked[0]
        assert hops[0].start == a and hops[-1].end == b
        assert all(h.end == k.start for h, k in itertools.pairwise(hops))
        assert len({h.end for h in hops}) == len(hops)  # simple: the only path of a tree


def test_incremental_components_agree_with_a_recomputation():
    rng = np.random.default_rng(3)
    g = gsv.BasisGSV("churn", gsv.Offset)
    live = []
    for step in range(400):
        r = rng.random()
        if r < 0.55 or len(live) < 3:
            a, b = (f"v{int(i)}" for i in rng.choice(40, 2, replace=False))
            live.append(g.add_edge(a, b, gsv.Offset(1.0)))
        elif r < 0.93:
            g.remove_edge(live.pop(int(rng.integers(len(live)))))
        else:
            node = g.nodes[int(rng.integers(len(g.nodes)))]
            g.remove_node(node)
            live = [e for e in live if e.gsv is not None]
        if step % 10 == 0:
            _check_tables(g)
    _check_tables(g)


def test_one_loop_in_a_large_tree_costs_the_loop_not_the_tree():
    """A component of cycle rank r has at most 2**r simple paths between two nodes: once they
    are found the enumeration is exhaustive, without searching the rest of the tree."""
    small, large = _chain(3000), _chain(6000)
    for g in (small, large):
        g.add_edge("n100", "n110", gsv.Offset(10.0, 5.0))
        CountingDict.lookups = 0
        ds = g.derivations("n102", "n108", n=2)
        assert ds.exhaustive and ds.tried == 2
        g.work = CountingDict.lookups
    assert small.work == large.work


class CountingAdjacency(CountingDict):
    """Also counts whole-graph reads: a copy or an iteration costs one per node."""

    def copy(self):
        CountingDict.lookups += len(self)
        return super().copy()

    def __iter__(self):
        CountingDict.lookups += len(self)
        return super().__iter__()

    def items(self):
        CountingDict.lookups += len(self)
        return super().items()


def _composite_work_after_changes(n):
    """A composite of a chain of ``n`` nodes and a small basis joined at ``n203``: counters for
    a first query, then rounds of (add an edge in one constituent, query through both, remove
    it, query), alternating constituents, and a round of add/remove_constituent."""
    big = _chain(n)
    small = gsv.BasisGSV("small", gsv.Offset)
    small.add_edge("n203", "s0", gsv.Offset(2.0, 0.01))
    small.add_edge("s0", "s1", gsv.Offset(3.0, 0.01))
    comp = gsv.CompositeGSV("comp", [big, small])
    big._adj = CountingAdjacency(big._adj)
    small._adj = CountingAdjacency(small._adj)
    comp._shadow._adj = CountingAdjacency(comp._shadow._adj)
    out = []
    CountingDict.lookups = 0
    assert float(comp.relationship("n200", "s1").value) == pytest.approx(8.0)
    out.append(("first query", CountingDict.lookups))
    for k in range(6):
        target, at = (big, "n205") if k % 2 == 0 else (small, "s1")
        before = dict(comp.stats)
        CountingDict.lookups = 0
        e = target.add_edge(at, f"leaf{k}", gsv.Offset(1.0))
        expected = 6.0 if target is big else 9.0
        assert float(comp.relationship("n200", f"leaf{k}").value) == pytest.approx(expected)
        target.remove_edge(e)
        assert float(comp.relationship("n200", "s1").value) == pytest.approx(8.0)
        with pytest.raises(gsv.NoPathError):
            comp.relationship("n200", f"leaf{k}")  # the leaf stays, alone
        out.append((f"round {k}", CountingDict.lookups,
                    comp.stats["component_visits"] - before["component_visits"]))
    extra = gsv.BasisGSV("extra", gsv.Offset)
    extra.add_edge("s1", "x0", gsv.Offset(1.0, 0.01))
    CountingDict.lookups = 0
    comp.add_constituent(extra)  # costs the edges of extra, not of the chain
    assert float(comp.relationship("n200", "x0").value) == pytest.approx(9.0)
    comp.remove_constituent(extra)
    assert "x0" not in comp
    out.append(("constituent", CountingDict.lookups))
    return out


def test_composite_topology_changes_and_queries_do_not_grow_with_the_graph():
    small = _composite_work_after_changes(400)
    large = _composite_work_after_changes(6000)
    assert small == large  # identical work, 15 times more nodes
    for row in small[1:-1]:
        assert row[1] < 120 and row[2] <= 8  # a few lookups and relabels per change


def test_a_discarded_composite_is_forgotten_by_its_constituents():
    b = gsv.BasisGSV("b", gsv.Offset)
    b.add_edge("a", "b", gsv.Offset(1.0))
    comp = gsv.CompositeGSV("c", [b])
    outer = gsv.CompositeGSV("o", [comp])
    assert float(outer.relationship("a", "b").value) == pytest.approx(1.0)
    refs = [weakref.ref(comp), weakref.ref(outer)]
    assert len(b._listeners) == 2
    del comp, outer
    gc.collect()
    assert all(r() is None for r in refs)  # the listeners did not keep them alive
    b.add_edge("b", "c", gsv.Offset(1.0))  # and the next change drops the dead references
    assert b._listeners == ()


def _random_source(rng):
    # distinct variances: no two candidate paths tie, so every composite picks the same one
    return gsv.Offset(float(rng.normal()), float(rng.uniform(0.01, 1.0)))


def _compare_with_fresh(comp, rng):
    """``comp`` answers as a composite freshly built from its constituents, and its merged
    graph's incremental tables agree with a recomputation."""
    fresh = gsv.CompositeGSV("fresh", list(comp.constituents))
    assert set(comp.nodes) == set(fresh.nodes)
    assert {e.id for e in comp.edges} == {e.id for e in fresh.edges}
    for node in comp.nodes:
        assert sorted(e.id for e in comp.edges_of(node)) == sorted(
            e.id for e in fresh.edges_of(node))
    fresh_components = fresh.components()
    assert sorted(map(sorted, comp.components())) == sorted(map(sorted, fresh_components))
    _check_tables(comp._shadow)
    _check_tables(fresh._shadow)
    bases = comp._basis_graphs()
    assert all(any(e.gsv is b for b in bases) for e in comp.edges)  # owners unchanged
    nodes = comp.nodes
    for _ in range(8):
        if len(nodes) < 2:
            break
        a, b = (nodes[int(i)] for i in rng.choice(len(nodes), 2, replace=False))
        assert comp._component_size(a) == fresh._component_size(a) == len(
            next(c for c in fresh_components if a in c))
        assert comp._cycle_rank(a) == fresh._cycle_rank(a)
        want, want_all = candidate_paths(fresh, a, b, 64, fresh._path_cache)
        got, got_all = candidate_paths(comp, a, b, 64, comp._path_cache)
        assert got_all == want_all
        if want_all:  # the same candidate paths (perhaps in another order among equals)
            assert sorted(tuple(h.edge.id for h in p) for p in got) == sorted(
                tuple(h.edge.id for h in p) for p in want)
        if not want:
            with pytest.raises(gsv.NoPathError):
                comp.relationship(a, b)
        elif want_all and len(want) <= 4:  # the same answer (no ties: distinct variances)
            d, w = comp.derivation(a, b), fresh.derivation(a, b)
            assert [h.edge.id for h in d.hops] == [h.edge.id for h in w.hops]
            np.testing.assert_allclose(float(d.value.value), float(w.value.value),
                                       rtol=1e-12, atol=1e-12)


def test_incremental_composites_agree_with_freshly_built_ones():
    rng = np.random.default_rng(8)
    bases = [gsv.BasisGSV(f"b{k}", gsv.Offset) for k in range(4)]
    inner = gsv.CompositeGSV("inner", bases[:2])
    outer = gsv.CompositeGSV("outer", [inner, bases[2]])
    spare = bases[3]  # goes in and out of inner and outer
    names = [f"v{k}" for k in range(24)]
    for step in range(400):
        r = rng.random()
        b = bases[int(rng.integers(len(bases)))]
        if r < 0.5 and sum(len(x.edges) for x in bases) < 30:  # sparse: few cycles
            x, y = rng.choice(names, 2, replace=False)
            b.add_edge(str(x), str(y), _random_source(rng))
        elif r < 0.8 and b.edges:
            b.remove_edge(b.edges[int(rng.integers(len(b.edges)))])
        elif r < 0.87:
            b.add_node(str(rng.choice(names)))
        elif r < 0.93 and b.nodes:
            b.remove_node(b.nodes[int(rng.integers(len(b.nodes)))])
        else:
            host = inner if rng.random() < 0.5 else outer
            if any(spare is c for c in host.constituents):
                host.remove_constituent(spare)
            else:
                host.add_constituent(spare)
            if rng.random() < 0.3 and any(bases[2] is c for c in outer.constituents):
                outer.remove_constituent(bases[2])
            elif not any(bases[2] is c for c in outer.constituents):
                outer.add_constituent(bases[2])
        if step % 10 == 0:
            _compare_with_fresh(inner, rng)
            _compare_with_fresh(outer, rng)
    _compare_with_fresh(inner, rng)
    _compare_with_fresh(outer, rng)
    # detaching everything leaves an empty merged graph
    for c in list(outer.constituents)[1:]:
        outer.remove_constituent(c)
    for c in list(inner.constituents)[1:]:
        inner.remove_constituent(c)
    assert set(outer.nodes) == set(inner.constituents[0].nodes)
    _check_tables(outer._shadow)


def _constituent_work(n):
    big = _chain(n)
    small = gsv.BasisGSV("small", gsv.Offset)
    small.add_edge("n203", "s0", gsv.Offset(2.0, 0.01))
    comp = gsv.CompositeGSV("comp", [small])
    before = comp.stats["component_visits"]
    comp.add_constituent(big)  # more edges enter than stay: the merge is rebuilt, big's copied
    assert float(comp.relationship("n200", "s0").value) == pytest.approx(5.0)
    comp.remove_constituent(big)  # more leave than stay: rebuilt from small alone
    assert set(comp.nodes) == {"n203", "s0"}
    _check_tables(comp._shadow)
    return comp.stats["component_visits"] - before


def test_a_large_constituent_enters_and_leaves_without_edge_by_edge_work():
    assert _constituent_work(400) == _constituent_work(6000) < 10


@pytest.mark.parametrize("how", ["relationship", "derivation"])
def test_a_constant_path_at_many_times_is_one_value_broadcast(how):
    """A path of constant edges asked at more times than a chunk (8192) is computed once and
    broadcast, as at fewer times: it materialized 416 B per time before (83 MB here)."""
    import tracemalloc

    g = gsv.BasisGSV("constant", gsv.Transform)
    g.add_edge("a", "b", gsv.Transform.from_components([1.0, 2.0, 3.0],
                                                        covariance=np.eye(6) * 1e-3))
    g.add_edge("c", "b", gsv.Transform.from_components([1.0, 0.0, 0.0]))
    tt = np.linspace(0.0, 1.0, 200_000)
    d = g.derivation("a", "c", t=0.0) if how == "derivation" else None
    tracemalloc.start()
    try:
        v = g.relationship("a", "c", tt) if d is None else d.evaluate(tt)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * tt.size  # the times, not the values
    assert v.as_matrix().shape == (200_000, 4, 4) and v.covariance.shape == (200_000, 6, 6)
    one = g.relationship("a", "c")
    assert np.allclose(v.as_matrix()[[0, -1]], one.as_matrix())
    assert np.allclose(v.covariance[[0, 123_456]], one.covariance)


def test_a_hub_node_costs_its_changed_chunk_not_its_degree():
    """A star of 600 leaves: the hub's neighbour list reads as the tuple it stands for (order
    kept through removals, old lists held by readers unchanged), and cutting a leaf off the hub
    looks at the leaf's side only (one node visited, not the hub's 600 neighbours)."""
    g = gsv.BasisGSV("star", gsv.Offset)
    edges = [g.add_edge("hub", f"leaf{i}", gsv.Offset(float(i))) for i in range(600)]
    held = g._adj["hub"]
    assert list(held) == [(e, f"leaf{i}", True) for i, e in enumerate(edges)]
    assert len(held) == 600 and g.edges_of("hub") == tuple(edges)
    for k in (599, 0, 300, 129, 128, 127):
        before = g.stats["component_visits"]
        g.remove_edge(edges[k])
        assert g.stats["component_visits"] - before == 1
    keep = [e for i, e in enumerate(edges) if i not in (599, 0, 300, 129, 128, 127)]
    assert g.edges_of("hub") == tuple(keep)
    assert [e for e, _, _ in g._adj["leaf5"]] == [edges[5]]
    assert len(held) == 600 and held[0][0] is edges[0]  # a reader's list stays as it was
    assert float(g.relationship("leaf5", "leaf9").value) == 4.0
    e = g.add_edge("leaf7", "hub", gsv.Offset(1.0))  # a parallel edge, the other way
    assert [x for x in g._adj["hub"]][-1] == (e, "leaf7", False)
    assert len(g.derivations("hub", "leaf7", n=3)) == 2
    for x in keep[40:]:
        g.remove_edge(x)
    assert isinstance(g._adj["hub"], tuple)  # small again: a plain tuple
    assert g.edges_of("hub") == (*keep[:40], e)
    _check_tables(g)
