"""The fast lane of ``relationship()`` (a pair's only candidate path, bound per graph version)
against the generic path (arbitration over ``derivations()``): equal answers and equal errors on
random chains of every built-in type (and a user type), with inversions, constants,
dependencies, single times and batches, and after every kind of change, so that a stale bound
path fails."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from helpers import MAKERS
from pose2d import Pose2D

import gsv
import gsv.derive._bound as bound_mod
import gsv.derive._queries as queries_mod

TYPES = [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link, gsv.Traversability, Pose2D]
N_EDGES = 5
SAMPLES = 6  # samples at t = 0, 2, ..., 10


def make(rt: type, rng: np.random.Generator, shape: tuple[int, ...], cov: bool = True) -> Any:
    if rt is gsv.Traversability:
        c = rng.uniform(0.5, 9.0, size=shape)
        return gsv.Traversability(c, rng.uniform(0.01, 1.0, size=shape) if cov else None)
    return MAKERS[rt](rng, shape, cov)


def min_eig(v: Any) -> float:
    c = np.asarray(v.covariance, dtype=np.float64)
    c = c.reshape((-1, 1, 1)) if c.ndim < 2 or v.dof == 1 else c
    if v.dof == 1:
        return float(np.min(c))
    return float(np.min(np.linalg.eigvalsh(c.reshape((-1, v.dof, v.dof)))))


def chain(rt: type, seed: int) -> tuple[gsv.BasisGSV, list[Any], list[Any]]:
    """n0 - n1 - ... - n5: some edges constant, some sampled, some stored backwards (inverted
    hops), consecutive edges correlated where both carry a covariance."""
    rng = np.random.default_rng(seed)
    g = gsv.BasisGSV(f"lane-{rt.__name__}", rt)
    edges, svs = [], []
    times = np.arange(SAMPLES) * 2.0
    # Link and Traversability have no inverse of a one-way value: keep them forward
    invertible = rt not in (gsv.Traversability,)
    lows = []
    for i in range(N_EDGES):
        a, b = f"n{i}", f"n{i + 1}"
        if invertible and rng.random() < 0.4:
            a, b = b, a
        if i in (1, 3):  # constants between sampled edges
            src: Any = make(rt, rng, ())
            lows.append(min_eig(src))
            svs.append(None)
        else:
            src = gsv.StateVariable(f"sv{i}", rt)
            values = make(rt, rng, (SAMPLES,))
            src.update_many(times, values)
            lows.append(min_eig(values))
            svs.append(src)
        edges.append(g.add_edge(a, b, src))
    if rt is not gsv.Traversability:
        c = 0.3 * min(lows)  # each block keeps >= 2c of headroom: the joint stays PSD
        dof = g.relation_type.dof
        for i in range(N_EDGES - 1):
            g.set_dependency(edges[i], edges[i + 1], np.eye(dof) * c)
    return g, edges, svs


def generic(g: Any, frm: str, to: str, t: Any) -> Any:
    return g.derivations(frm, to, t)[0].value


def assert_same(a: Any, b: Any) -> None:
    assert type(a) is type(b)
    assert a.shape == b.shape
    np.testing.assert_array_equal(a.known, b.known)
    pa, pb = np.asarray(a._params), np.asarray(b._params)
    scale = max(1.0, float(np.nanmax(np.abs(pb), initial=0.0)))
    np.testing.assert_allclose(pa, pb, rtol=1e-12, atol=1e-12 * scale, equal_nan=True)
    ca, cb = np.asarray(a.covariance), np.asarray(b.covariance)
    scale = max(1e-300, float(np.nanmax(np.abs(cb), initial=0.0)))
    np.testing.assert_allclose(ca, cb, rtol=1e-12, atol=1e-12 * scale, equal_nan=True)


@pytest.fixture
def lane_calls(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every answer the fast lane gives is recorded (so a test knows the lane was taken)."""
    calls: list[Any] = []
    real, real_at = queries_mod.evaluate_bound, queries_mod.evaluate_bound_at

    def spy(bound: Any, tt: Any) -> Any:
        calls.append(bound)
        return real(bound, tt)

    def spy_at(bound: Any, t: float) -> Any:  # a time given as a Python float
        calls.append(bound)
        return real_at(bound, t)

    monkeypatch.setattr(queries_mod, "evaluate_bound", spy)
    monkeypatch.setattr(queries_mod, "evaluate_bound_at", spy_at)
    return calls


