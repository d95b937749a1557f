"""Caches never change an answer; invalidation is exact."""

from __future__ import annotations

import contextlib

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import gsv

NODES = [f"n{i}" for i in range(6)]

ops = st.lists(
    st.one_of(
        st.tuples(st.just("add"), st.sampled_from(NODES), st.sampled_from(NODES),
                  st.floats(-5, 5), st.floats(0.01, 1.0)),
        st.tuples(st.just("remove"), st.integers(0, 50)),
        st.tuples(st.just("dep"), st.integers(0, 50), st.integers(0, 50), st.floats(-0.4, 0.4)),
        st.tuples(st.just("update"), st.floats(-1, 1)),
        st.tuples(st.just("query"), st.sampled_from(NODES), st.sampled_from(NODES),
                  st.floats(0.0, 10.0)),
    ),
    min_size=5, max_size=40,
)


def answer(g, frm, to, t, cache):
    g.cache = cache
    try:
        ds = g.derivations(frm, to, t=t, n=3)
        out = [(d.path, np.array(d.value.params), np.array(d.value.covariance)) for d in ds]
        const = g.derivations(frm, to, n=2) if all(
            e.is_constant for d in ds for e in d.edges) else None
        if const is not None:
            out += [(d.path, np.array(d.value.params)) for d in const]
        return out
    except gsv.GSVError as exc:
        return type(exc).__name__
    finally:
        g.cache = True


@settings(max_examples=60, deadline=None)
@given(ops)
def test_results_identical_with_and_without_caches(sequence):
    g = gsv.BasisGSV("g", gsv.Offset)
    sv = gsv.StateVariable("drift", gsv.Offset)
    sv.update(0.0, gsv.Offset(0.0, 0.1))
    sv.update(10.0, gsv.Offset(1.0, 0.1))
    g.add_edge("n0", "n5", sv)
    k = 10.0
    for op in sequence:
        if op[0] == "add" and op[1] != op[2]:
            g.add_edge(op[1], op[2], gsv.Offset(op[3], op[4]))
        elif op[0] == "remove" and g.edges:
            g.remove_edge(g.edges[op[1] % len(g.edges)])
        elif op[0] == "dep" and len(g.edges) >= 2:
            a, b = g.edges[op[1] % len(g.edges)], g.edges[op[2] % len(g.edges)]
            if a is not b and a.is_constant and b.is_constant:
                sa, sb = float(a.source.variance), float(b.source.variance)
                with contextlib.suppress(gsv.CovarianceError):
                    g.set_dependency(a, b, op[3] * np.sqrt(sa * sb))
        elif op[0] == "update":
            k += 1.0
            sv.update(k, gsv.Offset(op[1], 0.1))
        elif op[0] == "query" and op[1] in g and op[2] in g:
            cached = answer(g, op[1], op[2], op[3], True)
            again = answer(g, op[1], op[2], op[3], True)
            fresh = answer(g, op[1], op[2], op[3], False)
            for x in (again, fresh):
                assert type(x) is type(cached)
                if isinstance(cached, str):
                    assert x == cached
                else:
                    assert len(x) == len(cached)
                    for u, v in zip(cached, x, strict=True):
                        assert u[0] == v[0]
                        for a, b in zip(u[1:], v[1:], strict=True):
                            assert np.allclose(a, b, atol=1e-12, equal_nan=True)


def _same_answers(cached, others):
    for x in others:
        assert type(x) is type(cached)
        if isinstance(cached, str):
            assert x == cached
            continue
        assert len(x) == len(cached)
        for u, v in zip(cached, x, strict=True):
            assert u[0] == v[0]
            for a, b in zip(u[1:], v[1:], strict=True):
                assert np.allclose(a, b, rtol=1e-9, atol=1e-12, equal_nan=True)


