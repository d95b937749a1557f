"""Timelines and state variables: interpolation against tf2, every timeline kind, batch queries."""

from __future__ import annotations

import ast
import functools
import json
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_ulps_close
from hypothesis import given
from hypothesis import strategies as hst
from scipy.spatial.transform import Rotation

import gsv
from gsv.timelines import (
    ChebyshevTimeline,
    ConstantRateRotation,
    ConstantTimeline,
    DerivedStateVariable,
    KeplerConic,
    LagrangeTimeline,
    MatrixTimeline,
    PiecewiseTimeline,
    PolynomialTimeline,
    ProxyStateVariable,
    SampledTimeline,
)

FIXTURES = Path(__file__).resolve().parent / "fixtures"
SYSTEM_PYTHON = "/usr/bin/python3"
MU_MARS = 4.282837e13


@functools.cache
def has_system_tf2() -> bool:
    """Whether the system python has tf2 (asked when a test needing it is set up: the
    skipif conditions are strings, so collecting this module starts no process)."""
    try:
        return subprocess.run(
            [SYSTEM_PYTHON, "-c", "import tf2_py, rospy, geometry_msgs.msg"],
            capture_output=True, timeout=60,
        ).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def chain_from_reference(data) -> gsv.BasisGSV:
    g = gsv.BasisGSV("tf", gsv.Transform)
    for e in data["edges"]:
        sv = gsv.StateVariable(f"{e['frm']}->{e['to']}", gsv.Transform)
        for s in e["samples"]:
            sv.update(s["ns"] * 1e-9, gsv.Transform.from_components(s["translation"], s["quat"]))
        g.add_edge(e["frm"], e["to"], sv)
    return g


def compare_with_tf2(data):
    g = chain_from_reference(data)
    times = np.array([q["ns"] for q in data["lookups"]]) * 1e-9
    got = g.relationship("f0", "f10", t=times)
    exp_t = np.array([q["translation"] for q in data["lookups"]])
    exp_r = Rotation.from_quat([q["quat"] for q in data["lookups"]]).as_matrix()
    assert got.shape == (1000,)
    assert np.max(np.abs(got.translation - exp_t)) < 1e-9
    assert np.max(np.abs(got.as_matrix()[:, :3, :3] - exp_r)) < 1e-9


def test_interpolation_equals_tf2_fixture():
    """Values generated with tf2's BufferCore (tests/fixtures/tf2_reference.py) at 1000 random
    times over a 10-edge chain; gsv agrees to 1e-9."""
    compare_with_tf2(json.loads((FIXTURES / "tf2_chain10.json").read_text()))


@pytest.mark.skipif("not has_system_tf2()", reason="Debian python3-tf2 not installed")
def test_interpolation_equals_tf2_live():
    out = subprocess.run(
        [SYSTEM_PYTHON, str(FIXTURES / "tf2_reference.py")], capture_output=True, text=True,
        check=True, timeout=300,
    )
    compare_with_tf2(json.loads(out.stdout))


# ---------------------------------------------------------------------- every timeline kind


def _transform_samples(n=8, seed=0, rates=False):
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(0, 10, n))
    vals = []
    for _ in range(n):
        kw = {}
        if rates:
            kw = {"velocity": rng.normal(size=3), "angular_velocity": rng.normal(size=3) * 0.3}
        vals.append(gsv.Transform.from_components(
            rng.normal(size=3), Rotation.random(rng=rng), np.eye(6) * rng.uniform(0.01, 0.1),
            **kw))
    return times, vals


def sampled(interpolation, rates=False):
    tl = SampledTimeline(gsv.Transform, interpolation=interpolation)
    for t, v in zip(*_transform_samples(rates=rates), strict=True):
        tl.append(t, v)
    return tl


def _cheb():
    rng = np.random.default_rng(3)
    return ChebyshevTimeline(gsv.Transform, 0.0, 2.0, rng.normal(size=(5, 7, 3)) * 1e3)


def _conic():
    return KeplerConic([3.6e6, 1e5, 0.0], [100.0, 3300.0, 500.0], 0.0, MU_MARS)


def _lagrange(method):
    """An SPK type 9 / 13 style timeline over [0, 10] with uneven samples and a covariance."""
    rng = np.random.default_rng(12)
    times = np.concatenate([[0.0], np.sort(rng.uniform(0.2, 9.8, 10)), [10.0]])
    pos = np.stack([np.cos(times), np.sin(times), 0.1 * times], axis=-1) * 1e3
    vel = np.stack([-np.sin(times), np.cos(times), np.full_like(times, 0.1)], axis=-1) * 1e3
    return LagrangeTimeline(times, pos, velocities=vel, degree=5, method=method,
                            rotation=Rotation.from_euler("z", 30, degrees=True),
                            covariance=np.eye(6) * 0.01)


def _poly_rng():
    """The generator after the polynomial's coefficients (the values _kinds() always had)."""
    rng = np.random.default_rng(9)
    rng.normal(size=(4, 3))
    return rng


def _predicted():
    predicted = SampledTimeline(gsv.Transform, prediction=_conic())
    for t, v in zip(*_transform_samples(), strict=True):
        predicted.append(t - 20.0, v)  # estimates in [-20, -10], prediction beyond
    return predicted


def _derived():
    base = gsv.StateVariable("prop", gsv.Offset)
    for k in range(11):
        base.update(float(k), gsv.Offset(100.0 - 3 * k, 0.01))
    return DerivedStateVariable(
        "com", gsv.Offset, [base], lambda t, m: gsv.Offset.core.new(m.params * 0.01, None)
    )


#: One builder per timeline kind: a test about one kind builds only that one, fresh (building
#: all of them for each of ~250 parametrized tests took ~7 s).
KIND_MAKERS = {
    "linear": lambda: sampled("linear"),
    "hold": lambda: sampled("hold"),
    "hermite": lambda: sampled("hermite", rates=True),
    "chebyshev": _cheb,
    "lagrange": lambda: _lagrange("lagrange"),
    "lagrange hermite": lambda: _lagrange("hermite"),
    "conic": _conic,
    "hyperbola": lambda: KeplerConic([3.6e6, 1e5, 0.0], [100.0, 6000.0, 500.0], 0.0, MU_MARS),
    "polynomial": lambda: PolynomialTimeline(
        gsv.Transform, np.random.default_rng(9).normal(size=(4, 3)), 1.0, start=0.0, end=10.0,
        rotation=Rotation.from_euler("x", 20, degrees=True)),
    "polynomial offset": lambda: PolynomialTimeline(
        gsv.Offset, [1e-3, 2e-6, 3e-9], 0.0, covariance=1e-8),
    "constant rate": lambda: ConstantRateRotation(
        Rotation.random(rng=_poly_rng()), [0.0, 0.0, 7.088e-5], 0.0, translation=[1.0, 2.0, 3.0]),
    "constant": lambda: ConstantTimeline(
        gsv.Transform.from_components([1, 2, 3]), start=0.0, end=10.0),
    "piecewise": lambda: PiecewiseTimeline([
        PolynomialTimeline(gsv.Transform, [[0, 0, 0], [1, 0, 0]], 0.0, start=0.0, end=4.0),
        PolynomialTimeline(gsv.Transform, [[4, 0, 0], [0, 1, 0]], 4.0, start=4.0, end=10.0),
    ]),
    "with prediction": _predicted,
    "derived": _derived,
}