TIMES = [3.3, np.float64(7.25), np.array([1.5]), np.array([[0.25, 9.0], [4.0, 5.5], [6.0, 2.0]])]


@pytest.mark.parametrize("rt", TYPES, ids=lambda r: r.__name__)
def test_fast_lane_equals_generic_path(rt: type, lane_calls: list[Any]) -> None:
    g, edges, svs = chain(rt, seed=len(rt.__name__))
    pairs = [("n0", "n5"), ("n5", "n1"), ("n2", "n4")]
    if not rt.core.invertible:  # walked forward only: n5 -> n1 has no path
        pairs.remove(("n5", "n1"))
        with pytest.raises(gsv.NoPathError, match="walking its edges forward"):
            g.relationship("n5", "n1", TIMES[0])
    for frm, to in pairs:
        for t in TIMES:
            for _ in range(2):  # binds on the first query, then answers from the bound path
                assert_same(g.relationship(frm, to, t), generic(g, frm, to, t))
    assert len(lane_calls) == len(pairs) * len(TIMES) * 2

    # a sample appended: the bound path reads the edge live (no version change)
    t_new = 11.0
    with pytest.raises(gsv.TimelineRangeError) as fast_err:
        g.relationship("n0", "n5", 10.5)
    with pytest.raises(gsv.TimelineRangeError) as slow_err:
        generic(g, "n0", "n5", 10.5)
    assert str(fast_err.value) == str(slow_err.value)
    for k, sv in enumerate(s for s in svs if s is not None):
        sv.update(t_new, make(rt, np.random.default_rng(5 + k), ()))
    assert_same(g.relationship("n0", "n5", 10.5), generic(g, "n0", "n5", 10.5))

    # an edge added in parallel: two candidates, arbitration decides (the lane steps aside)
    n = len(lane_calls)
    extra = g.add_edge("n0", "n5", make(rt, np.random.default_rng(6), (), cov=False))
    assert_same(g.relationship("n0", "n5", 4.0), generic(g, "n0", "n5", 4.0))
    assert_same(g.relationship("n0", "n5", 4.0), extra.source)  # exact beats uncertain
    assert len(lane_calls) == n

    # removed again: one candidate, the lane again, on the old path
    g.remove_edge(extra)
    assert_same(g.relationship("n0", "n5", 4.0), generic(g, "n0", "n5", 4.0))
    assert len(lane_calls) == n + 1

    # a dependency set (or removed): the covariance changes, a new bound path sees it
    if rt is not gsv.Traversability:
        before = g.relationship("n0", "n5", 4.0)
        g.remove_dependency(edges[1], edges[2])
        after = g.relationship("n0", "n5", 4.0)
        assert_same(after, generic(g, "n0", "n5", 4.0))
        if rt is not gsv.Link:  # a bottleneck's variance is its narrowest link's
            assert not np.allclose(np.asarray(after.covariance), np.asarray(before.covariance))
        g.set_dependency(edges[0], edges[2], np.eye(g.relation_type.dof) * 1e-6)
        assert_same(g.relationship("n0", "n5", 4.0), generic(g, "n0", "n5", 4.0))

    # a node's last edge removed: no path, the same error as the generic path
    g.remove_edge(edges[-1])
    with pytest.raises(gsv.NoPathError) as fast_none:
        g.relationship("n0", "n5", 4.0)
    with pytest.raises(gsv.NoPathError) as slow_none:
        generic(g, "n0", "n5", 4.0)
    assert str(fast_none.value) == str(slow_none.value)