transform_ops = st.lists(
    st.one_of(
        st.tuples(st.just("add"), st.sampled_from(NODES), st.sampled_from(NODES),
                  st.integers(0, 2**32 - 1), st.booleans()),
        st.tuples(st.just("remove"), st.integers(0, 50)),
        st.tuples(st.just("dep"), st.integers(0, 50), st.integers(0, 50), st.floats(-0.9, 0.9)),
        st.tuples(st.just("update"), st.integers(0, 2**32 - 1)),
        st.tuples(st.just("query"), st.sampled_from(NODES), st.sampled_from(NODES),
                  st.floats(0.0, 10.0)),
    ),
    min_size=5, max_size=40,
)


@given(transform_ops)
def test_transform_results_identical_with_and_without_caches(sequence):
    """The Offset test above for Transform: compiled plans pre-compose runs of constant edges
    with 6x6 Jacobians and covariances, dependencies couple 6x6 blocks, a sampled edge moves.
    The same queries with caches on (twice) and off give the same paths, values and
    covariances across topology changes, new samples and dependencies."""
    from helpers import random_transform

    g = gsv.BasisGSV("g", gsv.Transform)
    sv = gsv.StateVariable("drift", gsv.Transform)
    rng = np.random.default_rng(0)
    sv.update(0.0, random_transform(rng, ()))
    sv.update(10.0, random_transform(rng, ()))
    # a start with long constant runs, a loop and the sampled edge in the middle of a path
    for frm, to in (("n0", "n1"), ("n1", "n2"), ("n2", "n3"), ("n4", "n3"), ("n1", "n4")):
        g.add_edge(frm, to, random_transform(rng, ()))
    g.add_edge("n3", "n5", sv)
    k = 10.0
    for op in sequence:
        if op[0] == "add" and op[1] != op[2]:
            g.add_edge(op[1], op[2], random_transform(np.random.default_rng(op[3]), (),
                                                      cov=op[4]))
        elif op[0] == "remove" and g.edges:
            g.remove_edge(g.edges[op[1] % len(g.edges)])
        elif op[0] == "dep" and len(g.edges) >= 2:
            a, b = g.edges[op[1] % len(g.edges)], g.edges[op[2] % len(g.edges)]
            if a is not b and a.is_constant and b.is_constant:
                # rho La Lbᵀ keeps the pair's joint covariance PSD for |rho| <= 1
                la = np.linalg.cholesky(a.source.covariance + 1e-12 * np.eye(6))
                lb = np.linalg.cholesky(b.source.covariance + 1e-12 * np.eye(6))
                with contextlib.suppress(gsv.CovarianceError):
                    g.set_dependency(a, b, op[3] * la @ lb.T)
        elif op[0] == "update":
            k += 1.0
            sv.update(k, random_transform(np.random.default_rng(op[1]), ()))
        elif op[0] == "query" and op[1] in g and op[2] in g:
            cached = answer(g, op[1], op[2], op[3], True)
            again = answer(g, op[1], op[2], op[3], True)
            fresh = answer(g, op[1], op[2], op[3], False)
            _same_answers(cached, (again, fresh))