def _kind(name):
    return KIND_MAKERS[name]()


def _kinds():
    return {name: make() for name, make in KIND_MAKERS.items()}


@pytest.mark.parametrize("kind", list(KIND_MAKERS))
def test_batch_equals_scalar_queries(kind):
    tl = _kind(kind)
    lo, hi = tl.coverage
    lo, hi = max(lo, -20.0), min(hi, 10.0)
    if kind == "with prediction":
        hi = 15.0
    times = np.random.default_rng(1).uniform(lo, hi, 50)
    batch = tl.at(times)
    assert batch.shape == (50,)
    for i, t in enumerate(times):
        one = tl.at(t)
        assert one.shape == ()
        assert_ulps_close(one.params, batch.params[i], what=kind)
        assert_ulps_close(one.covariance, batch.covariance[i], what=kind)
        if batch.derivative is not None:
            assert_ulps_close(one.derivative, batch.derivative[i], what=kind)
    # and a 2-D array of times keeps its shape
    assert tl.at(times.reshape(5, 10)).shape == (5, 10)


def test_prediction_answers_ahead_and_says_so():
    tl = _kind("with prediction")
    last = tl.coverage[1]
    times = np.array([tl.coverage[0], last, last + 1e-3, 3.0])
    assert tl.predicted(times).tolist() == [False, False, True, True]
    conic = tl.prediction
    assert tl.at(3.0).allclose(conic.at(3.0).with_covariance(None), atol=1e-6)
    sv = gsv.StateVariable("orbit", gsv.Transform, prediction=conic)
    sv.update(-5.0, gsv.Transform.identity())
    g = gsv.BasisGSV("nav", gsv.Transform)
    g.add_edge("Mars", "sc", sv)
    d = g.derivation("Mars", "sc", t=np.array([-5.0, 100.0]))
    assert d.predicted.tolist() == [False, True]
    assert g.derivation("Mars", "sc", t=-5.0).predicted is False
    with pytest.raises(gsv.TimelineBackwardError):
        sv.at(-6.0)


def test_linear_interpolation_is_slerp_and_covariance_linear():
    r0, r1 = Rotation.from_euler("z", 10, degrees=True), Rotation.from_euler("xz", [40, 100],
                                                                              degrees=True)
    tl = SampledTimeline(gsv.Transform)
    tl.append(0.0, gsv.Transform.from_components([0, 0, 0], r0, np.eye(6) * 1.0))
    tl.append(4.0, gsv.Transform.from_components([4, 8, 0], r1, np.eye(6) * 3.0))
    v = tl.at(1.0)
    from scipy.spatial.transform import Slerp
    expected = Slerp([0, 4], Rotation.concatenate([r0, r1]))([1.0])
    assert np.allclose(v.rotation.as_matrix(), expected.as_matrix()[0], atol=1e-14)
    assert np.allclose(v.translation, [1, 2, 0])
    assert np.allclose(v.covariance, np.eye(6) * 1.5)
    # the interpolant's rate: constant velocity, constant angular velocity
    assert np.allclose(v.velocity, [1, 2, 0])
    rel = (r0.inv() * r1).as_rotvec()
    assert np.allclose(v.angular_velocity, r0.apply(rel) / 4.0)


