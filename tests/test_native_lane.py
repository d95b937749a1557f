"""The compiled kernel behind ``relationship()`` against gsv's pure-Python evaluation.

Random Transform chains (constants with and without covariance and rate, sampled state variables
with linear, hold and Hermite interpolation, with and without covariances, windows; analytic
timelines: Chebyshev records of SPK types 2 and 3, polynomials, constant-rate rotations;
inversions, constant dependencies) are queried through the fast lane, where the kernel answers,
and through ``derivations()``, which always evaluates in Python: the values, covariances and
rates agree to 1e-12, and the kernel is shown to have answered. After every kind of change to
the samples (an append in place, growth into new arrays, a window drop, a replaced sample, a
first covariance) the kernel follows; outside the samples (extrapolation, prediction, errors) it
declines and the Python path answers as always. The switch turns it off.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsv
import gsv.derive._native as native_mod

pytestmark = pytest.mark.skipif(
    not native_mod.native_enabled(), reason="the compiled kernel is not built or switched off"
)

INTERPOLATIONS = ("linear", "hold", "hermite")


@pytest.fixture
def answered(monkeypatch: pytest.MonkeyPatch) -> list[bool]:
    """True for each query the kernel answered, False for each it declined."""
    log: list[bool] = []
    real, real_at = native_mod.NativePath.evaluate, native_mod.NativePath.evaluate_at

    def spy(self: Any, tt: Any) -> Any:  # arrays of times (one time: through evaluate_at)
        got = real(self, tt)
        if np.ndim(tt):
            log.append(got is not None)
        return got

    def spy_at(self: Any, t: float) -> Any:
        got = real_at(self, t)
        log.append(got[0] is not None)  # (value, the snapshots it was answered from)
        return got

    monkeypatch.setattr(native_mod.NativePath, "evaluate", spy)
    monkeypatch.setattr(native_mod.NativePath, "evaluate_at", spy_at)
    return log


def poses(rng: np.random.Generator, n: int, cov: bool, rates: bool) -> gsv.Transform:
    rot = Rotation.from_rotvec(rng.normal(scale=1.2, size=(n, 3)))
    kw: dict[str, Any] = {}
    if rates:
        kw = {"velocity": rng.normal(size=(n, 3)), "angular_velocity": rng.normal(size=(n, 3))}
    c = None
    if cov:
        a = rng.normal(scale=0.05, size=(n, 6, 6))
        c = a @ np.swapaxes(a, -1, -2) + 1e-4 * np.eye(6)
    return gsv.Transform.from_components(rng.normal(scale=3.0, size=(n, 3)), rot, c, **kw)


def chain(seed: int) -> tuple[gsv.BasisGSV, list[Any], int]:
    """n0 → ... → n_k: random hops; returns the GSV, the state variables and k (odd seeds:
    histories with covariance_interpolation="pose", which the kernel answers too)."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 9))
    g = gsv.BasisGSV(f"native-{seed}", gsv.Transform)
    svs: list[Any] = []
    edges = []
    with_cov = bool(rng.random() < 0.5)
    for i in range(k):
        a, b = f"n{i}", f"n{i + 1}"
        if rng.random() < 0.4:
            a, b = b, a
        if rng.random() < 0.25:
            # (some constants carry a rate of their own, which the path's rate includes)
            src: Any = poses(rng, 1, with_cov and rng.random() < 0.7, rng.random() < 0.5)[0]
        elif rng.random() < 0.35:
            src = analytic(rng, with_cov and rng.random() < 0.7)
            svs.append(src)
        else:
            interp = INTERPOLATIONS[int(rng.integers(3))]
            window = 40.0 if rng.random() < 0.3 else None
            # odd seeds blend covariances in the pose errors (covariance_interpolation)
            src = gsv.StateVariable(f"sv{i}", gsv.Transform, interpolation=interp,
                                    window=window,
                                    covariance_interpolation="pose" if seed % 2 else "linear")
            n = int(rng.integers(1, 12)) if interp != "hermite" else int(rng.integers(2, 12))
            if n == 1:  # one sample, at a time every other history covers
                times = np.array([60.0])
            else:
                times = np.sort(rng.choice(np.arange(0.5, 59.5, 0.5), n, replace=False))
                times[0], times[-1] = 0.0, 60.0
            src.update_many(times, poses(rng, n, with_cov, interp == "hermite"))
            svs.append(src)
        edges.append(g.add_edge(a, b, src))
    if with_cov:
        # constant dependencies between consecutive edges with one constant covariance each
        # (constants, analytic timelines), small enough that the joint covariance stays
        # positive definite
        for e1, e2 in itertools.pairwise(edges):
            if steady_cov(e1.source) and steady_cov(e2.source):
                g.set_dependency(e1, e2, 1e-5 * np.eye(6))
    return g, svs, k