BAD_TIMES = ["2026-01-01", True, float("nan"), np.inf, None, [1.0, np.nan], object(),
             np.datetime64("2026-01-01"), 1 + 2j, -1.0, 99.0,
             np.float64("nan"), np.float64("-inf"), np.float64(-1.0)]


@pytest.mark.parametrize("t", BAD_TIMES, ids=lambda t: type(t).__name__)
def test_fast_lane_refuses_bad_times_as_the_generic_path(t: Any) -> None:
    g, _, _ = chain(gsv.Transform, seed=3)
    g.relationship("n0", "n5", 1.0)  # bound
    errors = []
    for cache in (True, False):
        g.cache = cache
        with pytest.raises(gsv.GSVError) as err:
            g.relationship("n0", "n5", t)
        errors.append((type(err.value), str(err.value)))
    assert errors[0] == errors[1]


def test_fast_lane_with_constant_path_and_constant_dependencies() -> None:
    rng = np.random.default_rng(8)
    g = gsv.BasisGSV("consts", gsv.Transform)
    e = [g.add_edge(f"c{i}", f"c{i + 1}", make(gsv.Transform, rng, ())) for i in range(4)]
    g.set_dependency(e[0], e[1], np.eye(6) * 1e-4)
    for t in (1.0, np.array([1.0, 2.0])):
        for _ in range(2):
            assert_same(g.relationship("c0", "c4", t), generic(g, "c0", "c4", t))
    # a dependency that makes the joint indefinite is refused by both, as the same error
    g.set_dependency(e[2], e[3], np.eye(6) * 0.0)
    assert_same(g.relationship("c4", "c0", 2.0), generic(g, "c4", "c0", 2.0))


def test_user_utility_types_keep_the_generic_path(lane_calls: list[Any]) -> None:
    """A relationship type with its own default utility is always arbitrated (its utility may
    raise CallbackError even with one candidate)."""

    class Bad(gsv.Offset):
        class _Core(type(gsv.Offset.core)):  # type: ignore[misc]
            def default_utility(self, value: Any) -> Any:
                return np.full(value.shape, np.nan)

        core = _Core()

    g = gsv.BasisGSV("bad", Bad)
    sv = gsv.StateVariable("s", Bad)
    sv.update_many([0.0, 1.0], Bad([1.0, 2.0]))
    g.add_edge("a", "b", sv)
    with pytest.raises(gsv.CallbackError):
        g.relationship("a", "b", 0.5)
    assert lane_calls == []


def test_kernel_plug_in(monkeypatch: pytest.MonkeyPatch) -> None:
    """A kernel bound through NATIVE_BINDER answers with (params, covariance), the Python
    evaluation answers when it returns None, and the switch (native_enabled) bypasses it."""
    asked: list[float] = []

    class Kernel:
        def __init__(self, b: Any) -> None:
            self.b = b

        def evaluate(self, tt: Any) -> Any:
            asked.append(float(tt))
            if float(tt) > 5.0:
                return None
            v = bound_mod.python_value(self.b, tt)
            return v._params, v._cov, "data token"

        def evaluate_at(self, t: float) -> Any:
            got = self.evaluate(np.array(t))
            return (None, None) if got is None else ((got[0], got[1]), got[2])

        def rate(self, t: Any, token: Any) -> Any:
            assert token == "data token"  # what evaluate gave with the value
            return None  # declined: the Python evaluation gives the rate

    monkeypatch.setattr(bound_mod, "NATIVE_BINDER", Kernel)
    monkeypatch.setattr(bound_mod, "native_enabled", lambda: True)  # also in a pure-Python run
    rng = np.random.default_rng(4)
    g = gsv.BasisGSV("k", gsv.Transform)
    sv = gsv.StateVariable("s", gsv.Transform)
    sv.update_many([0.0, 10.0], make(gsv.Transform, rng, (2,), cov=False))
    g.add_edge("a", "b", sv)
    g.add_edge("b", "c", make(gsv.Transform, rng, (), cov=False))
    for t in (2.0, 7.0):
        v = g.relationship("a", "c", t)
        assert_same(v, generic(g, "a", "c", t))
        np.testing.assert_allclose(v.velocity, generic(g, "a", "c", t).velocity, rtol=1e-12)
    assert asked == [2.0, 7.0]
    sv.update(11.0, make(gsv.Transform, rng, (), cov=False))  # a kernel follows new samples
    assert_same(g.relationship("a", "c", 2.0), generic(g, "a", "c", 2.0))
    assert asked == [2.0, 7.0, 2.0]
    switched_off = False
    monkeypatch.setattr(bound_mod, "native_enabled", lambda: not switched_off)
    switched_off = True  # gsv.use_native(False): bound kernels are bypassed at once
    assert_same(g.relationship("a", "c", 3.0), generic(g, "a", "c", 3.0))
    assert asked == [2.0, 7.0, 2.0]


