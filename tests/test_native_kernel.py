"""The compiled kernel ``gsv._core.TransformPath`` against gsv's Python path.

References: gsv's own Python functions (``locate``, ``_slerp`` with ``interval_data``,
``_slerp_rate``, ``hermite_params``, ``compose_params``, ``transport``, the closed-form inverse,
``J Σ_joint Jᵀ`` with the adjoint Jacobians of /work/shared/CONVENTIONS.md) on the same sample
arrays, and the public query ``BasisGSV.relationship`` (value, ``derivative``, ``covariance``
with ``set_dependency``) on the same chain. Agreement is to 1e-12 relative (the kernel repeats
SciPy's Log/Exp formulas step by step; only the order of sums may differ). Chains are seeded
random: constants and sampled hops (linear, hold, Hermite), inverted hops, sample arrays read
from an offset (``lo > 0``, spare NaN slots around), intervals of 1e-9 rad and near pi, query
times exactly on samples and at the ends.
"""

from __future__ import annotations

import gc
import threading
from dataclasses import dataclass

import numpy as np
import pytest
from helpers import assert_ulps_close
from scipy.spatial.transform import Rotation

import gsv
from gsv.relations import _se3
from gsv.relations._transform import TransformCore, _slerp, _slerp_rate
from gsv.timelines._lookup import locate

core = pytest.importorskip("gsv._core")

CORE = TransformCore()
REL = 1e-12
CODES = {"linear": core.LINEAR, "hold": core.HOLD, "hermite": core.HERMITE}


def assert_close(got: np.ndarray, want: np.ndarray, what: str = "") -> None:
    """Agreement to 1e-12 of the larger of 1 and the reference's largest entry."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{what}: shapes {got.shape} and {want.shape}"
    scale = max(1.0, float(np.max(np.abs(want)))) if want.size else 1.0
    err = float(np.max(np.abs(got - want))) if want.size else 0.0
    assert err <= REL * scale, f"{what}: differ by {err:.3g} (scale {scale:.3g})"


# ---------------------------------------------------------------- chains and their Python answer
@dataclass
class Hop:
    inverted: bool
    matrix: np.ndarray | None = None  # a constant
    times: np.ndarray | None = None  # sampled: times[lo:hi], params[lo:hi] of larger arrays
    params: np.ndarray | None = None
    lo: int = 0
    hi: int = 0
    interp: int = 0  # core.LINEAR, core.HOLD or core.HERMITE
    rate: np.ndarray | None = None  # a constant's rate (6,)
    rates: np.ndarray | None = None  # sampled: the samples' stored rates (cap, 6)
    cov: np.ndarray | None = None  # a constant's covariance (6, 6)
    covs: np.ndarray | None = None  # sampled: the samples' covariances (cap, 6, 6)


def rigid(rot: Rotation, t: np.ndarray) -> np.ndarray:
    m = np.zeros((*t.shape[:-1], 4, 4))
    m[..., :3, :3] = rot.as_matrix()
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def sampled_hop(rng: np.random.Generator, n: int, interp: int, inverted: bool) -> Hop:
    """n samples covering at least [0, 10], in arrays with spare slots on both sides (NaN, so
    that reading outside [lo, hi) would show), some intervals tiny (1e-9 rad) or near pi."""
    inner = np.sort(rng.uniform(0.0, 10.0, max(n - 2, 0)))
    times = np.concatenate([[-rng.uniform(0.01, 1.0)], inner, [10.0 + rng.uniform(0.01, 1.0)]])
    times = times[:n] if n < 2 else times
    rots = Rotation.random(n, random_state=rng)
    quats = rots.as_quat()
    for i in range(n - 1):  # special intervals: rotate sample i+1 from sample i by a chosen angle
        kind = rng.integers(4)
        if kind < 2:
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            angle = 1e-9 if kind == 0 else np.pi - 1e-6
            turn = Rotation.from_rotvec(axis * angle)
            quats[i + 1] = (Rotation.from_quat(quats[i]) * turn).as_quat()
    params = rigid(Rotation.from_quat(quats), rng.normal(size=(n, 3)) * 3.0)
    lo = int(rng.integers(0, 3))
    cap = lo + n + int(rng.integers(0, 3))
    t_all = np.full(cap, np.nan)
    p_all = np.full((cap, 4, 4), np.nan)
    t_all[lo : lo + n] = times
    p_all[lo : lo + n] = params
    rates = None
    if interp == core.HERMITE or rng.random() < 0.5:
        rates = np.full((cap, 6), np.nan)
        rates[lo : lo + n] = rng.normal(size=(n, 6))
    covs = None
    if rng.random() < 0.7:
        covs = np.full((cap, 6, 6), np.nan)
        covs[lo : lo + n] = spd(rng, n)
    return Hop(inverted, times=t_all, params=p_all, lo=lo, hi=lo + n, interp=interp,
               rates=rates, covs=covs)


def spd(rng: np.random.Generator, n: int) -> np.ndarray:
    """n covariances >= 0.5 I (so that small cross blocks keep the joint covariance valid)."""
    a = rng.normal(size=(n, 6, 6)) * 0.3
    return a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(6)


def random_chain(rng: np.random.Generator, n_hops: int) -> list[Hop]:
    hops = []
    for _ in range(n_hops):
        inverted = bool(rng.integers(2))
        if rng.random() < 0.25:
            m = rigid(Rotation.random(random_state=rng), rng.normal(size=3))
            rate = rng.normal(size=6) if rng.random() < 0.5 else None
            cov = spd(rng, 1)[0] if rng.random() < 0.7 else None
            hops.append(Hop(inverted, matrix=m, rate=rate, cov=cov))
        else:
            interp = [core.LINEAR, core.HOLD, core.HERMITE][int(rng.choice(3, p=[0.5, 0.25,
                                                                                  0.25]))]
            hops.append(sampled_hop(rng, int(rng.integers(2, 30)), interp, inverted))
    return hops


def bind(hops: list[Hop]) -> core.TransformPath:
    path = core.TransformPath(len(hops))
    for k, h in enumerate(hops):
        if h.matrix is not None:
            path.set_constant(k, h.matrix, h.inverted, h.rate, h.cov)
        else:
            path.set_sampled(k, h.times, h.params, h.lo, h.hi, h.interp, h.inverted, h.rates,
                             h.covs)
    return path


def python_hop(h: Hop, tt: np.ndarray) -> np.ndarray:
    """gsv's Python answer for one hop at times tt (inside its samples)."""
    if h.matrix is not None:
        m = np.broadcast_to(h.matrix, tt.shape + (4, 4))
    else:
        times, params = h.times[h.lo : h.hi], h.params[h.lo : h.hi]
        if len(times) == 1:
            m = np.broadcast_to(params[0], tt.shape + (4, 4))
        else:
            i, s, dt = locate(times, tt)
            if h.interp == core.HOLD:
                m = params[np.where(s >= 1.0, i + 1, i)]
            elif h.interp == core.HERMITE:
                r = h.rates[h.lo : h.hi]
                m = CORE.hermite_params(params[i], params[i + 1], r[i], r[i + 1], s, dt)[0]
            else:
                a, b = params[i], params[i + 1]
                m = _slerp(a, b, CORE.interval_data(a, b), s)[0]
    return _se3.inverse(m) if h.inverted else m