ANALYTIC = (gsv.ChebyshevTimeline, gsv.PolynomialTimeline, gsv.ConstantRateRotation)


def analytic(rng: np.random.Generator, cov: bool) -> Any:
    """A random analytic timeline covering [0, 60] (or more): Chebyshev records (SPK type 2 or
    3, kilometres to metres), a polynomial translation, or a constant-rate rotation, with a
    random fixed rotation and one covariance or none."""
    c = None
    if cov:
        a = rng.normal(scale=0.05, size=(6, 6))
        c = a @ a.T + 1e-4 * np.eye(6)
    rot = Rotation.from_rotvec(rng.normal(scale=1.2, size=3))
    kind = int(rng.integers(3))
    if kind == 0:
        n = int(rng.integers(1, 9))
        vc = rng.normal(scale=1e-3, size=(5, max(n - 1, 1), 3)) if rng.random() < 0.5 else None
        return gsv.ChebyshevTimeline(
            gsv.Transform, 0.0, 12.0, rng.normal(scale=1e-2, size=(5, n, 3)),
            velocity_coefficients=vc, rotation=rot if rng.random() < 0.5 else None,
            covariance=c, position_scale=1000.0)
    if kind == 1:
        deg = int(rng.integers(0, 4))
        return gsv.PolynomialTimeline(
            gsv.Transform, rng.normal(scale=0.3 ** np.arange(deg + 1)[:, None], size=(deg + 1, 3)),
            float(rng.uniform(0, 60)), rotation=rot, covariance=c,
            start=-1.0 if rng.random() < 0.5 else -np.inf, end=61.0)
    return gsv.ConstantRateRotation(rot, rng.normal(scale=0.1, size=3), float(rng.uniform(0, 60)),
                                    translation=rng.normal(size=3), covariance=c)


def steady_cov(source: Any) -> bool:
    """The source answers with one constant covariance (a constant with one, or an analytic
    timeline with one)."""
    if isinstance(source, gsv.Transform):
        return bool(np.any(source.covariance))
    return isinstance(source, ANALYTIC) and bool(np.any(source.at(30.0).covariance))


def python_value(g: gsv.BasisGSV, k: int, t: Any) -> gsv.Transform:
    return g.derivations("n0", f"n{k}", t)[0].value  # type: ignore[return-value]


def assert_close(got: gsv.Transform, ref: gsv.Transform) -> None:
    assert got.shape == ref.shape
    np.testing.assert_allclose(got.as_matrix(), ref.as_matrix(), rtol=1e-12, atol=1e-11)
    if ref.covariance is None:
        assert got.covariance is None
    else:
        np.testing.assert_allclose(got.covariance, ref.covariance, rtol=1e-12, atol=1e-13)