# ---------------------------------------------------------------- the joint-covariance check
def correlated_pair(var: float = 1e-2, cross: float = 4e-3) -> tuple[Any, Any, Any]:
    """Two sampled Offset edges with equal variances at every sample, correlated."""
    g = gsv.BasisGSV("pair", gsv.Offset)
    svs = []
    for name in ("a", "b"):
        sv = gsv.StateVariable(name, gsv.Offset)
        sv.update_many(np.arange(11.0), gsv.Offset(np.arange(11.0), np.full(11, var)))
        svs.append(sv)
    e1 = g.add_edge("x", "y", svs[0])
    e2 = g.add_edge("y", "z", svs[1])
    g.set_dependency(e1, e2, cross)
    return g, svs, (e1, e2)


@pytest.fixture
def joint_checks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    import gsv.derive._compose as compose_mod

    calls: list[int] = []
    real = compose_mod.check_joint

    def spy(*args: Any) -> None:
        calls.append(1)
        real(*args)

    monkeypatch.setattr(compose_mod, "check_joint", spy)
    return calls


def test_joint_check_runs_when_covariances_change_not_per_query(joint_checks: list[int]) -> None:
    g, svs, _ = correlated_pair()
    d = g.derivation("x", "z", 0.5)
    n = len(joint_checks)
    assert n >= 1
    for t in (1.5, 2.25, np.array([3.0, 4.5])):
        assert_same(g.relationship("x", "z", t), generic(g, "x", "z", t))
        d.evaluate(t)
    checks_after_warmup = len(joint_checks)
    for t in (5.5, 6.25, np.array([7.0, 8.5])):
        g.relationship("x", "z", t)
        d.evaluate(t)
    assert len(joint_checks) == checks_after_warmup  # same covariances: no new check
    # a sample with another variance: checked again, and at every query while they differ
    svs[0].update(11.0, gsv.Offset(11.0, 1e-3))  # |cross| > sqrt(1e-3 * 1e-2): indefinite
    svs[1].update(11.0, gsv.Offset(11.0, 1e-2))
    with pytest.raises(gsv.CovarianceError) as fast:
        g.relationship("x", "z", 11.0)
    g.cache = False
    with pytest.raises(gsv.CovarianceError) as slow:
        g.relationship("x", "z", 11.0)
    g.cache = True
    assert str(fast.value) == str(slow.value)
    with pytest.raises(gsv.CovarianceError):
        d.evaluate(11.0)
    before = len(joint_checks)
    for t in (1.5, 2.5):  # PSD here, but the variances now vary: every query checks
        assert_same(g.relationship("x", "z", t), generic(g, "x", "z", t))
    assert len(joint_checks) == before + 4  # two queries, each through both paths


def test_joint_check_after_dependency_change(joint_checks: list[int]) -> None:
    g, _, (e1, e2) = correlated_pair()
    g.relationship("x", "z", 1.0)
    g.relationship("x", "z", 2.0)
    g.set_dependency(e1, e2, 2e-2)  # pairwise checks pass only for constants: now indefinite
    with pytest.raises(gsv.CovarianceError):
        g.relationship("x", "z", 3.0)
    with pytest.raises(gsv.CovarianceError):
        g.derivation("x", "z", 3.0)