@pytest.mark.parametrize("interpolation", ["linear", "hermite"])
def test_covariance_interpolation_pose_is_linear_in_the_pose_errors(interpolation):
    """covariance_interpolation='pose': linear in the position and attitude errors (each
    sample's (rho, phi) covariance moved to the interpolated pose's lever arm), where the
    convention's linear blend of (rho, phi) carries the samples' lever arms: 5 m fixes 2 km
    apart gave 18 m midway, 1 m orbit fixes 3700 km from Mars's centre 288 m. In a graph the
    compiled kernel answers the same (test_native_lane's odd seeds compare it with Python)."""
    r0, r1 = Rotation.from_euler("z", 10, degrees=True), Rotation.from_euler("xz", [40, 100],
                                                                              degrees=True)
    a = gsv.Transform.from_components([0, 0, 0], r0, np.eye(6) * 1.0, velocity=[1, 2, 0],
                                      angular_velocity=[0, 0, 0.1])
    b = gsv.Transform.from_components([4, 8, 0], r1, np.eye(6) * 3.0, velocity=[1, 2, 0],
                                      angular_velocity=[0, 0, 0.1])
    sv = gsv.StateVariable("p", gsv.Transform, interpolation=interpolation,
                           covariance_interpolation="pose")
    sv.update(0.0, a)
    sv.update(4.0, b)
    for v in (sv.at(1.0), sv.at(np.array([1.0]))[0]):
        np.testing.assert_allclose(v.position_covariance(), 0.75 * a.position_covariance()
                                   + 0.25 * b.position_covariance(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(v.attitude_covariance(), 0.75 * a.attitude_covariance()
                                   + 0.25 * b.attitude_covariance(), rtol=1e-12, atol=1e-12)
    far = gsv.StateVariable("far", gsv.Transform, covariance_interpolation="pose")
    far.update_many([0.0, 10.0], gsv.Transform.from_components(
        np.array([[-1000.0, 0, 0], [1000.0, 0, 0]]), position_std=5.0,
        attitude_std=np.radians(1.0)))
    np.testing.assert_allclose(far.at(5.0).position_std(), 5.0, rtol=1e-9)
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("A", "B", far)
    np.testing.assert_allclose(g.relationship("A", "B", 5.0).position_std(), 5.0, rtol=1e-9)
    linear = gsv.StateVariable("lin", gsv.Transform)
    linear.update_many([0.0, 10.0], far.timeline.at(np.array([0.0, 10.0])))
    assert float(linear.at(5.0).position_std()[1]) > 15.0  # the convention's blend
    with pytest.raises(gsv.InvalidArgumentError, match="covariance_interpolation must be"):
        gsv.StateVariable("x", gsv.Transform, covariance_interpolation="rho-phi")


def test_hold_interpolation_and_hold_extrapolation():
    tl = SampledTimeline(gsv.Offset, interpolation="hold", extrapolation="hold")
    tl.append(0.0, gsv.Offset(1.0))
    tl.append(2.0, gsv.Offset(5.0))
    assert np.allclose(tl.at([-1.0, 0.0, 1.9, 2.0, 7.0]).value, [1, 1, 1, 5, 5])
    assert np.all(tl.at([-1.0, 7.0]).derivative == 0)


def test_hermite_reproduces_a_cubic_exactly():
    f = np.poly1d([0.5, -1.0, 2.0, 3.0])
    df = f.deriv()
    tl = SampledTimeline(gsv.Offset, interpolation="hermite")
    for t in (0.0, 1.5, 4.0):
        tl.append(t, gsv.Offset(f(t), derivative=df(t)))
    q = np.linspace(0, 4, 17)
    v = tl.at(q)
    assert np.allclose(v.value, f(q), atol=1e-12)
    assert np.allclose(v.derivative[..., 0], df(q), atol=1e-12)


def test_replace_policy_window_and_many_samples():
    tl = SampledTimeline(gsv.Offset, on_duplicate="replace")
    for t in (0.0, 1.0, 3.0):
        tl.append(t, gsv.Offset(t))
    tl.append(1.0, gsv.Offset(10.0))  # replace
    tl.append(2.0, gsv.Offset(20.0))  # insert in order
    assert tl.times.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert np.allclose(tl.at([1.0, 2.0]).value, [10.0, 20.0])
    win = SampledTimeline(gsv.Offset, window=5.0)
    for k in range(100):
        win.append(float(k), gsv.Offset(float(k)))
    assert win.coverage == (94.0, 99.0)
    with pytest.raises(gsv.TimelineBackwardError):
        win.at(90.0)
    sv = gsv.StateVariable("clock", gsv.Offset)
    n = 1_000_000
    sv.update_many(np.arange(n, dtype=float), gsv.Offset(np.arange(n) * 2.0))
    assert len(sv) == n
    q = np.random.default_rng(0).uniform(0, n - 1, 100_000)
    assert np.allclose(sv.at(q).value, 2 * q)
    assert float(sv.latest().value) == 2 * (n - 1)


def test_chebyshev_against_numpy_and_type3():
    rng = np.random.default_rng(4)
    coef = rng.normal(size=(3, 6, 3))
    tl = ChebyshevTimeline(gsv.Transform, 100.0, 10.0, coef)
    t = np.array([100.0, 104.2, 115.0, 129.9, 130.0])
    v = tl.at(t)
    for k, tk in enumerate(t):
        r = min(int((tk - 100.0) // 10.0), 2)
        tau = (tk - (100.0 + 10.0 * r + 5.0)) / 5.0
        expect = [np.polynomial.chebyshev.chebval(tau, coef[r, :, j]) for j in range(3)]
        dexp = [np.polynomial.chebyshev.chebval(
            tau, np.polynomial.chebyshev.chebder(coef[r, :, j])) / 5.0 for j in range(3)]
        assert np.allclose(v.translation[k], expect, atol=1e-12)
        assert np.allclose(v.velocity[k], dexp, atol=1e-12)
    vcoef = rng.normal(size=(3, 4, 3))
    t3 = ChebyshevTimeline(gsv.Transform, 100.0, 10.0, coef, velocity_coefficients=vcoef)
    tau = (104.2 - 105.0) / 5.0
    assert np.allclose(t3.at(104.2).velocity,
                       [np.polynomial.chebyshev.chebval(tau, vcoef[0, :, j]) for j in range(3)])


def test_chebyshev_against_jplephem_de421():
    """Load the Earth-Moon barycenter relative to the Solar System barycenter from JPL's DE421
    (the de421 package, jplephem's format) record for record; compare with jplephem."""
    de421 = pytest.importorskip("de421")
    jplephem = pytest.importorskip("jplephem")
    eph = jplephem.Ephemeris(de421)
    coefficients = eph.load("earthmoon")  # (records, 3, n) km, records of equal length
    n_rec = coefficients.shape[0]
    span_days = eph.jomega - eph.jalpha
    init = (eph.jalpha - 2451545.0) * 86400.0
    intlen = span_days / n_rec * 86400.0
    coef = np.transpose(coefficients, (0, 2, 1))
    tl = ChebyshevTimeline(gsv.Transform, init, intlen, coef, position_scale=1000.0,
                           name="EMB wrt SSB (DE421)")
    et = np.linspace(-3e8, 6e8, 300)  # 1990 to 2019
    v = tl.at(et)
    pos, vel = eph.position_and_velocity("earthmoon", np.full(et.shape, 2451545.0), et / 86400.0)
    # jplephem forms its record offset in days from 1900 (~36 552 d), which resolves 6.3e-7 s:
    # 1.9 cm of the barycenter's 30 km/s. The bound is the reference's time resolution; against
    # numpy's chebval (test above) gsv agrees to 1e-12.
    assert np.max(np.abs(v.translation - pos.T * 1000.0)) < 0.05
    assert np.max(np.abs(v.velocity - vel.T * 1000.0 / 86400.0)) < 1e-8


def test_conic_against_spice():
    sp = pytest.importorskip("spiceypy")
    el = np.array([3.7e6, 0.2, 0.4, 1.1, 0.7, 0.3, 50.0, MU_MARS])
    tl = KeplerConic.from_elements(el)
    times = np.array([50.0, 500.0, 5000.0, -3000.0, 1e6])
    v = tl.at(times)
    for k, t in enumerate(times):
        s = sp.conics(el, t)
        assert np.allclose(v.translation[k], s[:3], atol=1e-5)
        assert np.allclose(v.velocity[k], s[3:], atol=1e-8)
    hyper = np.array([3.7e6, 1.8, 0.4, 1.1, 0.7, 0.3, 50.0, MU_MARS])
    s = sp.conics(hyper, 4000.0)
    assert np.allclose(KeplerConic.from_elements(hyper).at(4000.0).translation, s[:3], atol=1e-5)
    r0 = np.array([3.7e6, 0.0, 0.0])
    v0 = np.array([0.0, np.sqrt(2 * MU_MARS / 3.7e6), 0.0])  # parabola
    s = sp.prop2b(MU_MARS, np.r_[r0, v0], 2000.0)
    p = KeplerConic.from_state(r0, v0, 0.0, MU_MARS).at(2000.0)
    assert np.allclose(p.translation, s[:3], atol=1e-5)
    assert np.allclose(p.velocity, s[3:], atol=1e-8)
    with pytest.raises(gsv.InvalidValueError, match="parabolic"):
        KeplerConic.from_elements([3.7e6, 1.0, 0, 0, 0, 0, 0, MU_MARS])


def test_constant_rate_rotation():
    w = np.array([0.0, 0.0, 0.1])
    tl = ConstantRateRotation(Rotation.identity(), w, 0.0, translation=[1.0, 0.0, 0.0])
    v = tl.at(np.pi / 0.2)  # a quarter turn
    assert np.allclose(v.rotation.as_matrix(), Rotation.from_euler("z", 90, degrees=True)
                       .as_matrix(), atol=1e-12)
    assert np.allclose(v.angular_velocity, w) and np.allclose(v.velocity, 0)


def test_piecewise_gap_raises():
    tl = PiecewiseTimeline([
        ConstantTimeline(gsv.Offset(1.0), start=0.0, end=1.0, name="a"),
        ConstantTimeline(gsv.Offset(2.0), start=2.0, end=3.0, name="b"),
    ])
    assert np.allclose(tl.at([0.5, 2.5]).value, [1.0, 2.0])
    with pytest.raises(gsv.TimelineRangeError, match="gap between pieces 'a'"):
        tl.at(1.5)
    with pytest.raises(ValueError, match="overlap"):
        PiecewiseTimeline([ConstantTimeline(gsv.Offset(1.0), start=0.0, end=2.0),
                           ConstantTimeline(gsv.Offset(1.0), start=1.0, end=3.0)])


# ---------------------------------------------------------------------- roles


def test_basis_writer_token():
    sv = gsv.StateVariable("attitude", gsv.Transform)
    sv.update(0.0, gsv.Transform.identity())  # open until claimed
    w = sv.claim_writer("attitude estimator")
    w.update(1.0, gsv.Transform.identity())
    with pytest.raises(gsv.WriteAccessError, match="written only by estimator 'attitude est"):
        sv.update(2.0, gsv.Transform.identity())
    with pytest.raises(gsv.WriteAccessError, match="already has a writer"):
        sv.claim_writer("rogue")
    assert len(sv) == 2 and sv.writer == "attitude estimator"


def test_proxy_replication():
    basis = gsv.StateVariable("rover.location", gsv.Transform)
    rng = np.random.default_rng(2)
    for k in range(5):
        basis.update(float(k), gsv.Transform.from_components(rng.normal(size=3),
                                                             covariance=np.eye(6) * 0.1))
    proxy = ProxyStateVariable("rover.location", gsv.Transform, source="rover")
    with pytest.raises(gsv.WriteAccessError, match="read-only copy"):
        proxy.update(9.0, gsv.Transform.identity())
    first = basis.replication_batch(0)
    assert proxy.receive(first) == 5
    for k in range(5, 8):
        basis.update(float(k), gsv.Transform.from_components(rng.normal(size=3)))
    late = basis.replication_batch(7)  # made for a proxy that already had 7
    with pytest.raises(gsv.InvalidTimeError, match="replication gap"):
        proxy.receive(late)
    assert proxy.receive(basis.replication_batch(proxy.received)) == 3
    assert proxy.receive(basis.replication_batch(0)) == 0  # already applied
    q = np.linspace(0, 7, 29)
    assert proxy.at(q).allclose(basis.at(q), atol=0)


def test_derived_state_variable_and_cycles():
    dry = gsv.StateVariable("dry com", gsv.Offset)
    dry.update(0.0, gsv.Offset(1.20))
    dry.update(100.0, gsv.Offset(1.20))
    prop = gsv.StateVariable("propellant mass", gsv.Offset)
    prop.update(0.0, gsv.Offset(300.0))
    prop.update(100.0, gsv.Offset(100.0))

    def com(t, d, p):  # centre-of-mass offset: dry part shifted by the propellant's lever arm
        m_dry = 500.0
        return gsv.Offset.core.new((d.params * m_dry + p.params * 0.8) / (m_dry + p.params), None)

    c = DerivedStateVariable("com offset", gsv.Offset, [dry, prop], com)
    assert float(c.at(0.0).value) == pytest.approx((1.2 * 500 + 300 * 0.8) / 800)
    v0 = c.version
    prop.update(200.0, gsv.Offset(50.0))
    assert c.version > v0
    with pytest.raises(gsv.WriteAccessError):
        c.update(1.0, gsv.Offset(1.0))
    c2 = DerivedStateVariable("c2", gsv.Offset, [c], lambda t, x: x)
    with pytest.raises(gsv.TopologyError, match="cycle"):
        c.set_inputs([dry, c2])
    assert c.inputs == (dry, prop)


def test_bad_time_inputs():
    sv = gsv.StateVariable("x", gsv.Transform)
    with pytest.raises(gsv.InvalidTimeError, match="finite"):
        sv.update(float("nan"), gsv.Transform.identity())
    with pytest.raises(gsv.InvalidTimeError, match="string"):
        sv.update("2026-01-01", gsv.Transform.identity())
    sv.update(1.0, gsv.Transform.identity())
    with pytest.raises(gsv.InvalidTimeError, match="strictly increasing"):
        sv.update(0.5, gsv.Transform.identity())
    with pytest.raises(gsv.InvalidTimeError, match="strictly increasing"):
        sv.update(1.0, gsv.Transform.identity())
    with pytest.raises(gsv.InvalidRelationshipError, match="holds Transform values; got Link"):
        sv.update(2.0, gsv.Link(1.0))
    sv.update(2.0, gsv.Transform.identity())
    with pytest.raises(gsv.TimelineBackwardError,
                       match=r"StateVariable 'x': t=0\.0 is before its coverage \[1\.0, 2\.0\]"):
        sv.at(0.0)
    with pytest.raises(gsv.TimelineForwardError, match=r"t=3\.5 is after its coverage"):
        sv.at(3.5)
    with pytest.raises(gsv.InvalidTimeError):
        sv.at([1.5, np.nan])
    h = SampledTimeline(gsv.Transform, interpolation="hermite")
    with pytest.raises(gsv.InvalidRelationshipError, match="needs each sample's rate"):
        h.append(0.0, gsv.Transform.identity())
    assert len(sv) == 2


def test_edges_accept_timelines_and_see_updates():
    g = gsv.BasisGSV("g", gsv.Offset)
    sv = gsv.StateVariable("v", gsv.Offset)
    sv.update(0.0, gsv.Offset(1.0))
    sv.update(1.0, gsv.Offset(2.0))
    g.add_edge("A", "B", sv)
    g.add_edge("B", "C", PolynomialTimeline(gsv.Offset, [0.0, 1.0], 0.0))
    assert float(g.relationship("A", "C", t=0.5).value) == pytest.approx(2.0)
    sv.update(2.0, gsv.Offset(3.0))
    assert float(g.relationship("A", "C", t=2.0).value) == pytest.approx(5.0)
    with pytest.raises(gsv.InvalidRelationshipError, match="timeline"):
        g.add_edge("C", "D", PolynomialTimeline(gsv.Transform, [[0, 0, 0]], 0.0))


def test_path_of_interpolated_edges_batch_equals_scalar():
    """At one time a derivation interpolates all its linear edges in one vectorized call; the
    result equals the batch-of-times evaluation to a few ulps."""
    data = json.loads((FIXTURES / "tf2_chain10.json").read_text())
    g = chain_from_reference(data)
    times = np.array([q["ns"] for q in data["lookups"]])[:200] * 1e-9
    d = g.derivation("f0", "f10", t=float(times[0]))
    batch = d.evaluate(times)
    for i, t in enumerate(times):
        one = d.evaluate(float(t))
        assert_ulps_close(one.params, batch.params[i])
        assert_ulps_close(one.derivative, batch.derivative[i])


# ---------------------------------------------------------------------- time inputs


@pytest.mark.parametrize("kind", list(KIND_MAKERS))
@pytest.mark.parametrize("t,error,match", [
    (True, gsv.ArgumentTypeError, "bool"),
    (np.array([1.0, 0.0]) > 0.5, gsv.ArgumentTypeError, "bool"),
    (np.datetime64("2026-01-01T00:00:00"), gsv.ArgumentTypeError, "gsv.time"),
    (np.array(["2026-01-01"], dtype="datetime64[D]"), gsv.ArgumentTypeError, "gsv.time"),
    (np.timedelta64(5, "s"), gsv.ArgumentTypeError, "datetime"),
    (1.0 + 2.0j, gsv.ArgumentTypeError, "complex"),
    (np.array([1.0, None], dtype=object), gsv.ArgumentTypeError, "not numbers"),
    (None, gsv.ArgumentTypeError, "NoneType"),
    ("12.5", gsv.InvalidTimeError, "string"),
    (np.array(["1.0"]), gsv.ArgumentTypeError, "not numbers"),
    (np.array([1.0, np.inf]), gsv.InvalidTimeError, "finite"),
])
def test_times_of_the_wrong_kind_are_refused(kind, t, error, match):
    tl = _kind(kind)
    with pytest.raises(error, match=match):
        tl.at(t)


@pytest.mark.parametrize("kind", list(KIND_MAKERS))
@pytest.mark.parametrize("shape", [(0,), (0, 3)])
def test_no_times_give_an_empty_batch(kind, shape):
    tl = _kind(kind)
    v = tl.at(np.zeros(shape))
    assert isinstance(v, tl.relation_type) and v.shape == shape
    assert v.covariance.shape == shape + (v.dof, v.dof)
    assert tl.predicted(np.zeros(shape)).shape == shape
    assert tl.at([]).shape == (0,)


RANGE_KIND_MAKERS = {
    **KIND_MAKERS, "matrix": lambda: MatrixTimeline([0.0, 1.0, 3.0], np.zeros((3, 2, 2)))
}


def _range_kinds():
    return {name: make() for name, make in RANGE_KIND_MAKERS.items()}


def _range_sides():
    """(kind, side) for every end of a coverage where a kind raises (finite, no prediction)."""
    out = []
    for kind, tl in _range_kinds().items():
        lo, hi = tl.coverage
        if np.isfinite(lo):
            out.append((kind, "before"))
        if np.isfinite(hi) and kind != "with prediction":
            out.append((kind, "after"))
    return out


@pytest.mark.parametrize("kind,side", _range_sides())
@pytest.mark.parametrize("shape", [(), (1,), (3, 2)])
def test_range_errors_name_the_timeline_its_coverage_and_the_times_outside(kind, side, shape):
    """Every kind builds its coverage errors alike (one builder): the type by side, the
    message with the interval and the distance, and the attributes."""
    tl = RANGE_KIND_MAKERS[kind]()
    lo, hi = tl.coverage
    edge = lo if side == "before" else hi
    step = -1.0 if side == "before" else 1.0
    size = int(np.prod(shape))
    t = np.full(size, edge)  # the edge itself answers...
    t[::2] = edge + step * (1.0 + np.arange(len(t[::2])))  # ...these are outside
    t = t.reshape(shape)
    error = gsv.TimelineBackwardError if side == "before" else gsv.TimelineForwardError
    with pytest.raises(error) as info:
        tl.at(t)
    err = info.value
    outside = np.ravel(t)[::2]
    assert np.array_equal(np.ravel(err.times), outside) and not err.times.flags.writeable
    assert err.coverage == (lo, hi) and err.timeline in str(err)
    where = "before" if side == "before" else "after"
    assert f"t={float(outside[0])!r}" in str(err) and f"is {where} its coverage" in str(err)
    assert f"(by {float(np.max(np.abs(outside - edge))):.6g} s)" in str(err)


def test_numpy_numbers_are_times_and_an_empty_state_variable_answers_no_times():
    sv = gsv.StateVariable("x", gsv.Offset)
    assert sv.at(np.array([])).shape == (0,)
    sv.update(np.float32(1.0), gsv.Offset(1.0))
    sv.update(np.int64(2), gsv.Offset(2.0))
    assert float(sv.at(np.float64(1.5)).value) == 1.5


# ---------------------------------------------------------------------- conic uncertainty


def _fd_stm(r0, v0, dt):
    from gsv.timelines._kepler import propagate
    x0 = np.concatenate([r0, v0])
    out = np.zeros(dt.shape + (6, 6))
    for j in range(6):
        h = 1e-2 if j < 3 else 1e-5
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        sp = np.concatenate(propagate(xp[:3], xp[3:], MU_MARS, dt), axis=-1)
        sm = np.concatenate(propagate(xm[:3], xm[3:], MU_MARS, dt), axis=-1)
        out[..., :, j] = (sp - sm) / (2 * h)
    return out


CONICS = {
    "ellipse": ([3.6e6, 1e5, 0.0], [100.0, 3300.0, 500.0]),
    "hyperbola": ([3.6e6, 1e5, 0.0], [100.0, 6000.0, 500.0]),
    "parabola": ([3.6e6, 0.0, 0.0], [0.0, float(np.sqrt(2 * MU_MARS / 3.6e6)), 0.0]),
}


@pytest.mark.parametrize("conic", list(CONICS))
def test_state_transition_matrix_against_finite_differences(conic):
    from gsv.timelines._kepler import state_transition
    r0, v0 = (np.array(x) for x in CONICS[conic])
    dt = np.array([[1e-20, 100.0, 5000.0], [-3000.0, 2e4, 1e5]])  # batch shape (2, 3)
    phi = state_transition(r0, v0, MU_MARS, dt)
    assert phi.shape == (2, 3, 6, 6)
    fd = _fd_stm(r0, v0, dt)
    scale = np.max(np.abs(fd), axis=(-2, -1), keepdims=True)
    assert np.max(np.abs(phi - fd) / scale) < 1e-6
    assert np.allclose(phi[0, 0], np.eye(6) + np.diag(np.full(3, 1e-20), 3), atol=1e-15)


def _elliptic_states(r0, v0, mu, dt):
    """Two-body states (n, len(dt), 6) after ``dt`` from n bound initial states (n, 3): Kepler's
    equation in the eccentric-anomaly change ΔE by Newton's method (a bounded loop), then the
    f and g functions (Vallado, Algorithm 8 in ΔE form)."""
    rn = np.linalg.norm(r0, axis=-1)[:, None]
    a = 1.0 / (2.0 / rn - np.sum(v0 * v0, axis=-1)[:, None] / mu)
    assert np.all(a > 0), "bound orbits only"
    mean_motion = np.sqrt(mu / a**3)
    sig = np.sum(r0 * v0, axis=-1)[:, None] / np.sqrt(mu * a)  # σ0 / sqrt(a)
    ecc_c = 1.0 - rn / a
    m = mean_motion * dt[None, :]
    de = m.copy()
    for _ in range(50):
        f = de + sig * (1 - np.cos(de)) - ecc_c * np.sin(de) - m
        step = f / (1 + sig * np.sin(de) - ecc_c * np.cos(de))
        de = de - step
        if np.max(np.abs(step)) < 1e-14:
            break
    r = a + (rn - a) * np.cos(de) + sig * a * np.sin(de)
    f = 1 - a / rn * (1 - np.cos(de))
    g = dt[None, :] - (de - np.sin(de)) / mean_motion
    fdot = -np.sqrt(mu * a) / (r * rn) * np.sin(de)
    gdot = 1 - a / r * (1 - np.cos(de))
    pos = f[..., None] * r0[:, None, :] + g[..., None] * v0[:, None, :]
    vel = fdot[..., None] * r0[:, None, :] + gdot[..., None] * v0[:, None, :]
    return np.concatenate([pos, vel], axis=-1)


def test_conic_state_covariance_against_monte_carlo():
    r0, v0 = (np.array(x) for x in CONICS["ellipse"])
    rng = np.random.default_rng(11)
    a = rng.normal(size=(6, 6)) * np.r_[np.full(3, 30.0), np.full(3, 0.05)][:, None]
    sigma0 = a @ a.T
    conic = KeplerConic(r0, v0, 100.0, MU_MARS, state_covariance=sigma0)
    times = np.array([100.0, 1500.0, 6000.0])
    value = conic.at(times)
    full = conic.state_covariance_at(times)
    # Monte Carlo: propagate sampled initial states (linear regime: small errors) with a
    # vectorized Kepler solver of the test's own, checked against gsv's propagate on a few
    from gsv.timelines._kepler import propagate
    n = 4000
    x = rng.multivariate_normal(np.r_[r0, v0], sigma0, size=n)
    states = _elliptic_states(x[:, :3], x[:, 3:], MU_MARS, times - 100.0)  # (n, 3, 6)
    for xi, st in zip(x[:5], states[:5], strict=True):
        one = np.concatenate(propagate(xi[:3], xi[3:], MU_MARS, times - 100.0), -1)
        assert np.allclose(st, one, rtol=1e-9, atol=1e-6)
    mc = np.einsum("nti,ntj->tij", states - states.mean(0), states - states.mean(0)) / (n - 1)
    for k in range(3):
        sd = np.sqrt(np.diag(full[k]))
        corr_err = np.abs(mc[k] - full[k]) / np.outer(sd, sd)
        assert np.max(corr_err) < 0.1  # ~5 sigma of a 4000-sample estimate
    assert np.allclose(value.covariance[..., :3, :3], full[..., :3, :3])
    assert np.all(value.covariance[..., 3:, :] == 0) and np.all(value.covariance[..., :, 3:] == 0)
    assert np.allclose(full[0], sigma0)
    assert np.allclose(value.position_covariance() if hasattr(value, "position_covariance")
                       else value.covariance[..., :3, :3], full[..., :3, :3])


def test_conic_covariance_that_cannot_be_meant_is_refused():
    r0, v0 = CONICS["ellipse"]
    od = np.diag([1e6, 1e6, 1e6, 1e-2, 1e-2, 1e-2])  # position/velocity, misread as (rho, phi)
    with pytest.raises(gsv.CovarianceError, match="state_covariance="):
        KeplerConic(r0, v0, 0.0, MU_MARS, covariance=od)
    with pytest.raises(gsv.InvalidArgumentError, match="not both"):
        KeplerConic(r0, v0, 0.0, MU_MARS, covariance=np.zeros((6, 6)), state_covariance=od)
    rho = np.diag([1e6, 1e6, 1e6, 0.0, 0.0, 0.0])
    c = KeplerConic(r0, v0, 0.0, MU_MARS, covariance=rho)  # constant, as documented
    assert np.array_equal(c.at(0.0).covariance, c.at(5e4).covariance)


@pytest.mark.parametrize("conic", list(CONICS))
@pytest.mark.parametrize("dt", [1e-20, 1e-12, -1e-15, 1e-9, -1e-6])
def test_conic_next_to_its_epoch(conic, dt):
    r0, v0 = (np.array(x) for x in CONICS[conic])
    epoch = 250.0 if conic != "parabola" else 0.0
    tl = KeplerConic(r0, v0, epoch, MU_MARS)
    v = tl.at(epoch + dt)
    t_eff = (epoch + dt) - epoch  # what the time resolves to next to the epoch
    acc = MU_MARS / np.linalg.norm(r0) ** 2
    assert np.all(np.isfinite(v.translation))
    assert np.max(np.abs(v.translation - (r0 + v0 * t_eff))) <= 1e-9 + acc * t_eff**2
    assert np.max(np.abs(v.velocity - v0)) <= 1e-12 + 2 * acc * abs(t_eff)


# ---------------------------------------------------------------------- scale


def test_a_window_keeps_memory_flat_and_drops_in_order():
    sv = gsv.StateVariable("w", gsv.Offset, window=10.0)
    values = gsv.Offset(np.arange(5000) * 0.1, 0.01)  # built once: values[k] is Offset(k * 0.1)
    caps = []
    for k in range(5000):
        sv.update(k * 0.1, values[k])
        caps.append(sv.timeline._buffer.snapshot.arrays.capacity)
    assert len(sv) == 101 and sv.coverage == pytest.approx((489.9, 499.9))
    assert max(caps[1000:]) <= 2 * 101 + 16  # arrays do not grow with the history
    q = np.linspace(*sv.coverage, 41)
    assert np.allclose(sv.at(q).value, q)


def test_update_many_takes_no_spare_capacity():
    sv = gsv.StateVariable("m", gsv.Transform)
    n = 1000
    sv.update_many(np.arange(float(n)), gsv.Transform.from_components(
        np.zeros((n, 3)), covariance=np.broadcast_to(np.eye(6), (n, 6, 6))))
    store = sv.timeline._buffer.snapshot.arrays
    assert store.capacity == n
    per_sample = (store.times.nbytes + store.params.nbytes + store.cov.nbytes
                  + store.seqs.nbytes) / n
    assert per_sample == 432  # what docs/timelines.md says


def test_a_query_computes_interpolation_data_only_for_its_intervals(monkeypatch):
    sv = gsv.StateVariable("big", gsv.Transform)
    n = 50_000
    t = np.arange(float(n))
    sv.update_many(t, gsv.Transform.from_components(
        np.zeros((n, 3)), Rotation.from_rotvec(np.outer(t * 1e-3, [0, 0, 1]))))
    seen = []
    original = gsv.Transform.core.interval_data.__func__

    def counting(cls, a, b):
        seen.append(a.shape[:-2])
        return original(cls, a, b)

    monkeypatch.setattr(type(gsv.Transform.core), "interval_data", classmethod(counting))
    v = sv.at(1234.5)
    assert seen == [(1024,)]  # one page of intervals, not 50 000
    assert np.isclose(v.rotation.as_rotvec()[2], 1.2345)
    sv.at(1234.25)
    sv.at(1100.5)  # same page
    assert len(seen) == 1  # cached
    sv.at(np.array([10.5, 10.75, 20.5, 1300.5, 3000.5, 3000.75]))
    assert seen[1:] == [(3,)]  # intervals 10, 20 and 3000 once each; 1300 was cached


def test_chebyshev_position_scale_must_be_finite():
    with pytest.raises(gsv.InvalidArgumentError, match="finite"):
        ChebyshevTimeline(gsv.Transform, 0.0, 1.0, np.zeros((1, 2, 3)), position_scale=np.nan)
    ok = ChebyshevTimeline(gsv.Transform, 0.0, 1.0, np.ones((1, 1, 3)), position_scale=1e3)
    assert np.allclose(ok.at(0.5).translation, 1e3)


# ---------------------------------------------------------------------- internal protocol

SRC = Path(gsv.__file__).resolve().parent
#: the relationship values' own internals: the relations layer's protocol, not this one
VALUE_INTERNALS = {"_params", "_cov", "_rate", "_known", "_new", "_has_rate"}


def _protocol_members() -> set[str]:
    tree = ast.parse((SRC / "timelines" / "_protocol.py").read_text())
    return {
        f.name
        for c in tree.body if isinstance(c, ast.ClassDef)
        for f in c.body if isinstance(f, ast.FunctionDef)
    }


@functools.cache
def _nodes(path: Path) -> tuple[ast.AST, ...]:
    """Every node of ``path``'s syntax tree (parsed and walked once: two scans use them)."""
    return tuple(ast.walk(ast.parse(path.read_text())))


def _foreign_underscore_uses(path: Path) -> list[tuple[int, str]]:
    """``x._name`` where ``x`` is not ``self``/``cls``: a use of another object's private."""
    out = []
    for node in _nodes(path):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
            out.append((node.lineno, node.attr))
    return out


def _private_members(paths: list[Path]) -> set[str]:
    """Underscore methods and ``self._x`` attributes defined by the classes in ``paths``."""
    names = set()
    for path in paths:
        for node in _nodes(path):
            if isinstance(node, ast.ClassDef):
                names.update(f.name for f in node.body
                             if isinstance(f, ast.FunctionDef) and f.name.startswith("_"))
            elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                  and node.value.id == "self" and node.attr.startswith("_")
                  and isinstance(node.ctx, ast.Store)):
                names.add(node.attr)
    return {n for n in names if not n.startswith("__")}


def test_classes_reach_each_other_only_through_the_internal_protocol():
    """Inside timelines every use of another object's underscore member is a member of the
    internal protocol (gsv.timelines._protocol) or a relationship value's internal; outside,
    no module uses a private member only timelines classes define, except the protocol's."""
    allowed = _protocol_members()
    assert {"_query", "_linear_parts", "_append", "_extend", "_merge", "_adopt",
            "_write"} <= allowed
    inside = [
        f"{p.name}:{line}: ._{name[1:]}"
        for p in sorted((SRC / "timelines").glob("*.py"))
        for line, name in _foreign_underscore_uses(p)
        if name not in allowed | VALUE_INTERNALS
    ]
    assert inside == []
    here = sorted((SRC / "timelines").glob("*.py"))
    defined_here = _private_members(here)
    # Only files that spell one of those names as a whole identifier can define or use it (the
    # syntax tree's names are the source's identifiers): 14 of 56 files today, the others need
    # no parsing.
    spelled = re.compile(r"(?<!\w)(?:" + "|".join(sorted(defined_here, key=len, reverse=True))
                         + r")(?!\w)")
    elsewhere = sorted(p for p in SRC.rglob("*.py")
                       if "timelines" not in p.parts and spelled.search(p.read_text()))
    only_here = defined_here - _private_members(elsewhere) - VALUE_INTERNALS
    assert {"_snap", "_buffer", "_sampled", "_owner"} & only_here  # the check can fail
    outside = [
        f"{p.relative_to(SRC)}:{line}: .{name}"
        for p in elsewhere
        for line, name in _foreign_underscore_uses(p)
        if name in only_here - allowed
    ]
    assert outside == []


def test_a_piecewise_timeline_reads_its_pieces_coverage_live():
    """A sampled piece that grows answers its new times through the piecewise timeline (its
    coverage was fixed when the piecewise was made: false gap errors); a piece grown into the
    next one's window answers until the next one starts."""
    T0 = gsv.Transform.identity()
    live = gsv.SampledTimeline(gsv.Transform, name="live")
    live.append(0.0, T0)
    live.append(5.0, T0)
    later = gsv.ConstantTimeline(gsv.Transform.from_components([1.0, 0, 0]), start=10.0,
                                 end=20.0, name="later")
    pw = gsv.PiecewiseTimeline([live, later])
    with pytest.raises(gsv.TimelineRangeError, match="gap"):
        pw.at(7.0)
    live.append(8.0, gsv.Transform.from_components([8.0, 0, 0]))
    assert pw.covers(7.0) and pw.coverage == (0.0, 20.0)
    assert pw.at(7.0).translation[0] == pytest.approx(live.at(7.0).translation[0])
    live.append(12.0, T0)
    assert pw.at(11.0).translation[0] == 1.0  # the later piece, from its start


def test_one_sample_keeps_its_rate_in_every_mode():
    """A history of one sample answers at that time with the sample's rate (it answered a zero
    rate, in the kernel too), as a second sample then does."""
    for mode in ("linear", "hold", "hermite"):
        sv = gsv.StateVariable("s", gsv.Offset, interpolation=mode)
        sv.update(1.0, gsv.Offset(2.0, derivative=0.5))
        assert float(np.asarray(sv.at(1.0).derivative).ravel()[0]) == 0.5, mode
    g = gsv.BasisGSV("g", gsv.Transform)
    sv = gsv.StateVariable("t", gsv.Transform)
    sv.update(1.0, gsv.Transform.from_components([1, 2, 3], velocity=[0.5, 0, 0]))
    g.add_edge("A", "B", sv)
    np.testing.assert_allclose(g.relationship("A", "B", 1.0).velocity, [0.5, 0, 0])


def test_update_many_in_replace_mode_replaces_as_updates_do():
    """on_duplicate='replace': update_many merges as one update per sample would (it refused
    times at or before the latest); without it the message names the latest sample only when
    there is one."""
    a = gsv.StateVariable("a", gsv.Offset, on_duplicate="replace")
    b = gsv.StateVariable("b", gsv.Offset, on_duplicate="replace")
    for sv in (a, b):
        sv.update_many(np.arange(5.0), gsv.Offset(np.arange(5.0)))
    a.update_many(np.array([3.0, 1.0, 6.0]), gsv.Offset(np.array([30.0, 10.0, 60.0])))
    for t, v in ((3.0, 30.0), (1.0, 10.0), (6.0, 60.0)):
        b.update(t, gsv.Offset(v))
    np.testing.assert_array_equal(a.timeline.times, b.timeline.times)
    np.testing.assert_array_equal(a.at(a.timeline.times).value, b.at(b.timeline.times).value)
    strict = gsv.StateVariable("c", gsv.Offset)
    with pytest.raises(gsv.InvalidTimeError) as err:
        strict.update_many([2.0, 1.0], gsv.Offset(np.array([1.0, 2.0])))
    assert "-inf" not in str(err.value) and "increase strictly" in str(err.value)


def test_a_time_between_the_last_sample_and_a_later_prediction_is_a_gap():
    """After the last sample, before the prediction starts: the state variable's gap error
    (it was the prediction's "before its coverage", a TimelineBackwardError for a time after
    all the data); past the prediction's end, its forward error."""
    pred = gsv.PolynomialTimeline(gsv.Offset, [4.0, 1.0], 3.0, start=5.0, end=10.0,
                                  name="pred2")
    p = gsv.StateVariable("p2", gsv.Offset, prediction=pred)
    p.update_many(np.array([0.0, 1.0, 3.0]), gsv.Offset(np.array([1.0, 2.0, 4.0])))
    with pytest.raises(gsv.TimelineRangeError, match="'p2'.* gap between its last sample") as e:
        p.at(np.array([2.0, 4.0]))
    assert not isinstance(e.value, gsv.TimelineBackwardError | gsv.TimelineForwardError)
    with pytest.raises(gsv.TimelineForwardError, match="'p2'"):
        p.at(12.0)
    assert p.at(6.0).value == 7.0 and not p.covers(4.0) and p.covers(6.0)


@pytest.mark.parametrize("kernel", [True, False], ids=["kernel", "python"])
@pytest.mark.parametrize("rate", [1.0, 3.0, 3.2, 5.0, 6.0])
def test_hermite_turns_the_way_its_rates_say_beyond_half_a_turn(kernel, rate):
    """A constant spin sampled once a second with its rate: Hermite interpolation is exact
    (the rotation vector is linear in time), also where an interval holds more than π (it
    took the short way against both samples' rates: at 3.2 rad/s, -1.54 rad and -6.2 rad/s at
    the midpoint), in the compiled kernel and in Python."""
    if kernel and not gsv.native_available():
        pytest.skip("the compiled kernel is not built")
    old = gsv.use_native(kernel)
    try:
        sv = gsv.StateVariable("spin", gsv.Transform, interpolation="hermite")
        for t in (0.0, 1.0, 2.0):
            sv.update(t, gsv.Transform.from_components(
                [0.0, 0.0, 0.0], Rotation.from_rotvec([0.0, 0.0, rate * t]),
                angular_velocity=[0.0, 0.0, rate]))
        g = gsv.BasisGSV("g", gsv.Transform)
        g.add_edge("a", "b", sv)
        tt = np.array([0.25, 0.5, 0.9, 1.5])
        for v in (sv.at(tt), g.relationship("a", "b", tt), g.relationship("a", "b", 0.5)):
            want = Rotation.from_rotvec(np.outer(np.atleast_1d(
                0.5 if v.shape == () else tt) * rate, [0.0, 0.0, 1.0])).as_matrix()
            np.testing.assert_allclose(v.rotation.as_matrix().reshape(-1, 3, 3), want,
                                       atol=1e-12)
            np.testing.assert_allclose(np.reshape(v.angular_velocity, (-1, 3)),
                                       [[0.0, 0.0, rate]] * len(want), atol=1e-9)
    finally:
        gsv.use_native(old)


@given(hst.lists(hst.integers(0, 40), unique=True, max_size=30),
       hst.lists(hst.integers(0, 40), unique=True, min_size=1, max_size=8))
def test_a_sorted_batch_merges_as_sorting_would(history, batch):
    """A strictly increasing batch merges into the history by binary search: the same
    samples in the same order as sorting everything (by time, the history first, the last of
    equal times kept)."""
    from gsv.timelines._buffer import _merged_order

    h, t = np.sort(np.array(history, float)), np.sort(np.array(batch, float))
    all_t = np.concatenate([h, t])
    order = np.lexsort((np.arange(len(all_t)), all_t))
    st_ = all_t[order]
    keep = np.ones(len(st_), dtype=bool)
    keep[:-1] = st_[1:] != st_[:-1]
    assert _merged_order(h, t).tolist() == order[keep].tolist()