def python_path(hops: list[Hop], tt: np.ndarray) -> np.ndarray:
    out = python_hop(hops[0], tt)
    for h in hops[1:]:
        out = CORE.compose_params(out, python_hop(h, tt))
    return out


def python_hop_rate(h: Hop, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """gsv's Python value and left tangent rate of one hop along the path at times tt."""
    zero = np.zeros(tt.shape + (6,))
    if h.matrix is not None:
        m = np.broadcast_to(h.matrix, tt.shape + (4, 4))
        eta = zero if h.rate is None else np.broadcast_to(h.rate, tt.shape + (6,))
    else:
        times, params = h.times[h.lo : h.hi], h.params[h.lo : h.hi]
        if len(times) == 1:
            m, eta = np.broadcast_to(params[0], tt.shape + (4, 4)), zero
        else:
            i, s, dt = locate(times, tt)
            if h.interp == core.HOLD:
                j = np.where(s >= 1.0, i + 1, i)
                m = params[j]
                eta = zero if h.rates is None else h.rates[h.lo : h.hi][j]
            elif h.interp == core.HERMITE:
                r = h.rates[h.lo : h.hi]
                m, eta = CORE.hermite_params(params[i], params[i + 1], r[i], r[i + 1], s, dt)
            else:
                a, b = params[i], params[i + 1]
                phi = CORE.interval_data(a, b)
                m, step, pos = _slerp(a, b, phi, s)
                eta = _slerp_rate(a[..., :3, :3], phi, step, pos, dt)
    if h.inverted:
        return _se3.inverse(m), CORE.transport_inverse(m, eta)
    return m, eta


def python_path_rate(hops: list[Hop], tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """gsv's path_rate: every hop's rate transported by the product of the hops before it."""
    prefix, total = python_hop_rate(hops[0], tt)
    for h in hops[1:]:
        m, eta = python_hop_rate(h, tt)
        total = total + CORE.transport(prefix, m, eta)
        prefix = CORE.compose_params(prefix, m)
    return prefix, total


def python_hop_cov(h: Hop, tt: np.ndarray) -> np.ndarray | None:
    """A hop's stored covariance at tt: linear in covariance between samples (held in 'hold'),
    as gsv's SampleLookup."""
    if h.matrix is not None:
        return None if h.cov is None else np.broadcast_to(h.cov, tt.shape + (6, 6))
    if h.covs is None:
        return None
    times, covs = h.times[h.lo : h.hi], h.covs[h.lo : h.hi]
    if len(times) == 1:
        return np.broadcast_to(covs[0], tt.shape + (6, 6))
    i, s, _ = locate(times, tt)
    if h.interp == core.HOLD:
        return covs[np.where(s >= 1.0, i + 1, i)]
    return covs[i] + s[..., None, None] * (covs[i + 1] - covs[i])


def python_path_cov(
    hops: list[Hop], deps: list[tuple[int, int, np.ndarray]], tt: np.ndarray
) -> np.ndarray:
    """Σ = J Σ_joint Jᵀ with J_i = +Ad(P_{i-1}) (forward hop), -Ad(P_i) (inverted hop), as
    /work/shared/CONVENTIONS.md and gsv's derive covariance, symmetrized."""
    prefix = np.broadcast_to(np.eye(4), tt.shape + (4, 4))
    jac = []
    total = np.zeros(tt.shape + (6, 6))
    for h in hops:
        before = prefix
        prefix = CORE.compose_params(prefix, python_hop(h, tt))
        j = -_se3.adjoint(prefix) if h.inverted else _se3.adjoint(before)
        jac.append(j)
        c = python_hop_cov(h, tt)
        if c is not None:
            total = total + j @ c @ np.swapaxes(j, -1, -2)
    for i, k, c in deps:
        term = jac[i] @ c @ np.swapaxes(jac[k], -1, -2)
        total = total + term + np.swapaxes(term, -1, -2)
    return 0.5 * (total + np.swapaxes(total, -1, -2))


def random_deps(rng: np.random.Generator, n_hops: int) -> list[tuple[int, int, np.ndarray]]:
    pairs = [(i, j) for i in range(n_hops) for j in range(i + 1, n_hops)]
    pick = rng.permutation(len(pairs))[: min(len(pairs), 9)]
    return [(pairs[p][0], pairs[p][1], rng.uniform(-0.01, 0.01, (6, 6))) for p in pick]


def bind_deps(path: core.TransformPath, deps: list[tuple[int, int, np.ndarray]]) -> None:
    index = np.array([(i, j) for i, j, _ in deps], dtype=np.int64).reshape(-1, 2)
    blocks = np.array([c for *_, c in deps]).reshape(-1, 6, 6)
    path.set_dependencies(index, blocks)


def query_times(rng: np.random.Generator, hops: list[Hop], m: int) -> np.ndarray:
    """Random times inside every hop's samples, every sample time there, and the ends."""
    sampled = [h for h in hops if h.matrix is None]
    lo = max([h.times[h.lo] for h in sampled], default=0.0)
    hi = min([h.times[h.hi - 1] for h in sampled], default=10.0)
    exact = np.concatenate([h.times[h.lo : h.hi] for h in sampled] or [np.zeros(0)])
    exact = exact[(exact >= lo) & (exact <= hi)]
    return np.concatenate([rng.uniform(lo, hi, m), exact, [lo, hi]])


# ---------------------------------------------------------------- native == Python
@pytest.mark.parametrize("seed", range(8))
def test_random_chains_match_python(seed: int) -> None:
    rng = np.random.default_rng(seed)
    hops = random_chain(rng, int(rng.integers(1, 11)))
    path = bind(hops)
    tt = query_times(rng, hops, 40)
    want = python_path(hops, tt)
    got, covered = path.evaluate_many(tt)
    assert covered
    assert not got.flags.writeable
    assert_close(got, want, f"seed {seed}: batch")
    srt = np.sort(tt)  # increasing times: each hop starts from the previous time's interval
    got, covered = path.evaluate_many(srt)
    assert covered
    assert_close(got, python_path(hops, srt), f"seed {seed}: increasing batch")
    back = srt[::-1]
    assert_close(path.evaluate_many(back)[0], python_path(hops, back), f"seed {seed}: decreasing")
    for t in tt[:: max(1, len(tt) // 6)]:  # single times: the same answers
        one = path.evaluate(float(t))
        assert one is not None and one.shape == (4, 4) and not one.flags.writeable
        assert_close(one, python_path(hops, np.asarray(t)), f"seed {seed}: t={t!r}")


def test_special_intervals_match_python() -> None:
    """Every interval tiny (1e-9 rad), near pi, or exactly zero, linear and inverted."""
    rng = np.random.default_rng(7)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for angle in (0.0, 1e-9, 1e-4, 1e-3, 2e-3, np.pi - 1e-6, np.pi - 1e-3, 3.0):
        a = Rotation.random(random_state=rng)
        b = a * Rotation.from_rotvec(axis * angle)
        params = rigid(Rotation.concatenate([a, b]), rng.normal(size=(2, 3)))
        for inverted in (False, True):
            h = Hop(inverted, times=np.array([1.0, 2.0]), params=params, hi=2)
            tt = np.array([1.0, 1.0 + 1e-12, 1.25, 1.5, 1.999, 2.0])
            got, covered = bind([h]).evaluate_many(tt)
            assert covered
            assert_close(got, python_path([h], tt), f"angle {angle}")


def test_hold_and_exact_sample_times() -> None:
    """Hold: the sample at or before t; at the last sample, the last one; linear at a sample
    time: that sample's rotation exactly (C_a Exp(0))."""
    rng = np.random.default_rng(3)
    h = sampled_hop(rng, 6, core.HOLD, False)
    times, params = h.times[h.lo : h.hi], h.params[h.lo : h.hi]
    path = bind([h])
    for k in range(6):
        got = path.evaluate(float(times[k]))
        assert got is not None
        assert_ulps_close(got, params[k], 0, f"hold at sample {k}")
    mid = 0.5 * (times[2] + times[3])
    assert_ulps_close(path.evaluate(mid), params[2], 0, "hold between samples")
    h.interp = core.LINEAR
    lin = bind([h])
    for k in range(5):
        got = lin.evaluate(float(times[k]))
        assert got is not None
        assert_close(got, params[k], f"linear at sample {k}")


def test_one_sample_covers_its_time_only() -> None:
    rng = np.random.default_rng(4)
    for interp in (core.LINEAR, core.HOLD):
        h = sampled_hop(rng, 1, interp, True)
        t0 = float(h.times[h.lo])
        path = bind([h])
        got = path.evaluate(t0)
        assert got is not None
        assert_close(got, _se3.inverse(h.params[h.lo]), "one sample")
        assert path.evaluate(t0 + 1e-9) is None
        assert path.evaluate(t0 - 1e-9) is None


def test_threads_give_the_same_answers() -> None:
    rng = np.random.default_rng(5)
    hops = random_chain(rng, 10)
    path = bind(hops)
    tt = query_times(rng, hops, 3000)
    one, c1 = path.evaluate_many(tt, threads=1)
    two, c2 = path.evaluate_many(tt, threads=2)
    auto, c0 = path.evaluate_many(tt)
    assert c1 and c2 and c0
    assert_ulps_close(two, one, 0, "two threads")
    assert_ulps_close(auto, one, 0, "automatic")
    assert_close(one[::97], python_path(hops, tt[::97]), "thread batch")


def test_batch_strided_and_empty() -> None:
    rng = np.random.default_rng(6)
    hops = random_chain(rng, 4)
    path = bind(hops)
    tt = query_times(rng, hops, 20)
    got, covered = path.evaluate_many(tt[::3])
    assert covered
    assert_close(got, python_path(hops, tt[::3]), "strided times")
    empty, covered = path.evaluate_many(np.zeros(0))
    assert covered and empty.shape == (0, 4, 4)


@pytest.mark.parametrize("seed", range(8))
def test_rates_match_python(seed: int) -> None:
    """Rates: the slerp interpolant's exact rate, held samples' stored rates, constants' given
    rates, inverted hops' -Ad(F^-1) eta, all transported along the path (gsv's path_rate)."""
    rng = np.random.default_rng(50 + seed)
    hops = random_chain(rng, int(rng.integers(1, 11)))
    path = bind(hops)
    tt = query_times(rng, hops, 30)
    want_m, want_r = python_path_rate(hops, tt)
    got_m, got_r, covered = path.evaluate_many_rate(tt)
    assert covered and not got_r.flags.writeable and got_r.shape == (len(tt), 6)
    assert_close(got_m, want_m, "values with rates")
    assert_close(got_r, want_r, "rates")
    _, two_r, _ = path.evaluate_many_rate(tt, threads=2)
    assert_ulps_close(two_r, got_r, 0, "rates on two threads")
    for t in tt[:4]:
        one = path.evaluate_rate(float(t))
        assert one is not None
        m1, r1 = python_path_rate(hops, np.asarray(t))
        assert_close(one[0], m1, "one value")
        assert_close(one[1], r1, "one rate")


@pytest.mark.parametrize("seed", range(8))
def test_covariance_matches_python(seed: int) -> None:
    """First-order covariance: hops' covariances (interpolated, held, constant, none) and up to
    9 cross-hop dependencies, through adjoint Jacobians (inverted hops: -Ad(P_i))."""
    rng = np.random.default_rng(70 + seed)
    n_hops = 10 if seed < 2 else int(rng.integers(1, 11))
    hops = random_chain(rng, n_hops)
    deps = random_deps(rng, n_hops)
    path = bind(hops)
    bind_deps(path, deps)
    tt = query_times(rng, hops, 30)
    want = python_path_cov(hops, deps, tt)
    got_m, got_c, covered = path.evaluate_many_cov(tt)
    assert covered and got_c.shape == (len(tt), 6, 6) and not got_c.flags.writeable
    assert_close(got_m, python_path(hops, tt), "values with covariance")
    assert_close(got_c, want, "covariance")
    _, two, _ = path.evaluate_many_cov(tt, threads=2)
    assert_ulps_close(two, got_c, 0, "two threads")
    one = path.evaluate_cov(float(tt[0]))
    assert one is not None
    assert_close(one[1], want[0], "one time")
    path.set_dependencies(np.zeros((0, 2), dtype=np.int64), np.zeros((0, 6, 6)))
    assert_close(path.evaluate_many_cov(tt)[1], python_path_cov(hops, [], tt), "no deps")


def test_rate_outside_coverage() -> None:
    rng = np.random.default_rng(11)
    path = bind([sampled_hop(rng, 4, core.LINEAR, True)])
    assert path.evaluate_rate(1e9) is None
    _, r, covered = path.evaluate_many_rate(np.array([0.0, 1e9]))
    assert not covered and np.all(np.isnan(r[1])) and np.all(np.isfinite(r[0]))


# ---------------------------------------------------------------- coverage
def test_outside_coverage_is_none_and_not_covered() -> None:
    rng = np.random.default_rng(8)
    hops = [sampled_hop(rng, 5, core.LINEAR, False), Hop(True, matrix=np.eye(4)),
            sampled_hop(rng, 8, core.HOLD, True)]
    path = bind(hops)
    lo = max(hops[0].times[hops[0].lo], hops[2].times[hops[2].lo])
    hi = min(hops[0].times[hops[0].hi - 1], hops[2].times[hops[2].hi - 1])
    for t in (lo - 1e-9, hi + 1e-9, -1e300, 1e300, float("nan"), float("inf")):
        assert path.evaluate(t) is None, t
    assert path.evaluate(lo) is not None and path.evaluate(hi) is not None
    tt = np.array([lo, 0.5 * (lo + hi), hi + 1.0, hi])
    got, covered = path.evaluate_many(tt)
    assert not covered
    assert np.all(np.isnan(got[2])), "an uncovered row is NaN, never a stale value"
    assert_close(got[[0, 1, 3]], python_path(hops, tt[[0, 1, 3]]), "covered rows")
    for threads in (1, 2):
        _, covered = path.evaluate_many(np.full(5000, hi + 1.0), threads=threads)
        assert not covered


def test_no_samples_is_not_covered() -> None:
    path = core.TransformPath(1)
    path.set_sampled(0, np.zeros(4), np.zeros((4, 4, 4)), 2, 2, core.LINEAR, False)
    assert path.evaluate(0.0) is None
    assert not path.evaluate_many(np.zeros(3))[1]


# ---------------------------------------------------------------- the same chain through gsv
@pytest.mark.parametrize("seed", range(4))
def test_matches_public_relationship(seed: int) -> None:
    """The chain as a BasisGSV of StateVariable / constant edges (inverted hops stored the other
    way round): the kernel bound to the state variables' own sample buffers gives
    g.relationship(...)'s answer, one time and a batch."""
    rng = np.random.default_rng(100 + seed)
    n_hops = 10 if seed == 0 else int(rng.integers(1, 10))
    g = gsv.BasisGSV(f"chain{seed}", gsv.Transform)
    path = core.TransformPath(n_hops)
    edges = []
    for k in range(n_hops):
        inverted = bool(rng.integers(2))
        frm, to = (f"N{k + 1}", f"N{k}") if inverted else (f"N{k}", f"N{k + 1}")
        if rng.random() < 0.25:
            value = gsv.Transform.from_components(
                rng.normal(size=3), Rotation.random(random_state=rng), spd(rng, 1)[0],
                velocity=rng.normal(size=3), angular_velocity=rng.normal(size=3))
            edges.append(g.add_edge(frm, to, value))
            path.set_constant(k, value.as_matrix(), inverted, value.derivative, value.covariance)
            continue
        mode = str(rng.choice(["linear", "hold", "hermite"], p=[0.5, 0.25, 0.25]))
        window = 30.0 if k % 3 == 0 else None  # the window drops samples: lo > 0
        sv = gsv.StateVariable(f"e{k}", gsv.Transform, interpolation=mode,
                               window=window)
        n = int(rng.integers(2, 40))
        times = np.sort(rng.uniform(0.0, 10.0, n))
        times[0], times[-1] = -1.0, 11.0
        # samples with stored rates (held ones report them; Hermite needs them)
        rated = mode == "hermite" or rng.random() < 0.5
        old = np.linspace(-60.0, -40.0, 5)  # the window drops these
        sv.update_many(old, gsv.Transform.from_components(
            rng.normal(size=(5, 3)), velocity=np.zeros((5, 3)) if rated else None))
        sv.update_many(times, gsv.Transform.from_components(
            rng.normal(size=(n, 3)), Rotation.random(n, random_state=rng), spd(rng, n),
            velocity=rng.normal(size=(n, 3)) if rated else None,
            angular_velocity=rng.normal(size=(n, 3)) if rated else None))
        edges.append(g.add_edge(frm, to, sv))
        snap = sv.timeline._buffer.snapshot  # the kernel reads the buffer in place
        assert window is None or snap.lo > 0
        path.set_sampled(k, snap.arrays.times, snap.arrays.params, snap.lo, snap.hi,
                         CODES[mode], inverted, snap.arrays.rate,
                         snap.arrays.cov)
    tt = np.concatenate([rng.uniform(0.0, 10.0, 20), [0.0, 10.0]])
    deps = random_deps(rng, n_hops)  # E[xi_i xi_j^T] of the edges as stored
    for i, j, c in deps:
        g.set_dependency(edges[i], edges[j], c)
    bind_deps(path, deps)
    rel = g.relationship("N0", f"N{n_hops}", t=tt)
    _, cov, covered = path.evaluate_many_cov(tt)
    assert covered
    assert_close(cov, rel.covariance, "batch covariance")
    got, covered = path.evaluate_many(tt)
    assert covered
    assert_close(got, rel.as_matrix(), "batch")
    _, rates, covered = path.evaluate_many_rate(tt)
    assert covered and rel.derivative is not None
    assert_close(rates, rel.derivative, "batch rates")
    for t in tt[:3]:
        one = path.evaluate(float(t))
        assert one is not None
        assert_close(one, g.relationship("N0", f"N{n_hops}", t=float(t)).as_matrix(), "one")


# ---------------------------------------------------------------- binding
def test_bound_arrays_stay_alive_and_rebinding_follows_growth() -> None:
    rng = np.random.default_rng(9)
    h = sampled_hop(rng, 10, core.LINEAR, False)
    want = python_path([h], np.array([3.0]))
    path = core.TransformPath(1)
    times, params = h.times.copy(), h.params.copy()
    path.set_sampled(0, times, params, h.lo, h.hi, core.LINEAR, False)
    del times, params
    gc.collect()
    got = path.evaluate(3.0)
    assert got is not None
    assert_close(got[None], want, "after the caller dropped its arrays")
    # the buffer grew into new arrays: binding again is all it takes
    grown_t = np.concatenate([h.times[h.lo : h.hi], [20.0]])
    grown_p = np.concatenate([h.params[h.lo : h.hi], h.params[h.lo : h.lo + 1]])
    assert path.evaluate(15.0) is None
    path.set_sampled(0, grown_t, grown_p, 0, len(grown_t), core.LINEAR, False)
    assert path.evaluate(15.0) is not None
    assert path.n_hops == 1 and path.bound


def test_set_range_follows_appends_and_window_drops() -> None:
    """set_range: the same arrays, other live samples (as a buffer appending in place or
    dropping its oldest samples): the same answers as binding them anew."""
    rng = np.random.default_rng(13)
    for interp in (core.LINEAR, core.HOLD, core.HERMITE):
        h = sampled_hop(rng, 20, interp, True)
        if h.covs is None:
            h.covs = np.broadcast_to(np.eye(6), (len(h.times), 6, 6)).copy()
        path = bind([h])
        for lo, hi in ((h.lo + 3, h.hi - 2), (h.lo, h.lo + 2), (h.lo + 5, h.hi)):
            path.set_range(0, lo, hi)
            part = Hop(True, times=h.times, params=h.params, lo=lo, hi=hi, interp=interp,
                       rates=h.rates, covs=h.covs)
            tt = query_times(rng, [part], 10)
            got, rates, covered = path.evaluate_many_rate(tt)
            assert covered
            m, r = python_path_rate([part], tt)
            assert_close(got, m, "set_range value")
            assert_close(rates, r, "set_range rate")
            assert_close(path.evaluate_many_cov(tt)[1], python_path_cov([part], [], tt), "cov")
            assert path.evaluate(float(h.times[h.hi - 1]) + 1.0) is None
    with pytest.raises(ValueError, match="lo=0, hi=99"):
        path.set_range(0, 0, 99)
    with pytest.raises(ValueError, match="not bound to samples"):
        _bound().set_range(0, 0, 0)


def test_rebinding_during_a_batch_is_safe() -> None:
    """A batch runs without the GIL on its own copy of the bindings: rebinding the hop meanwhile
    (to fresh copies of the same samples, each dropped by the caller right away) neither frees
    what the batch reads nor changes its answer."""
    rng = np.random.default_rng(12)
    h = sampled_hop(rng, 200, core.LINEAR, True)
    path = bind([h])
    tt = query_times(rng, [h], 20_000)
    want = python_path([h], tt)
    result: dict[str, tuple[np.ndarray, bool]] = {}
    worker = threading.Thread(target=lambda: result.update(out=path.evaluate_many(tt, 1)))
    worker.start()
    for _ in range(200):  # bounded
        path.set_sampled(0, h.times.copy(), h.params.copy(), h.lo, h.hi, core.LINEAR, True)
    worker.join(timeout=60)
    got, covered = result["out"]
    assert covered
    assert_close(got, want, "batch while rebinding")


def test_numpy_integers_are_indices() -> None:
    path = core.TransformPath(np.int64(2))
    path.set_constant(np.int64(1), np.eye(4), False)
    path.set_sampled(np.int64(0), np.array([0.0, 1.0]), np.stack([np.eye(4)] * 2),
                     np.int64(0), np.int64(2), core.LINEAR, False)
    assert_ulps_close(path.evaluate(0.5), np.eye(4), 0, "identity chain")


# ---------------------------------------------------------------- bad input
def _good() -> tuple[np.ndarray, np.ndarray]:
    return np.array([0.0, 1.0, 2.0]), np.stack([np.eye(4)] * 3)


BAD_SET = [
    ("n_hops 0", lambda: core.TransformPath(0), ValueError, "n_hops must be a positive"),
    ("k out of range", lambda: core.TransformPath(2).set_constant(2, np.eye(4), False),
     ValueError, r"k must be a hop index in \[0, 2\); got 2"),
    ("k negative", lambda: core.TransformPath(2).set_sampled(-1, *_good(), 0, 3, 0, False),
     ValueError, "got -1"),
    ("matrix shape", lambda: core.TransformPath(1).set_constant(0, np.eye(3), False),
     ValueError, r"shape \(4, 4\); got \(3, 3\)"),
    ("matrix dtype", lambda: core.TransformPath(1).set_constant(0, np.eye(4, dtype=np.float32),
                                                                False),
     TypeError, "float64"),
    ("matrix a list", lambda: core.TransformPath(1).set_constant(0, np.eye(4).tolist(), False),
     TypeError, "incompatible function arguments"),
    ("times 2-D", lambda: core.TransformPath(1).set_sampled(
        0, np.zeros((3, 1)), _good()[1], 0, 3, 0, False), ValueError, "1-D"),
    ("times strided", lambda: core.TransformPath(1).set_sampled(
        0, np.zeros(6)[::2], _good()[1], 0, 3, 0, False), ValueError, "C-contiguous"),
    ("times int", lambda: core.TransformPath(1).set_sampled(
        0, np.arange(3), _good()[1], 0, 3, 0, False), TypeError, "float64"),
    ("params shape", lambda: core.TransformPath(1).set_sampled(
        0, _good()[0], np.zeros((3, 3, 3)), 0, 3, 0, False), ValueError, r"\(cap, 4, 4\)"),
    ("params not contiguous", lambda: core.TransformPath(1).set_sampled(
        0, _good()[0], np.zeros((4, 4, 3)).transpose(2, 0, 1), 0, 3, 0, False),
     ValueError, "contiguous"),
    ("lengths differ", lambda: core.TransformPath(1).set_sampled(
        0, np.zeros(4), _good()[1], 0, 3, 0, False), ValueError, "same number"),
    ("hi beyond", lambda: core.TransformPath(1).set_sampled(0, *_good(), 0, 4, 0, False),
     ValueError, "lo=0, hi=4"),
    ("lo after hi", lambda: core.TransformPath(1).set_sampled(0, *_good(), 2, 1, 0, False),
     ValueError, "lo=2, hi=1"),
    ("interpolation", lambda: core.TransformPath(1).set_sampled(0, *_good(), 0, 3, 3, False),
     ValueError, "0 \\(linear\\), 1 \\(hold\\) or 2 \\(hermite\\), optionally \\| 8 "
     "\\(POSE_COVARIANCE\\); got 3"),
    ("interpolation with the pose flag", lambda: core.TransformPath(1).set_sampled(
        0, *_good(), 0, 3, 3 | core.POSE_COVARIANCE, False), ValueError, "got 3"),
    ("hermite without rates", lambda: core.TransformPath(1).set_sampled(
        0, *_good(), 0, 3, core.HERMITE, False), ValueError, "needs the samples' rates"),
    ("rate shape", lambda: core.TransformPath(1).set_constant(0, np.eye(4), False, np.zeros(3)),
     ValueError, r"rate must have shape \(6,\); got \(3,\)"),
    ("cov shape", lambda: core.TransformPath(1).set_constant(0, np.eye(4), False, None,
                                                             np.eye(3)),
     ValueError, r"cov must have shape \(6, 6\)"),
    ("rates shape", lambda: core.TransformPath(1).set_sampled(
        0, *_good(), 0, 3, 0, False, np.zeros((2, 6))), ValueError, r"\(cap, 6\)"),
    ("covs shape", lambda: core.TransformPath(1).set_sampled(
        0, *_good(), 0, 3, 0, False, None, np.zeros((3, 6, 5))), ValueError, r"\(cap, 6, 6\)"),
    ("covs dtype", lambda: core.TransformPath(1).set_sampled(
        0, *_good(), 0, 3, 0, False, None, np.zeros((3, 6, 6), np.float32)), TypeError,
     "float64"),
    ("dependency pair order", lambda: core.TransformPath(3).set_dependencies(
        np.array([[2, 1]]), np.zeros((1, 6, 6))), ValueError, r"0 <= i < j < 3; got \(2, 1\)"),
    ("dependency hop out of range", lambda: core.TransformPath(3).set_dependencies(
        np.array([[0, 3]]), np.zeros((1, 6, 6))), ValueError, "got \\(0, 3\\)"),
    ("dependency index dtype", lambda: core.TransformPath(3).set_dependencies(
        np.array([[0.0, 1.0]]), np.zeros((1, 6, 6))), TypeError, "int64"),
    ("dependency blocks shape", lambda: core.TransformPath(3).set_dependencies(
        np.array([[0, 1]]), np.zeros((2, 6, 6))), ValueError, "P = 1"),
    ("chebyshev coefficients shape", lambda: core.TransformPath(1).set_chebyshev(
        0, np.zeros((2, 3)), None, 0.0, 1.0, 1.0, np.eye(3), 0.0, 2.0, False), ValueError,
     r"\(records, n, 3\) with n >= 1 and records >= 1; got \(2, 3\)"),
    ("chebyshev no records", lambda: core.TransformPath(1).set_chebyshev(
        0, np.zeros((0, 2, 3)), None, 0.0, 1.0, 1.0, np.eye(3), 0.0, 2.0, False), ValueError,
     "records >= 1"),
    ("chebyshev velocity records", lambda: core.TransformPath(1).set_chebyshev(
        0, np.zeros((2, 2, 3)), np.zeros((3, 2, 3)), 0.0, 1.0, 1.0, np.eye(3), 0.0, 2.0, False),
     ValueError, "must have 2 records"),
    ("chebyshev intlen", lambda: core.TransformPath(1).set_chebyshev(
        0, np.zeros((2, 2, 3)), None, 0.0, 0.0, 1.0, np.eye(3), 0.0, 2.0, False), ValueError,
     "intlen > 0"),
    ("chebyshev dtype", lambda: core.TransformPath(1).set_chebyshev(
        0, np.zeros((2, 2, 3), np.float32), None, 0.0, 1.0, 1.0, np.eye(3), 0.0, 2.0, False),
     TypeError, "float64"),
    ("chebyshev rotation shape", lambda: core.TransformPath(1).set_chebyshev(
        0, np.zeros((2, 2, 3)), None, 0.0, 1.0, 1.0, np.eye(4), 0.0, 2.0, False), ValueError,
     r"rotation must have shape \(3, 3\); got \(4, 4\)"),
    ("polynomial shape", lambda: core.TransformPath(1).set_polynomial(
        0, np.zeros((2, 2)), 0.0, np.eye(3), 0.0, 1.0, False), ValueError, r"\(n, 3\)"),
    ("polynomial window", lambda: core.TransformPath(1).set_polynomial(
        0, np.zeros((2, 3)), 0.0, np.eye(3), 2.0, 1.0, False), ValueError,
     r"start <= end \(not NaN\); got \[2"),
    ("spin window NaN", lambda: core.TransformPath(1).set_spin(
        0, np.eye(3), np.zeros(3), 0.0, np.zeros(3), np.nan, 1.0, False), ValueError,
     "not NaN"),
    ("spin angular velocity", lambda: core.TransformPath(1).set_spin(
        0, np.eye(3), np.zeros(4), 0.0, np.zeros(3), 0.0, 1.0, False), ValueError,
     r"angular_velocity must have shape \(3,\); got \(4,\)"),
    ("spin cov", lambda: core.TransformPath(1).set_spin(
        0, np.eye(3), np.zeros(3), 0.0, np.zeros(3), 0.0, 1.0, False, np.eye(5)), ValueError,
     r"set_spin: cov must have shape \(6, 6\)"),
    ("unbound", lambda: core.TransformPath(2).evaluate(0.0), ValueError, "not bound"),
    ("unbound cov", lambda: core.TransformPath(2).evaluate_cov(0.0), ValueError, "not bound"),
    ("unbound batch", lambda: core.TransformPath(1).evaluate_many(np.zeros(2)), ValueError,
     "not bound"),
]


def _bound() -> core.TransformPath:
    p = core.TransformPath(1)
    p.set_constant(0, np.eye(4), False)
    return p


BAD_EVAL = [
    ("times 2-D", lambda: _bound().evaluate_many(np.zeros((2, 2))), ValueError, "1-D"),
    ("times float32", lambda: _bound().evaluate_many(np.zeros(2, np.float32)), TypeError,
     "float64"),
    ("threads", lambda: _bound().evaluate_many(np.zeros(2), threads=3), ValueError,
     "threads must be"),
    ("t a string", lambda: _bound().evaluate("1.0"), TypeError,
     "incompatible function arguments"),
]


@pytest.mark.parametrize(("what", "call", "error", "match"), BAD_SET + BAD_EVAL,
                         ids=[r[0] for r in BAD_SET + BAD_EVAL])
def test_bad_arguments_raise(what: str, call: object, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        call()  # type: ignore[operator]


def test_rejected_binding_changes_nothing() -> None:
    path = _bound()
    with pytest.raises(ValueError):
        path.set_sampled(0, *_good(), 0, 9, 0, False)
    assert_ulps_close(path.evaluate(123.0), np.eye(4), 0, "still the constant")


# ---------------------------------------------------------------- analytic hops
def _python_translation(tl: gsv.ChebyshevTimeline, t: np.ndarray) -> np.ndarray:
    return tl.at(t).translation  # type: ignore[no-any-return]


def test_chebyshev_reads_strided_coefficients_in_place() -> None:
    """SPK type 2 records as a DAF file lays them out (per record: mid, radius, then the x, y
    and z coefficients one after the other) read through a strided view, not a copy: the
    kernel equals gsv's ChebyshevTimeline of the same numbers, inside every record, at the
    record boundaries and at both ends; outside the window it declines."""
    rng = np.random.default_rng(5)
    n_rec, n = 6, 9
    flat = rng.normal(size=(n_rec, 2 + 3 * n))
    view = flat[:, 2:].reshape(n_rec, 3, n).transpose(0, 2, 1)  # (records, n, 3), strided
    assert not view.flags.c_contiguous and np.shares_memory(view, flat)
    tl = gsv.ChebyshevTimeline(gsv.Transform, 100.0, 8.0, view, position_scale=1000.0)
    path = core.TransformPath(1)
    path.set_chebyshev(0, view, None, 100.0, 8.0, 1000.0, np.eye(3), 100.0, 148.0, False)
    ts = np.concatenate([rng.uniform(100.0, 148.0, 50), 100.0 + 8.0 * np.arange(7)])
    got, covered = path.evaluate_many(ts)
    assert covered
    np.testing.assert_allclose(got[:, :3, 3], _python_translation(tl, ts), rtol=1e-12,
                               atol=1e-9)
    _, rate, covered = path.evaluate_many_rate(ts)
    np.testing.assert_allclose(rate[:, :3], tl.at(ts).velocity, rtol=1e-12, atol=1e-9)
    assert path.evaluate(99.999) is None and path.evaluate(148.001) is None
    assert path.evaluate(float("nan")) is None


def test_spin_and_polynomial_inverted_match_python() -> None:
    """Walked backwards, a constant-rate rotation and a polynomial contribute their inverses
    and the inverse's rate (-Ad(T^-1) eta), as the Python path."""
    rng = np.random.default_rng(8)
    rot = Rotation.from_rotvec([0.3, -0.2, 0.9])
    spin = gsv.ConstantRateRotation(rot, [0.02, -0.3, 0.1], 4.0, translation=[1.0, -2.0, 0.5])
    poly = gsv.PolynomialTimeline(gsv.Transform, rng.normal(size=(3, 3)), 2.0, rotation=rot)
    g = gsv.BasisGSV("analytic", gsv.Transform)
    g.add_edge("B", "A", spin)
    g.add_edge("C", "B", poly)
    ts = rng.uniform(-50, 50, 20)
    got = g.relationship("A", "C", ts)
    ref = g.derivations("A", "C", ts)[0].value
    np.testing.assert_allclose(got.as_matrix(), ref.as_matrix(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.velocity, ref.velocity, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.angular_velocity, ref.angular_velocity, rtol=1e-12,
                               atol=1e-12)


def test_query_compares_the_watched_epoch() -> None:
    """``query`` answers only while the watched epoch cell reads the epoch last set (False
    otherwise: the caller follows its buffers first), with the covariance when a hop has
    one; ``evaluate_any`` answers without the check; a cell of the wrong kind is refused."""
    import array

    cell = array.array("q", [7])
    path = core.TransformPath(2)
    path.set_constant(0, np.eye(4), False)
    path.set_sampled(1, *_good(), 0, 3, core.LINEAR, False)
    assert path.query(1.0) is False  # not watching yet
    path.watch(cell)
    assert path.query(1.0) is False
    path.set_epoch(7)
    assert_ulps_close(path.query(1.0), np.eye(4), 0, "identity samples")
    cell[0] = 8  # a buffer published
    assert path.query(1.0) is False
    assert_ulps_close(path.evaluate_any(1.0), np.eye(4), 0, "no check")
    path.set_epoch(8)
    assert path.query(5.0) is None  # outside the samples
    path.set_constant(0, np.eye(4), False, None, 2.0 * np.eye(6))
    value, cov = path.query(1.0)
    assert_ulps_close(value, np.eye(4), 0, "value")
    assert_ulps_close(cov, 2.0 * np.eye(6), 0, "the constant's covariance")
    with pytest.raises(TypeError, match="int64 buffer of one element"):
        path.watch(np.zeros(2, dtype=np.int64))
    with pytest.raises(TypeError, match="int64 buffer of one element"):
        path.watch(array.array("d", [0.0]))
