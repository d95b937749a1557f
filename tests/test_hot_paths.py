"""The hot paths' shortcuts give exactly what the plain formulas give.

``is_identity`` compares with a cached identity instead of a broadcast ``np.eye``;
``Transform.core.compose_jacobians`` skips broadcast views for one value; ``best_first_paths``
reads each expanded path's node set once. Each is checked against the plain formula or a brute
force enumeration (exact comparisons: the computations are the same, not merely close).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import brute_force_paths, multigraph_gsv, multigraphs
from hypothesis import given, settings

import gsv
from gsv.derive._jacobians import is_identity
from gsv.search._best_first import PartialPath, best_first_paths, fewest_hop_paths

BATCHES = [(), (1,), (3, 2)]


def _plain_is_identity(j: np.ndarray, d: int) -> bool:
    return bool(np.array_equal(j, np.broadcast_to(np.eye(d), j.shape)))


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("d", [1, 3, 6])
def test_is_identity_matches_the_plain_comparison(batch, d):
    rng = np.random.default_rng(7)
    eye = np.broadcast_to(np.eye(d), batch + (d, d))
    cases = [np.array(eye), -0.0 * (1 - np.array(eye)) + np.array(eye), rng.normal(size=eye.shape)]
    if batch:
        one_off = np.array(eye)
        one_off[(0,) * len(batch) + (d - 1, 0)] = 1e-300
        nan = np.array(eye)
        nan[(0,) * len(batch) + (0, 0)] = np.nan
        cases += [one_off, nan]
    for j in cases:
        assert is_identity(j, d) == _plain_is_identity(j, d)
    assert is_identity(np.array(eye), d)
    assert not is_identity(rng.normal(size=eye.shape), d)


def test_is_identity_of_a_wrong_size_raises_as_before():
    with pytest.raises(ValueError):
        _plain_is_identity(np.eye(3), 6)
    with pytest.raises(ValueError):
        is_identity(np.eye(3), 6)


def _poses(batch: tuple[int, ...], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = int(np.prod(batch)) if batch else 1
    xi = rng.normal(size=(n, 6))
    return np.asarray(gsv.Transform.exp(xi.reshape(batch + (6,)) if batch else xi[0])._params)


@pytest.mark.parametrize(("ba", "bb"), [((), ()), ((1,), ()), ((), (3, 2)), ((3, 2), (3, 2)),
                                        ((1,), (3, 2)), ((3, 1), (1, 2))])
def test_transform_compose_jacobians_equal_the_broadcast_formula(ba, bb):
    from gsv.relations import _se3

    a, b = _poses(ba, 1), _poses(bb, 2)
    ja, jb = gsv.Transform.core.compose_jacobians(a, b)
    batch = np.broadcast_shapes(ba, bb)
    assert ja.shape == jb.shape == batch + (6, 6)
    assert np.array_equal(ja, np.broadcast_to(np.eye(6), batch + (6, 6)))
    assert np.array_equal(jb, np.broadcast_to(_se3.adjoint(a), batch + (6, 6)))
    assert not ja.flags.writeable and not jb.flags.writeable
    ident = gsv.Transform.core.identity_params()
    assert np.array_equal(ident, np.eye(4)) and ident.flags.writeable  # a fresh array each call
    ident[0, 0] = 2.0
    assert np.array_equal(gsv.Transform.core.identity_params(), np.eye(4))


@settings(max_examples=40, deadline=None)
@given(multigraphs())
def test_best_first_paths_are_the_simple_paths_fewest_hops_first(case):
    n, edges = case
    g = multigraph_gsv(n, edges)
    adj = g._adjacency()
    expected = brute_force_paths(adj, "n0", f"n{n - 1}")
    seen: list[PartialPath] = []

    def screen(p: PartialPath) -> bool:
        seen.append(p)
        return True

    for heuristic in (False, True):
        got = [tuple((h.edge.id, h.forward) for h in p) for p in best_first_paths(
            adj, "n0", f"n{n - 1}", t=None, sample=lambda h, t: None,
            screen=None if heuristic else screen, heuristic=heuristic)]
        assert sorted(got) == sorted(expected)
        assert [len(p) for p in got] == sorted(len(p) for p in got)
    for p in seen:  # the stored end node and node set agree with the hops
        assert p.node == p.hops[-1].end
        assert p.nodes == frozenset(p.nodes_in_order)
        assert len(p.nodes_in_order) == len(p) + 1
    fewest = fewest_hop_paths(adj, "n0", f"n{n - 1}", max_paths=1000, budget=10_000)
    assert fewest is not None
    assert sorted(tuple((h.edge.id, h.forward) for h in p) for p in fewest[0]) == sorted(expected)


def test_locate_at_one_time_equals_the_batch_path():
    from gsv.timelines._lookup import locate

    rng = np.random.default_rng(11)
    times = np.cumsum(rng.uniform(0.01, 2.0, 50))
    for t in np.concatenate([rng.uniform(times[0] - 1, times[-1] + 1, 200), times]):
        i1, s1, dt1 = locate(times, np.asarray(t))
        ib, sb, dtb = locate(times, np.asarray([t]))
        assert (int(i1), float(s1), float(dt1)) == (int(ib[0]), float(sb[0]), float(dtb[0]))


def test_scalar_compose_jacobians_of_one_value_are_plain_ones():
    core = gsv.Offset.core
    for a, b in [(np.ones(1), np.ones(1)), (np.ones((3, 1)), np.ones(1)), (np.ones((2, 1)),) * 2]:
        ja, jb = core.compose_jacobians(a, b)
        shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1]) + (1, 1)
        assert ja.shape == jb.shape == shape and (ja == 1).all() and (jb == 1).all()


def test_a_one_time_query_defers_each_hops_rate_until_it_is_read(monkeypatch):
    """The default interpolation defers the rate (central differences per hop): a query that
    does not read it pays nothing for it; read, it is what the eager formula gives."""
    core_type = type(gsv.Offset.core)
    real = core_type.interpolation_derivative
    calls = []

    def counted(self, a, b, s, dt):
        calls.append(1)
        return real(self, a, b, s, dt)

    monkeypatch.setattr(core_type, "interpolation_derivative", counted)
    g = gsv.BasisGSV("chain", gsv.Offset)
    for k in range(3):
        sv = gsv.StateVariable(f"e{k}", gsv.Offset)
        sv.update_many(np.arange(5.0), gsv.Offset((k + 1.0) * np.arange(5.0), variance=0.01))
        g.add_edge(f"n{k}", f"n{k + 1}", sv)
    v = g.relationship("n0", "n3", 2.5)
    assert calls == []
    rate = v.derivative
    assert len(calls) == 3
    assert float(np.asarray(rate).reshape(-1)[0]) == pytest.approx(1.0 + 2.0 + 3.0, rel=1e-6)