@pytest.mark.parametrize("window", [None, 3.5])
def test_uniform_covariance_memo_against_brute_force(window: float | None) -> None:
    """The buffer's run of equal covariances, kept across appends, window drops and
    replacements, against a direct comparison of the live samples."""
    rng = np.random.default_rng(17)
    sv = gsv.StateVariable("u", gsv.Offset, window=window, on_duplicate="replace")
    tl = sv.timeline
    t = 0.0
    for step in range(120):
        if step % 17 == 16:  # a replacement at an existing time (new arrays)
            sv.update(float(tl.times[-1]), gsv.Offset(0.0, float(rng.choice([1.0, 2.0]))))
        else:
            t += 1.0
            var = 1.0 if rng.random() < 0.8 else 2.0
            sv.update(t, gsv.Offset(0.0, var) if rng.random() < 0.95 else gsv.Offset(0.0))
        if rng.random() < 0.6:
            got = tl._uniform_covariance()
            live = tl._buffer.snapshot
            covs = live.arrays.cov[live.lo:live.hi]
            expect = bool(np.all(covs == covs[-1]))
            assert (got is not None) == expect, step
            if got is not None:
                np.testing.assert_array_equal(got[0], covs[-1])


# ---------------------------------------------------------------- ingestion hot paths
def test_one_pose_hot_path_equals_the_batch_path() -> None:
    """``from_components`` of one pose given as plain numbers (the hot path) against the same
    pose as a batch of one (the full path: SciPy's quaternion conversion)."""
    from helpers import assert_ulps_close

    rng = np.random.default_rng(21)
    for _ in range(200):
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q) * (1 + rng.uniform(-4e-7, 4e-7))
        t = rng.normal(size=3) * 10
        full = gsv.Transform.from_components(t[None], q[None])
        for tt, qq in ((t.tolist(), q.tolist()), (t, q), (tuple(t), tuple(q))):
            one = gsv.Transform.from_components(tt, qq)
            assert one.shape == ()
            # (the same formula in Python floats and in SciPy's compiled code: equal here, but
            # another CPU or SciPy build may round one step differently)
            assert_ulps_close(one.as_matrix(), full.as_matrix()[0], ulps=4)
            assert not one._params.flags.writeable
    assert_ulps_close(gsv.Transform.from_components([1, 2, 3]).as_matrix(),
                      gsv.Transform.from_components(np.array([[1.0, 2, 3]])).as_matrix()[0],
                      ulps=4)


@pytest.mark.parametrize("rotation", [[0, 0, 0, 1.1], [0, 0, 0, 1 + 6e-7], [0, 0, np.nan, 1],
                                      [0, 0, 1], [True, 0, 0, 0], ["a", 0, 0, 1], [0, 0, 0, 1]],
                         ids=lambda r: repr(r).replace(" ", ""))
def test_one_pose_hot_path_decides_as_the_full_path(rotation: Any) -> None:
    """The hot path (plain numbers) and the full path (an object array, which it declines)
    accept and refuse the same rotations."""
    outcomes = []
    for r in (rotation, np.array(rotation, dtype=object)):
        try:
            outcomes.append(gsv.Transform.from_components([1.0, 2.0, 3.0], r).as_matrix())
        except gsv.GSVError as exc:
            outcomes.append(type(exc))
    if isinstance(outcomes[1], np.ndarray):
        np.testing.assert_allclose(outcomes[0], outcomes[1], rtol=0, atol=1e-15)
    else:
        assert outcomes[0] is outcomes[1]


