"""LagrangeTimeline: SPK types 9 and 13 against CSPICE (spiceypy), scipy and an analytic orbit;
window choice, batches, covariance, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import BATCH_SHAPES, assert_ulps_close
from scipy.interpolate import BarycentricInterpolator, KroghInterpolator
from scipy.spatial.transform import Rotation

import gsv
from gsv.timelines import LagrangeTimeline
from gsv.timelines._lagrange import window_starts

MU_EARTH = 3.986004418e5  # km^3/s^2
ET0 = 6.0e8  # TDB seconds past J2000 (2019): far from 0, as real ephemerides are


def orbit(t):
    """An inclined, eccentric Keplerian-looking ellipse (km, km/s), exact derivative."""
    a, e = 7200.0, 0.05
    n = np.sqrt(MU_EARTH / a**3)
    th = n * t
    c, s = np.cos(th), np.sin(th)
    r = np.stack([a * (c - e), a * np.sqrt(1 - e * e) * s * 0.9, a * s * 0.4], axis=-1)
    v = np.stack([-a * n * s, a * np.sqrt(1 - e * e) * n * c * 0.9, a * n * c * 0.4], axis=-1)
    return r, v


def uneven_times(n, seed=0):
    rng = np.random.default_rng(seed)
    return ET0 + np.cumsum(rng.uniform(20.0, 80.0, n))


def query_times(times, seed=1):
    """Random times inside, near both ends, exactly at every sample and at midpoints."""
    rng = np.random.default_rng(seed)
    span = times[-1] - times[0]
    mids = 0.5 * (times[1:] + times[:-1])
    return np.concatenate([
        rng.uniform(times[0], times[-1], 300), times, mids,
        times[0] + rng.uniform(0, 1e-3, 5) * span, times[-1] - rng.uniform(0, 1e-3, 5) * span,
        np.nextafter(times[1:4], np.inf), np.nextafter(times[-4:-1], -np.inf),
    ])


@pytest.fixture(scope="module")
def spice():
    return pytest.importorskip("spiceypy")


def spice_states(sp, tmp_path, times, states, kind, degree, target):
    path = str(tmp_path / f"t{kind}_{degree}.bsp")
    h = sp.spkopn(path, "gsv test", 0)
    write = sp.spkw09 if kind == 9 else sp.spkw13
    write(h, target, 399, "J2000", float(times[0]), float(times[-1]), f"type {kind}", degree,
          len(times), states.tolist(), times.tolist())
    sp.spkcls(h)
    return path


def spkgeo_many(sp, path, target, q):
    sp.furnsh(path)
    try:
        return np.array([sp.spkgeo(target, float(t), "J2000", 399)[0] for t in q])
    finally:
        sp.unload(path)


# ---------------------------------------------------------------------- CSPICE oracle


# n = 250 > 100 samples: SPICE's reader then searches its epoch directories too
@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5, 7, 8, 11, 15])
def test_lagrange_equals_spk_type9(spice, tmp_path, degree):
    """SPK type 9 written by CSPICE's spkw09, read by spkgeo, at 530+ times (random, both
    ends, every sample, every midpoint, next to samples). gsv's window is SPKR09's: positions
    and velocities (the velocity samples' interpolant) agree to 2e-14 relative over all
    degrees (measured); bound 1e-12 (another window would differ by the interpolation error,
    1e-10 relative and more)."""
    times = uneven_times(250)
    r, v = orbit(times - ET0)
    path = spice_states(spice, tmp_path, times, np.hstack([r, v]), 9, degree, -901)
    q = query_times(times)
    ref = spkgeo_many(spice, path, -901, q)
    tl = LagrangeTimeline(times, r, velocities=v, degree=degree, position_scale=1000.0)
    got = tl.at(q)
    scale_r, scale_v = np.max(np.abs(r)), np.max(np.abs(v))
    assert np.max(np.abs(got.translation / 1000.0 - ref[:, :3])) / scale_r < 1e-12
    assert np.max(np.abs(got.velocity / 1000.0 - ref[:, 3:])) / scale_v < 1e-12


@pytest.mark.parametrize("degree", [1, 3, 5, 7, 9, 15])
def test_hermite_equals_spk_type13(spice, tmp_path, degree):
    """SPK type 13 (Hermite, window (degree + 1) / 2) by spkw13 and spkgeo: positions agree to
    1.5e-14 relative, velocities (the derivative) to 2e-12 at degree 15 (SPICE's HRMINT forms it
    by another recurrence); bound 1e-11 (measured)."""
    times = uneven_times(230, seed=2)
    r, v = orbit(times - ET0)
    path = spice_states(spice, tmp_path, times, np.hstack([r, v]), 13, degree, -902)
    q = query_times(times, seed=3)
    ref = spkgeo_many(spice, path, -902, q)
    tl = LagrangeTimeline(times, r, velocities=v, degree=degree, method="hermite",
                          position_scale=1000.0)
    got = tl.at(q)
    scale_r, scale_v = np.max(np.abs(r)), np.max(np.abs(v))
    assert np.max(np.abs(got.translation / 1000.0 - ref[:, :3])) / scale_r < 1e-11
    assert np.max(np.abs(got.velocity / 1000.0 - ref[:, 3:])) / scale_v < 1e-11


def test_window_starts_match_spkr09_rule_by_hand():
    """The rule written out on a small case (0-based): odd windows centre on the nearer sample
    (the later one on a tie), even windows put the last sample before t at w/2, both shifted
    to stay inside the data."""
    times = np.array([0.0, 1.0, 3.0, 4.0, 8.0, 9.0, 10.0])
    t = np.array([0.0, 0.4, 0.5, 1.0, 2.0, 2.1, 3.0, 6.0, 6.1, 9.9, 10.0])
    assert window_starts(times, t, 3).tolist() == [0, 0, 0, 0, 1, 1, 1, 3, 3, 4, 4]
    assert window_starts(times, t, 2).tolist() == [0, 0, 0, 0, 1, 1, 1, 3, 3, 5, 5]
    assert window_starts(times, t, 4).tolist() == [0, 0, 0, 0, 0, 0, 0, 2, 2, 3, 3]
    assert window_starts(times, t, 7).tolist() == [0] * 11
    assert window_starts(times[:1], np.array([0.0]), 1).tolist() == [0]


# ---------------------------------------------------------------------- scipy and analytic


def test_lagrange_without_velocities_against_scipy_barycentric():
    """Without velocity samples the velocity is the position interpolant's derivative: compare
    each query with scipy's BarycentricInterpolator on the same window (measured: values 1e-15
    relative, derivatives 5e-14; bounds 1e-14 and 1e-12; windows from window_starts)."""
    times = uneven_times(40, seed=4)
    r, _ = orbit(times - ET0)
    tl = LagrangeTimeline(times, r, degree=6)
    q = query_times(times, seed=5)[::7]
    got = tl.at(q)
    first = window_starts(times, q, 7)
    for k, (t, f) in enumerate(zip(q, first, strict=True)):
        win = slice(f, f + 7)
        ip = BarycentricInterpolator(times[win] - ET0, r[win])
        assert np.allclose(got.translation[k], ip(t - ET0), rtol=0, atol=1e-14 * 7200 * 4)
        assert np.allclose(got.velocity[k], ip.derivative(t - ET0), rtol=0, atol=1e-12 * 7.5)


def test_hermite_against_scipy_krogh():
    """Hermite = Krogh interpolation with each node repeated (value, derivative): positions
    agree to 1e-15 relative, velocities to 7e-14 (measured; bounds 1e-13 and 1e-12)."""
    times = uneven_times(30, seed=6)
    r, v = orbit(times - ET0)
    tl = LagrangeTimeline(times, r, velocities=v, degree=9, method="hermite")
    q = query_times(times, seed=7)[::9]
    got = tl.at(q)
    first = window_starts(times, q, 5)
    for k, (t, f) in enumerate(zip(q, first, strict=True)):
        xs = np.repeat(times[f:f + 5] - ET0, 2)
        ys = np.empty((10, 3))
        ys[0::2], ys[1::2] = r[f:f + 5], v[f:f + 5]
        ip = KroghInterpolator(xs, ys)
        assert np.allclose(got.translation[k], ip(t - ET0), rtol=0, atol=1e-13 * 7200)
        assert np.allclose(got.velocity[k], ip.derivative(t - ET0), rtol=0, atol=1e-12 * 7.5)


@pytest.mark.parametrize(("method", "degree", "tol_r", "tol_v"), [
    ("lagrange", 8, 1e-8, 1e-10), ("hermite", 7, 1e-9, 1e-10), ("lagrange", 1, 10.0, 1e-2),
])
def test_against_the_analytic_orbit(method, degree, tol_r, tol_v):
    """Interpolation error against the exact orbit (km, km/s), with 20-80 s spacing on a
    100-minute orbit (measured): degree 8 Lagrange 1.2e-9 km, Hermite 7 (4 samples) 9e-11 km,
    velocities 5e-12 km/s; linear 6 km (velocity 6e-3 km/s)."""
    times = uneven_times(120, seed=8)
    r, v = orbit(times - ET0)
    tl = LagrangeTimeline(times, r, velocities=v, degree=degree, method=method)
    q = np.random.default_rng(9).uniform(times[0], times[-1], 500)
    got = tl.at(q)
    er, ev = orbit(q - ET0)
    assert np.max(np.abs(got.translation - er)) < tol_r
    assert np.max(np.abs(got.velocity - ev)) < tol_v


def test_reproduces_polynomials_exactly():
    """A cubic is reproduced by Lagrange degree 3 and by Hermite with two samples (degree 3),
    with its exact derivative, in every window."""
    rng = np.random.default_rng(10)
    c = rng.normal(size=(4, 3))
    times = np.sort(rng.uniform(-5, 5, 12))
    p = np.polynomial.polynomial.polyval(times, c).T
    dp = np.polynomial.polynomial.polyval(times, np.polynomial.polynomial.polyder(c)).T
    q = rng.uniform(times[0], times[-1], 50)
    exp_x = np.polynomial.polynomial.polyval(q, c).T
    exp_v = np.polynomial.polynomial.polyval(q, np.polynomial.polynomial.polyder(c)).T
    for tl in (LagrangeTimeline(times, p, degree=3),
               LagrangeTimeline(times, p, velocities=dp, degree=3, method="hermite")):
        got = tl.at(q)
        assert np.allclose(got.translation, exp_x, rtol=0, atol=1e-10)
        assert np.allclose(got.velocity, exp_v, rtol=0, atol=1e-10)


# ---------------------------------------------------------------------- a timeline like others


def _timeline(**kw):
    times = uneven_times(20, seed=11)
    r, v = orbit(times - ET0)
    args = {"velocities": v, "degree": 5, "position_scale": 1000.0}
    args.update(kw)
    return LagrangeTimeline(times, r, **args), times


@pytest.mark.parametrize("shape", BATCH_SHAPES)
@pytest.mark.parametrize("method", ["lagrange", "hermite"])
def test_batch_shapes_equal_scalar_queries(shape, method):
    tl, times = _timeline(method=method, covariance=np.eye(6) * 4.0)
    q = np.random.default_rng(12).uniform(times[0], times[-1], shape)
    batch = tl.at(q)
    assert batch.shape == shape and batch.covariance.shape == shape + (6, 6)
    for i in np.ndindex(shape):
        one = tl.at(float(q[i]))
        assert one.shape == ()
        assert_ulps_close(one.params, batch.params[i])
        assert_ulps_close(one.derivative, batch.derivative[i])
        assert_ulps_close(one.covariance, batch.covariance[i])


def test_rotation_is_fixed_and_velocity_in_the_rate():
    rot = Rotation.from_euler("zyx", [10, 20, 30], degrees=True)
    tl, times = _timeline(rotation=rot, velocities=None)
    v = tl.at(times[3] + 1.0)
    assert np.allclose(v.rotation.as_matrix(), rot.as_matrix(), atol=1e-15)
    assert np.allclose(v.derivative[3:], 0.0)
    assert np.allclose(v.derivative[:3], v.velocity)
    h = 0.1  # times near 6e8 s resolve 1.2e-7 s: a smaller step would be rounded
    fd = (tl.at(times[3] + 1.0 + h).translation - tl.at(times[3] + 1.0 - h).translation) / (2 * h)
    assert np.allclose(v.velocity, fd, rtol=1e-6)


def test_coverage_extrapolation_and_range_errors():
    tl, times = _timeline()
    assert tl.coverage == (float(times[0]), float(times[-1]))
    with pytest.raises(gsv.TimelineBackwardError, match="before its coverage"):
        tl.at(times[0] - 1.0)
    with pytest.raises(gsv.TimelineForwardError, match="after its coverage"):
        tl.at(np.array([times[-1], times[-1] + 2.0]))
    hold, _ = _timeline(extrapolation="hold")
    v = hold.at(np.array([times[0] - 50.0, times[-1] + 50.0]))
    assert np.allclose(v.translation, hold.at(np.array([times[0], times[-1]])).translation)
    assert np.all(v.derivative == 0.0)
    assert hold.covers(times[0] - 1e9) and not tl.covers(times[0] - 1.0)


def test_a_narrower_coverage_uses_the_samples_outside_it():
    full, times = _timeline()
    lo, hi = float(times[2]) + 0.5, float(times[-3]) - 0.5
    part, _ = _timeline(start=lo, end=hi)
    assert part.coverage == (lo, hi)
    q = np.array([lo, hi])
    assert_ulps_close(part.at(q).params, full.at(q).params)
    with pytest.raises(gsv.TimelineBackwardError):
        part.at(float(times[1]))


def test_covariance_constant_and_interpolated_between_epochs():
    c1 = np.diag([1.0, 2.0, 3.0, 1e-6, 1e-6, 1e-6])
    c2 = np.diag([5.0, 2.0, 1.0, 1e-6, 2e-6, 3e-6])
    c2[0, 1] = c2[1, 0] = 0.5
    tl, times = _timeline(covariance=c1)
    assert np.array_equal(tl.at(times[4]).covariance, c1)
    assert tl._uniform_covariance() is not None
    ct = np.array([times[2], times[10]])
    tl2, _ = _timeline(covariance=(ct, np.stack([c1, c2])))
    q = np.array([times[0], ct[0], 0.75 * ct[0] + 0.25 * ct[1], ct[1], times[-1]])
    got = tl2.at(q).covariance
    exp = [c1, c1, 0.75 * c1 + 0.25 * c2, c2, c2]
    assert np.allclose(got, exp, rtol=1e-14, atol=0)
    assert np.all(np.linalg.eigvalsh(got) >= 0)
    assert tl2._uniform_covariance() is None
    one, _ = _timeline(covariance=(ct[:1], c1[None]))
    assert np.allclose(one.at(times[-1]).covariance, c1)


def test_in_a_graph_with_a_derived_path():
    """An edge of a GSV: the derivation composes it with a constant like any timeline."""
    tl, times = _timeline(covariance=np.eye(6) * 1e-2)
    g = gsv.BasisGSV("orbit", gsv.Transform)
    g.add_edge("EARTH", "SC", tl)
    g.add_edge("SC", "CAM", gsv.Transform.from_components([1.0, 0.0, 0.0]))
    q = np.linspace(times[0], times[-1], 7)
    got = g.relationship("EARTH", "CAM", t=q)
    assert got.shape == (7,)
    assert np.allclose(got.translation, tl.at(q).translation + [1.0, 0.0, 0.0], atol=1e-6)
    assert np.allclose(got.velocity, tl.at(q).velocity, atol=1e-9)


def test_inputs_are_copied():
    times = uneven_times(10, seed=13)
    r, v = orbit(times - ET0)
    tl = LagrangeTimeline(times, r, velocities=v, degree=3)
    before = tl.at(times[4] + 3.0)
    times[...] = 0.0
    r[...] = 7.0
    v[...] = 7.0
    after = tl.at(float(tl.times[4]) + 3.0)
    assert np.array_equal(before.params, after.params)
    assert not tl.times.flags.writeable and not tl.positions.flags.writeable


# ---------------------------------------------------------------------- bad input

T5 = np.arange(5.0)
P5 = np.zeros((5, 3))


@pytest.mark.parametrize(("kw", "error", "match"), [
    ({"times": [0.0, 1.0, 1.0, 2.0, 3.0]}, gsv.InvalidArgumentError,
     r"increase strictly; times\[2\] = 1.0 does not follow times\[1\]"),
    ({"times": [0.0, 2.0, 1.0, 3.0, 4.0]}, gsv.InvalidArgumentError, "increase strictly"),
    ({"degree": 5}, gsv.InvalidArgumentError, "needs windows of 6 samples; got only 5"),
    ({"degree": 11, "method": "hermite", "velocities": P5}, gsv.InvalidArgumentError,
     "needs windows of 6 samples"),
    ({"degree": 0}, gsv.InvalidArgumentError, "at least 1"),
    ({"degree": 2.0}, gsv.ArgumentTypeError, "integer"),
    ({"degree": True}, gsv.ArgumentTypeError, "integer"),
    ({"method": "hermite"}, gsv.InvalidArgumentError, "pass velocities="),
    ({"method": "spline"}, gsv.InvalidArgumentError, "'lagrange' or 'hermite'"),
    ({"positions": np.zeros((4, 3))}, gsv.ShapeError, r"shape \(5, 3\).*got \(4, 3\)"),
    ({"positions": np.zeros((5, 2))}, gsv.ShapeError, r"positions of shape \(5, 3\)"),
    ({"velocities": np.zeros(3)}, gsv.ShapeError, "velocities of shape"),
    ({"times": np.zeros((5, 1))}, gsv.ShapeError, r"times of shape \(n,\)"),
    ({"times": []}, gsv.ShapeError, "n >= 1"),
    ({"positions": np.full((5, 3), np.nan)}, gsv.NonFiniteError, "positions"),
    ({"times": [0.0, 1.0, np.nan, 3.0, 4.0]}, gsv.InvalidTimeError, "finite"),
    ({"position_scale": 0.0}, gsv.InvalidArgumentError, "nonzero"),
    ({"covariance": np.eye(5)}, gsv.ShapeError, "6, 6"),
    ({"covariance": -np.eye(6)}, gsv.CovarianceError, "not positive semi-definite"),
    ({"covariance": ([0.0, 1.0], np.zeros((3, 6, 6)))}, gsv.ShapeError, r"\(2, 6, 6\)"),
    ({"covariance": ([1.0, 0.0], np.zeros((2, 6, 6)))}, gsv.InvalidArgumentError,
     "increase strictly"),
    ({"covariance": ([0.0, 1.0], np.stack([np.eye(6), -np.eye(6)]))}, gsv.CovarianceError,
     "not positive semi-definite"),
    ({"start": -1.0}, gsv.InvalidArgumentError, r"within the samples' span \[0.0, 4.0\]"),
    ({"start": 3.0, "end": 2.0}, gsv.InvalidArgumentError, "must be ordered"),
    ({"extrapolation": "clamp"}, gsv.InvalidArgumentError, "'raise' or 'hold'"),
])
def test_bad_input_is_refused_with_a_specific_error(kw, error, match):
    args = {"times": T5, "positions": P5, "degree": 3}
    args.update(kw)
    times, positions = args.pop("times"), args.pop("positions")
    with pytest.raises(error, match=match):
        LagrangeTimeline(times, positions, **args)
