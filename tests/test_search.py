"""Path enumeration: Yen's algorithm against brute force, and boundedness on cyclic graphs."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import brute_force_paths, multigraph_gsv, multigraphs
from hypothesis import given
from hypothesis import strategies as st

import gsv
from gsv.search import _simple as _search
from gsv.search import candidate_paths, simple_paths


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