def test_one_covariance_hot_path_decides_as_the_full_checks() -> None:
    """One 6x6 covariance (the hot path) against the same matrix as a batch of one (the full
    checks): the same acceptance, the same matrix, the same kind of error."""
    from gsv.relations._checks import check_covariance

    rng = np.random.default_rng(22)
    cases = []
    for k in range(60):
        a = rng.normal(size=(6, 6))
        eig = rng.uniform(0.1, 2.0, size=6)
        eig[: k % 4] = [-1e-3, 0.0, -1e-12][: k % 4] if k % 4 else []
        u, _ = np.linalg.qr(a)
        c = (u * eig) @ u.T
        cases += [c, 0.5 * (c + c.T), c * 1e-300, c * 1e300]
    cases += [np.zeros((6, 6)), np.eye(6) * 1.7e308, np.full((6, 6), np.nan)]
    cases += [np.eye(6) + np.triu(np.full((6, 6), 1e-12), 1)]  # not exactly symmetric
    sub = np.eye(6)
    sub[0, 1] = sub[1, 0] = 3e-310  # a subnormal entry
    cases += [sub, np.eye(6) * 1e-305, np.eye(6) * 5e-324, np.eye(6) * 1e-290]
    for c in cases:
        got: list[Any] = []
        for arg, batch in ((c, ()), (c[None], (1,))):
            try:
                out = check_covariance(arg, 6, batch, "covariance")
                got.append(None if out is None else np.reshape(out, (6, 6)))
            except gsv.GSVError as exc:
                got.append(type(exc))
        if isinstance(got[1], np.ndarray):
            assert isinstance(got[0], np.ndarray)
            np.testing.assert_array_equal(got[0], got[1])
        else:
            assert got[0] is got[1]


def test_fast_lane_on_a_composite_follows_its_constituents(lane_calls: list[Any]) -> None:
    """A composite's bound path is made again when a constituent changes (its version key
    holds the constituents')."""
    rng = np.random.default_rng(31)
    a = gsv.BasisGSV("a", gsv.Transform)
    b = gsv.BasisGSV("b", gsv.Transform)
    sv = gsv.StateVariable("s", gsv.Transform)
    sv.update_many([0.0, 5.0, 10.0], make(gsv.Transform, rng, (3,)))
    a.add_edge("p", "q", sv)
    eb = b.add_edge("q", "r", make(gsv.Transform, rng, ()))
    c = gsv.CompositeGSV("c", [a, b])
    for t in (2.0, np.array([1.0, 7.5])):
        for _ in range(2):
            assert_same(c.relationship("p", "r", t), generic(c, "p", "r", t))
    assert len(lane_calls) == 4
    b.remove_edge(eb)
    with pytest.raises(gsv.NoPathError):
        c.relationship("p", "r", 2.0)
    b.add_edge("r", "q", make(gsv.Transform, rng, ()))  # now walked backwards
    assert_same(c.relationship("p", "r", 2.0), generic(c, "p", "r", 2.0))
    assert len(lane_calls) == 5


def test_bound_data_versions_follow_every_source() -> None:
    """A bound path's data versions (read from the sources' version holders where they have
    one, for the sources the joint check examines: those a dependency joins) change with every
    write, also through a derived state variable, which has none."""
    rng = np.random.default_rng(41)
    g = gsv.BasisGSV("dv", gsv.Transform)
    sv = gsv.StateVariable("s", gsv.Transform)
    sv.update_many([0.0, 10.0], make(gsv.Transform, rng, (2,), cov=True))
    sv2 = gsv.StateVariable("s2", gsv.Transform)
    sv2.update_many([0.0, 10.0], make(gsv.Transform, rng, (2,), cov=True))
    dsv = gsv.DerivedStateVariable("d", gsv.Transform, [sv2], lambda t, v: v)
    e1 = g.add_edge("a", "b", sv)
    e2 = g.add_edge("b", "c", dsv)
    g.set_dependency(e1, e2, np.zeros((6, 6)))
    for src in (sv, sv2):
        g.relationship("a", "c", 1.0)
        bound = g._bound_paths[("a", "c", 64)]
        before = bound.data_versions()
        assert before == tuple(s.version for s in bound.timed)
        assert len(before) == 2
        src.update(11.0 + len(before), make(gsv.Transform, rng, (), cov=True))
        after = bound.data_versions()
        assert after != before
        assert after == tuple(s.version for s in bound.timed)
    assert bound.versioned is None  # the derived source has no version holder
    g.remove_edge(g.edges[1])
    g.set_dependency(e1, g.add_edge("b", "c", sv2), np.zeros((6, 6)))
    g.relationship("a", "c", 1.0)
    assert g._bound_paths[("a", "c", 64)].versioned is not None