def test_invalidation_is_exact():
    g = gsv.BasisGSV("g", gsv.Transform)
    e1 = g.add_edge("a", "b", gsv.Transform.from_components([1, 0, 0]))
    e2 = g.add_edge("b", "c", gsv.Transform.from_components([0, 1, 0]))
    other = g.add_edge("x", "y", gsv.Transform.identity())
    sv = gsv.StateVariable("c->d", gsv.Transform)
    sv.update(0.0, gsv.Transform.identity())
    sv.update(1.0, gsv.Transform.from_components([0, 0, 2]))
    g.add_edge("c", "d", sv)
    d = g.derivation("a", "d", t=0.5)
    # changes off the path keep the derivation valid and its value unchanged
    g.remove_edge(other)
    g.add_edge("y", "z", gsv.Transform.identity())
    g.add_node("island")
    assert d.is_valid
    assert np.allclose(d.evaluate(0.5).translation, [1, 1, 1])
    # a new sample of an edge on the path is seen at once (no stale value)
    sv.update(2.0, gsv.Transform.from_components([0, 0, 4]))
    assert np.allclose(d.evaluate(1.5).translation, [1, 1, 3])
    # a dependency set on the path's constant edges re-plans the pre-composed run
    g2 = gsv.BasisGSV("g2", gsv.Offset)
    a = g2.add_edge("p", "q", gsv.Offset(1.0, 1.0))
    b = g2.add_edge("q", "r", gsv.Offset(1.0, 1.0))
    d2 = g2.derivation("p", "r")
    assert float(d2.evaluate().variance) == 2.0
    g2.set_dependency(a, b, 0.5)
    assert float(d2.evaluate().variance) == 3.0
    assert float(g2.relationship("p", "r").variance) == 3.0
    # removing an edge of the path invalidates it; the query re-derives
    g.remove_edge(e2)
    assert not d.is_valid
    g.add_edge("b", "c", gsv.Transform.from_components([0, 5, 0]))
    assert np.allclose(g.relationship("a", "d", t=0.5).translation, [1, 5, 1])
    del e1


def test_constant_runs_are_precomposed():
    g = gsv.BasisGSV("chain", gsv.Transform)
    for i in range(10):
        g.add_edge(f"f{i}", f"f{i + 1}", gsv.Transform.from_components([1.0, 0, 0],
                                                                      covariance=np.eye(6) * 1e-4))
    d = g.derivation("f0", "f10")
    plan = d._compiled(g._dependency_table(), g._version_key())
    assert len(plan) == 1  # one frozen factor
    g.cache = False
    uncached = d.evaluate()
    g.cache = True
    assert d.evaluate().allclose(uncached, atol=1e-15)


# ---------------------------------------------------------------- bounded caches
def test_every_cache_is_bounded_under_many_distinct_queries():
    """Distinct queries (tree pairs, cyclic pairs, constant results) never grow a cache beyond
    its bound; the bound is the documented CACHE_SIZE unless changed."""
    from gsv.graph import CACHE_SIZE

    g = gsv.BasisGSV("many", gsv.Offset)
    for i in range(1, 120):
        g.add_edge(f"t{i // 2}", f"t{i}", gsv.Offset(1.0, 0.01))
    for i in range(30):
        g.add_edge(f"c{i}", f"c{(i + 1) % 30}", gsv.Offset(1.0, 0.01))
    g.add_edge("e1", "e2", gsv.Offset(0.5, 0.1))
    g.add_edge("e2", "e3", gsv.Offset(0.5, 0.1))
    g.set_dependency(*g.edges[-2:], 0.001)
    caches = (g._path_cache, g._result_cache, g._joint_checked)
    assert all(c.maxsize == CACHE_SIZE for c in caches)
    # A bound of 10 and 100 rounds: each cache is offered 7.5-10 times more distinct keys than
    # it may hold (as with the former bound of 40 and 400 rounds), so every cache fills up and
    # then evicts on most queries; a quarter of the queries for the same proof.
    for c in caches:
        c.maxsize = 10
    seen = 0
    for k in range(100):
        a, b = k % 120, (k * 37 + 1) % 120
        if a != b:
            g.relationship(f"t{a}", f"t{b}")
            g.relationship(f"c{a % 30}", f"c{b % 30}", max_paths=1 + k % 5)
            seen += 1
        g.relationship("e1", "e3", t=float(k))
        assert all(len(c) <= 10 for c in caches)
    assert seen > 75 and all(len(c) == 10 for c in caches)  # each one filled, then evicted


def test_lru_keeps_what_is_used():
    from gsv.graph import LRUCache

    c: LRUCache[str, int] = LRUCache(3)
    c["a"], c["b"], c["c"] = 1, 2, 3
    assert c.get("a") == 1  # a is now the most recently used
    c["d"] = 4
    assert "b" not in c and "a" in c and len(c) == 3
