"""Work counters, not times: topology changes, queries and unknown-node errors cost what the path
(or the name) costs, not what the graph costs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import gsv
from gsv.graph._gsv import _SUGGEST_ALL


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
    for i in range(n - 1):
        g.add_edge(f"n{i}", f"n{i + 1}", gsv.Offset(1.0, 0.01))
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
    assert sorted(map(sorted, comps)) == sorted(sorted(c.nodes) for c in g._comps.values())
    for c in g._comps.values():
        edges = {e.id for n in c.nodes for e, _, _ in g._adj[n]}
        assert c.edges == len(edges)
    rng = np.random.default_rng(len(g.nodes))
    nodes = g.nodes
    for _ in range(20):
        a, b = (nodes[int(i)] for i in rng.integers(0, len(nodes), 2))
        ca = g._comps[g._comp_of[a]]
        if a == b or g._comp_of[a] != g._comp_of[b] or ca.edges != len(ca.nodes) - 1:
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