def test_a_path_of_constants_at_a_time_is_composed_once(monkeypatch):
    """A lookup through static frames at a time (a tf2 lookup always has one) recomposed the
    path on every call (96 us for 10 hops, against 1.3 us without a time); it is composed once
    per version, the same value as without a time and as the derivation's, and a bad time is
    still refused."""
    from gsv.derive import _bound

    g = gsv.BasisGSV("static", gsv.Transform)
    for i in range(10):
        g.add_edge(f"f{i}", f"f{i + 1}", gsv.Transform.from_components(
            [1.0, 0.0, 0.1 * i], position_std=0.1, attitude_std=0.01))
    calls = []
    real = _bound.python_value
    monkeypatch.setattr(_bound, "python_value", lambda b, tt: calls.append(1) or real(b, tt))
    values = [g.relationship("f0", "f10", t) for t in (1.0, 1.5)]  # binds it, composes it
    calls.clear()
    values += [g.relationship("f0", "f10", t) for t in (2.5, -7.0, 1e9)]
    assert calls == []
    ref = g.derivations("f0", "f10", 3.0)[0].value
    for v in values + [g.relationship("f0", "f10")]:
        assert np.array_equal(v.params, ref.params)
        assert np.array_equal(v.covariance, ref.covariance)
    with pytest.raises(gsv.InvalidTimeError, match="times must be finite"):
        g.relationship("f0", "f10", float("nan"))
    g.add_edge("f10", "f11", gsv.Transform.from_components([1.0, 0.0, 0.0]))
    moved = g.relationship("f0", "f10", 1.0)  # a new version: bound again
    assert np.array_equal(moved.params, ref.params)


def test_latest_takes_the_fast_lane_with_the_derivations_answer(monkeypatch):
    """relationship_latest (tf2's Time(0)) built, ranked and evaluated a Derivation on every
    call (0.6-1 ms); with one candidate path it evaluates the bound path at its latest common
    time: the same value and time as derivations_latest, following new samples, and a path of
    constants answers at no time."""
    rng = np.random.default_rng(2)
    g = gsv.BasisGSV("tf", gsv.Transform)
    odom = gsv.StateVariable("odom", gsv.Transform)
    odom.update_many(np.arange(10.0), gsv.Transform.from_components(rng.normal(size=(10, 3))))
    g.add_edge("map", "odom", gsv.Transform.from_components([1.0, 0.0, 0.0]))
    g.add_edge("odom", "base", odom)
    g.add_edge("base", "laser", gsv.Transform.from_components([0.2, 0.0, 0.0]))
    for k in range(3):
        v, t = g.relationship_latest("map", "laser")
        d = g.derivations_latest("map", "laser")[0]
        assert t == d.t == 9.0 + k
        # (the compiled kernel against the Python evaluation: equal to rounding)
        np.testing.assert_allclose(v.params, d.value.params, rtol=1e-12, atol=1e-12)
        odom.update(10.0 + k, gsv.Transform.from_components(rng.normal(size=3)))
    calls: list[int] = []
    monkeypatch.setattr(type(g), "derivations_latest",
                        lambda *a, **k: calls.append(1) or pytest.fail("not the fast lane"))
    g.relationship_latest("map", "laser")
    assert calls == []
    v, t = g.relationship_latest("map", "odom")
    assert t is None and np.array_equal(v.translation, [1.0, 0.0, 0.0])