def covered_times(svs: list[Any], rng: np.random.Generator, n: int) -> np.ndarray:
    # (every history covers [0, 60] at least; analytic timelines may cover all time)
    lo = max([sv.coverage[0] for sv in svs] + [0.0])
    hi = min([sv.coverage[1] for sv in svs] + [60.0])
    inner = rng.uniform(lo, hi, n)
    ends = [lo, hi]
    samples = [float(x) for sv in svs if not isinstance(sv, ANALYTIC)
               for x in sv.timeline.times if lo <= x <= hi][:4]
    return np.concatenate([inner, ends, samples])


@pytest.mark.parametrize("seed", range(24))
def test_kernel_equals_python_on_random_chains(seed: int, answered: list[bool]) -> None:
    g, svs, k = chain(seed)
    rng = np.random.default_rng(1000 + seed)
    ts = covered_times(svs, rng, 4)
    for t in ts:
        assert_close(g.relationship("n0", f"n{k}", float(t)), python_value(g, k, float(t)))
    batch = ts.reshape(-1) if ts.size % 2 else ts.reshape(2, -1)
    got = g.relationship("n0", f"n{k}", batch)
    assert_close(got, python_value(g, k, batch))
    # the kernel's rate (read lazily) against Python's
    ref = python_value(g, k, batch)
    if ref.velocity is None:  # constants only (no kernel): no rate tracked
        assert got.velocity is None and not svs
    else:
        np.testing.assert_allclose(got.velocity, ref.velocity, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(got.angular_velocity, ref.angular_velocity, rtol=1e-12,
                                   atol=1e-12)
    if svs:
        assert answered and all(answered), "the kernel declined times inside every hop"


def test_kernel_follows_every_kind_of_change(answered: list[bool]) -> None:
    rng = np.random.default_rng(3)
    g = gsv.BasisGSV("changes", gsv.Transform)
    a = gsv.StateVariable("a", gsv.Transform, window=30.0)
    b = gsv.StateVariable("b", gsv.Transform, on_duplicate="replace")
    a.update_many(np.arange(5.0), poses(rng, 5, False, False))
    b.update_many(np.arange(5.0), poses(rng, 5, False, False))
    g.add_edge("x", "y", a)
    g.add_edge("z", "y", b)  # walked backwards
    g.add_edge("z", "w", poses(rng, 1, False, False)[0])

    def check(t: float) -> None:
        answered.clear()
        assert_close(g.relationship("x", "w", t), g.derivations("x", "w", t)[0].value)
        assert answered == [True]

    check(2.5)
    a.update(5.0, poses(rng, 1, False, False)[0])  # in place: the same arrays
    b.update(5.0, poses(rng, 1, False, False)[0])
    check(4.5)
    for s in range(6, 80):  # growth into new arrays, and the window drops the first samples
        a.update(float(s), poses(rng, 1, False, False)[0])
        b.update(float(s), poses(rng, 1, False, False)[0])
    assert a.coverage[0] > 0.0
    check(70.25)
    b.update(70.0, poses(rng, 1, False, False)[0])  # a replaced sample: new arrays
    check(70.25)
    a.update(80.0, poses(rng, 1, True, False)[0])  # the first covariance
    b.update(80.0, poses(rng, 1, True, False)[0])
    check(79.5)
    assert g.relationship("x", "w", 79.5).covariance.any()


def test_paths_sharing_arrays_and_arrays_freed_and_made_again(answered: list[bool]) -> None:
    """Every path bound to the same sample arrays shares one interval cache (9900 pairs of a
    100-frame tree over 99 edges' arrays: 30 -> 12 KB a pair). Histories are dropped and made
    again with the same length and new numbers (freed memory is reused at the same address):
    every answer is still the Python evaluation's."""
    import gc

    rng = np.random.default_rng(11)
    for _ in range(5):
        g = gsv.BasisGSV("shared", gsv.Transform)
        for i in range(1, 7):
            sv = gsv.StateVariable(f"e{i}", gsv.Transform)
            sv.update_many(np.arange(32.0), poses(rng, 32, bool(i % 2), False))
            g.add_edge(f"n{int(rng.integers(0, i))}", f"n{i}", sv)
        ts = rng.uniform(0.0, 31.0, 2)
        for a in range(7):
            for b in range(7):
                if a != b:
                    answered.clear()
                    for t in ts:
                        got = g.relationship(f"n{a}", f"n{b}", float(t))
                        assert_close(got, g.derivations(f"n{a}", f"n{b}", float(t))[0].value)
                    assert answered and all(answered)
        del g, sv
        gc.collect()


def test_dependencies_on_covariances_varying_by_sample(answered: list[bool]) -> None:
    """A path with constant dependencies whose sampled covariances vary from sample to sample
    (any real estimator) was never given to the kernel: each query ran the Python evaluation.
    Now its joint check runs at the query time on the correlated hops' covariances alone and
    the kernel answers, with the Python evaluation's values; a time where the joint
    covariance is not PSD still raises the Python evaluation's CovarianceError."""
    rng = np.random.default_rng(21)
    g = gsv.BasisGSV("deps", gsv.Transform)
    edges = []
    for i in range(4):
        sv = gsv.StateVariable(f"e{i}", gsv.Transform)
        scale = (1.0 + rng.uniform(size=(40, 1, 1))) * 1e-4
        if i == 1:
            scale[20:] = 1e-9  # from t = 20 on, too small for the dependency below
        sv.update_many(np.arange(40.0), gsv.Transform.from_components(
            rng.normal(size=(40, 3)), covariance=np.eye(6)[None] * scale))
        edges.append(g.add_edge(f"n{i}", f"n{i + 1}", sv))
    g.set_dependency(edges[0], edges[1], np.eye(6) * 3e-5)
    g.set_dependency(edges[2], edges[3], np.eye(6) * 2e-5)
    for t in (0.0, 3.25, 7.5, 18.9):
        answered.clear()
        assert_close(g.relationship("n0", "n4", t), g.derivations("n0", "n4", t)[0].value)
        assert answered == [True]
    batch = np.linspace(0.0, 18.0, 50)
    answered.clear()
    assert_close(g.relationship("n0", "n4", batch), g.derivations("n0", "n4", batch)[0].value)
    assert answered == [True]
    for t in (25.5, np.array([10.0, 30.0])):
        with pytest.raises(gsv.CovarianceError, match="not positive semi-definite") as lane:
            g.relationship("n0", "n4", t)
        with pytest.raises(gsv.CovarianceError) as ref:
            g.derivations("n0", "n4", t)
        assert str(lane.value) == str(ref.value)


def test_outside_the_samples_python_answers(answered: list[bool]) -> None:
    rng = np.random.default_rng(5)
    g = gsv.BasisGSV("outside", gsv.Transform)
    held = gsv.StateVariable("held", gsv.Transform, extrapolation="hold")
    strict = gsv.StateVariable("strict", gsv.Transform)
    for sv in (held, strict):
        sv.update_many([0.0, 10.0], poses(rng, 2, True, False))
    g.add_edge("a", "b", held)
    g.add_edge("b", "c", strict)
    assert_close(g.relationship("a", "b", 12.0), g.derivations("a", "b", 12.0)[0].value)
    with pytest.raises(gsv.TimelineRangeError) as lane:
        g.relationship("a", "c", 12.0)
    with pytest.raises(gsv.TimelineRangeError) as generic:
        g.derivations("a", "c", 12.0)
    assert str(lane.value) == str(generic.value)
    assert answered == [False, False]
    answered.clear()
    assert_close(g.relationship("a", "c", 5.0), g.derivations("a", "c", 5.0)[0].value)
    assert answered == [True]


def test_overflow_is_python_s_error(answered: list[bool]) -> None:
    g = gsv.BasisGSV("huge", gsv.Transform)
    sv = gsv.StateVariable("s", gsv.Transform)
    sv.update_many([0.0, 1.0], gsv.Transform.from_components([[1e308, 0, 0], [1e308, 0, 0]]))
    g.add_edge("a", "b", sv)
    g.add_edge("b", "c", gsv.Transform.from_components([1e308, 0, 0]))
    with pytest.raises(gsv.NonFiniteError):
        g.relationship("a", "c", 0.5)
    assert answered == [False]


def test_the_switch(answered: list[bool]) -> None:
    g, svs, k = chain(7)
    t = float(covered_times(svs, np.random.default_rng(0), 1)[0])
    on = g.relationship("n0", f"n{k}", t)
    assert answered == [True]
    old = gsv.use_native(False)
    try:
        assert old is True and not gsv.native_enabled()
        answered.clear()
        off = g.relationship("n0", f"n{k}", t)
        assert answered == []
        assert_close(on, off)
    finally:
        gsv.use_native(old)
    assert gsv.native_enabled()
    with pytest.raises(gsv.ArgumentTypeError):
        gsv.use_native(1)  # type: ignore[arg-type]


def _pose(t: Any) -> gsv.Transform:
    """A pose linear in translation and turning at a constant rate about one axis: linear +
    slerp interpolation between any two samples of it is exact."""
    t = np.asarray(t, dtype=np.float64)
    trans = np.stack([t, 0.5 * t, np.zeros_like(t)], axis=-1)
    return gsv.Transform.from_components(trans, Rotation.from_rotvec(
        np.multiply.outer(0.1 * t, [0.0, 0.0, 1.0])))


@pytest.mark.parametrize("window", [None, 3.0])
def test_kernel_under_a_writer_and_readers(window: float | None, answered: list[bool]) -> None:
    """Readers query (one time and batches) while a writer appends samples (in place, and into
    new arrays as the buffer grows, and with a window dropping old ones): every answer is the
    exact pose at its time, composed with a constant edge, walked forward and backward."""
    import threading
    import time

    sv = gsv.StateVariable("moving", gsv.Transform, window=window)
    sv.update_many([0.0, 0.01], _pose(np.array([0.0, 0.01])))
    g = gsv.BasisGSV("stress", gsv.Transform)
    g.add_edge("A", "B", sv)
    mount = _pose(7.0)
    g.add_edge("C", "B", mount)  # walked backwards from B
    samples = [_pose(k * 0.01) for k in range(2, 1002)]  # made before the clock starts
    errors: list[BaseException] = []
    worst = [0.0]
    counts = [0]
    stop = threading.Event()

    def writer() -> None:
        try:
            for k, value in enumerate(samples, start=2):
                if stop.is_set():
                    break
                sv.update(k * 0.01, value)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def reader(seed: int) -> None:
        rng = np.random.default_rng(seed)
        try:
            for _ in range(120):  # bounded
                lo, hi = sv.coverage
                t = rng.uniform(lo, hi, size=int(rng.integers(1, 5)))
                one = float(t[0])
                try:
                    got = [(np.array(one), g.relationship("A", "C", one)),
                           (t, g.relationship("A", "C", t))]
                except gsv.TimelineRangeError:
                    continue  # the window moved past t: refused, never answered wrongly
                for tt, v in got:
                    want = (_pose(tt) @ mount.inv()).as_matrix()
                    worst[0] = max(worst[0], float(np.max(np.abs(v.as_matrix() - want))))
                counts[0] += 1
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=reader, args=(s,)) for s in range(2)]
    threads.append(threading.Thread(target=writer))
    start = time.monotonic()
    for th in threads:
        th.start()
    for th in threads[:2]:
        th.join(timeout=30)
    stop.set()
    threads[2].join(timeout=30)
    assert not errors, errors
    assert time.monotonic() - start < 60
    assert counts[0] > 50
    assert worst[0] < 1e-9, worst[0]
    assert answered.count(True) > 50  # the kernel answered (not only the Python path)