def test_can_relate_is_tf2s_can_transform():
    """can_relate(frm, to, t): True where relationship answers, False where it would raise for
    want of the relationship (no data at t, no path, unknown node, a time needed); a bad
    argument still raises."""
    g = gsv.BasisGSV("tf", gsv.Transform)
    odom = gsv.StateVariable("o", gsv.Transform)
    odom.update_many([0.0, 1.0], gsv.Transform.from_components(np.zeros((2, 3))))
    g.add_edge("map", "odom", odom)
    g.add_edge("x", "y", gsv.Transform.from_components([1.0, 0.0, 0.0]))
    assert g.can_relate("map", "odom", 0.5) and g.can_relate("x", "y")
    assert not g.can_relate("map", "odom", 2.0)  # after the data
    assert not g.can_relate("map", "odom")  # a time needed
    assert not g.can_relate("map", "y", 0.5)  # no path
    assert not g.can_relate("map", "nope", 0.5)  # unknown node
    assert not g.can_relate("map", "odom", 0.5, accept=lambda d: False)
    with pytest.raises(gsv.InvalidTimeError):
        g.can_relate("map", "odom", "soon")


def test_can_relate_with_a_timeout_waits_for_data_another_thread_records():
    """tf2's can_transform(..., timeout): a /tf callback thread (TransformIngest) records the
    data the query waits for; the wait ends when it is there (not at the timeout), a frame
    that never comes gives False after the timeout, and latest=True asks about the latest
    data (tf2's Time(0)). Bounded: the writer stops itself after 200 messages."""
    import threading

    import gsv.io

    ingest = gsv.io.TransformIngest()
    g = ingest.gsv
    started = threading.Event()

    def callback() -> None:
        started.wait(5)
        for k in range(200):
            ingest.add([{"header": {"stamp": {"sec": k, "nanosec": 0}, "frame_id": "map"},
                         "child_frame_id": "base", "transform": {
                             "translation": {"x": float(k), "y": 0.0, "z": 0.0},
                             "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}])
            if k == 20:
                time.sleep(0.05)  # the data for t = 25 comes after a pause

    writer = threading.Thread(target=callback, daemon=True)
    writer.start()
    assert not g.can_relate("map", "base", 25.0)  # no wait: not yet
    assert not g.can_relate("map", "base", latest=True)
    started.set()
    assert g.can_relate("map", "base", 25.0, timeout=30.0)
    assert g.relationship("map", "base", 25.0).translation[0] == 25.0
    assert g.can_relate("map", "base", latest=True, timeout=30.0)
    writer.join(30)
    assert not writer.is_alive()
    assert not g.can_relate("map", "laser", 1.0, timeout=0.05)  # never comes: False
    assert not g.can_relate("map", "base", 500.0, timeout=0.0)
    for bad, err in (("1 s", gsv.ArgumentTypeError), (-1.0, gsv.InvalidArgumentError),
                     (float("nan"), gsv.InvalidArgumentError), (True, gsv.ArgumentTypeError)):
        with pytest.raises(err, match="timeout"):
            g.can_relate("map", "base", 1.0, timeout=bad)
    with pytest.raises(gsv.InvalidArgumentError, match="latest=True"):
        g.can_relate("map", "base", 1.0, latest=True)


def test_a_lookup_outside_the_data_names_its_frames():
    """tf2 names the frames of a lookup that would extrapolate; the error named only the state
    variable. Every lane now says which lookup it broke, keeping the error's class and
    coverage."""
    g = gsv.BasisGSV("tf", gsv.Transform)
    odom = gsv.StateVariable("map->odom", gsv.Transform)
    odom.update_many([0.0, 1.0], gsv.Transform.from_components(np.zeros((2, 3))))
    g.add_edge("map", "odom", odom)
    g.add_edge("odom", "laser", gsv.Transform.from_components([1.0, 0.0, 0.0]))
    for query in (lambda: g.relationship("map", "laser", 1.5),
                  lambda: g.relationship("map", "laser", 1.5),  # bound by now
                  lambda: g.relationship("map", "laser", np.array([0.5, 3.0])),
                  lambda: g.derivation("map", "laser", 1.5),
                  lambda: g.derivation("map", "laser", 0.5).evaluate(2.0)):
        with pytest.raises(gsv.TimelineForwardError,
                           match="^looking up 'map'→'laser': StateVariable 'map->odom': t=") as e:
            query()
        assert e.value.coverage == (0.0, 1.0)
