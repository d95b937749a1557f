"""Time-varying queries: rates through chains, arbitration at a time, latest data, time travel."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_ulps_close, se3_exp, se3_inv, se3_log, sobol_mvn
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import gsv
from gsv.timelines import (
    ChebyshevTimeline,
    ConstantRateRotation,
    KeplerConic,
    SampledTimeline,
)

MU_MARS = 4.282837e13


def mixed_chain(flip):
    """Mars inertial → (conic) spacecraft → (Chebyshev) platform → (sampled, Hermite) gimbal →
    (constant-rate) instrument, plus a Mars-fixed frame by constant-rate rotation; ``flip`` says
    which edges are stored backwards (walked inverted)."""
    rng = np.random.default_rng(5)
    conic = KeplerConic([3.9e6, 2e5, -1e5], [150.0, 3200.0, 400.0], 0.0, MU_MARS)
    cheb = ChebyshevTimeline(gsv.Transform, -100.0, 50.0, rng.normal(size=(8, 6, 3)) * 2.0,
                             rotation=Rotation.from_euler("y", 15, degrees=True))
    samp = SampledTimeline(gsv.Transform, interpolation="hermite")
    for k, t in enumerate(np.linspace(-100.0, 300.0, 9)):
        samp.append(t, gsv.Transform.from_components(
            rng.normal(size=3), Rotation.from_rotvec([0.1 * k, 0.05, -0.02 * k]),
            velocity=rng.normal(size=3) * 0.1, angular_velocity=rng.normal(size=3) * 0.01))
    lin = SampledTimeline(gsv.Transform)
    for k, t in enumerate(np.linspace(-100.0, 300.0, 7)):
        lin.append(t, gsv.Transform.from_components(rng.normal(size=3) * 0.1,
                                                    Rotation.from_rotvec([0.0, 0.03 * k, 0.0])))
    spin = ConstantRateRotation(Rotation.random(rng=rng), [0.01, -0.02, 0.05], 0.0,
                                translation=[0.3, 0.1, 0.0])
    mars_fixed = ConstantRateRotation(Rotation.identity(), [0.0, 0.0, 7.088e-5], 0.0)
    g = gsv.BasisGSV("mixed", gsv.Transform)
    chain = [("MCI", "sc", conic), ("sc", "platform", cheb), ("platform", "gimbal", samp),
             ("gimbal", "arm", lin), ("arm", "instrument", spin), ("MCMF", "MCI", mars_fixed)]
    for (a, b, tl), f in zip(chain, flip, strict=True):
        if f:
            # store the inverse relationship as a derived state variable: R_b_a = R_a_b⁻¹
            src = gsv.DerivedStateVariable(
                f"{b}->{a}", gsv.Transform,
                [gsv.StateVariable(f"{a}->{b}", gsv.Transform, timeline=tl)],
                lambda t, x: x.inv())
            g.add_edge(b, a, src)
        else:
            g.add_edge(a, b, tl)
    g.add_edge("instrument", "boresight", gsv.Transform.from_components([0, 0, 0.2]))
    return g


def fd_rate(d, t, h, v):
    """Left tangent rate of the derivation's value ``v`` at ``t`` by central differences, and the
    velocity by differences of the translation; ``t ± h`` in one batch evaluation."""
    T0 = v.with_covariance(None).with_derivative(None)
    pm = d.evaluate(np.array([t + h, t - h])).with_covariance(None).with_derivative(None)
    rel = (pm @ T0.inv()).log()
    return (rel[0] - rel[1]) / (2 * h), (pm.translation[0] - pm.translation[1]) / (2 * h)


#: mixed_chain graphs by flip pattern, built once each: the test below only reads them, and its
#: 40 examples repeat 11 of their flip patterns
_CHAINS: dict[tuple[bool, ...], gsv.BasisGSV] = {}


@given(flip=st.lists(st.booleans(), min_size=6, max_size=6),
       t=st.floats(-90.0, 290.0))
def test_rates_of_derived_transforms_match_finite_differences(flip, t):
    key = tuple(flip)
    if key not in _CHAINS:
        _CHAINS[key] = mixed_chain(flip)
    g = _CHAINS[key]
    d = g.derivation("MCMF", "boresight", t=t)
    assert len(d) == 7
    knots = np.r_[np.linspace(-100.0, 300.0, 9), np.linspace(-100.0, 300.0, 7),
                  -100.0 + 50.0 * np.arange(9)]
    h = 1e-3
    if np.min(np.abs(knots - t)) < 2 * h:  # the sampled interpolants' rates jump at knots
        t = t + 5 * h
    v = d.evaluate(t)
    rate = v.derivative
    fd, dp = fd_rate(d, t, h, v)
    assert np.linalg.norm(rate - fd) / np.linalg.norm(rate) < 1e-6
    assert np.linalg.norm(rate[3:] - fd[3:]) / np.linalg.norm(rate[3:]) < 1e-6
    # velocity and angular velocity of the boresight relative to Mars-fixed, by differences of
    # the composed pose itself
    assert np.linalg.norm(v.velocity - dp) / np.linalg.norm(dp) < 1e-6


def test_batch_rates_equal_scalar_rates():
    g = mixed_chain([False, True, False, True, False, True])
    d = g.derivation("MCMF", "boresight", t=0.0)
    times = np.linspace(-50, 250, 11)
    batch = d.evaluate(times)
    for i, t in enumerate(times):
        one = d.evaluate(t)
        assert_ulps_close(one.params, batch.params[i])
        assert np.allclose(one.derivative, batch.derivative[i], rtol=0, atol=1e-12)


def test_offset_rates_compose():
    g = gsv.BasisGSV("clocks", gsv.Offset)
    a = gsv.PolynomialTimeline(gsv.Offset, [1e-3, 2e-6], 0.0)
    b = gsv.PolynomialTimeline(gsv.Offset, [5e-4, -1e-6, 1e-9], 0.0)
    g.add_edge("UTC", "spacecraft clock", a)
    g.add_edge("ground clock", "spacecraft clock", b)
    v = g.relationship("UTC", "ground clock", t=100.0)
    assert float(v.value) == pytest.approx((1e-3 + 2e-4) - (5e-4 - 1e-4 + 1e-5))
    assert float(v.derivative[..., 0]) == pytest.approx(2e-6 - (-1e-6 + 2e-7))


def approach():
    """An end effector approaching a rock: the arm chain always, the proximity sensor only in
    the last 10 s, where it is far more certain."""
    g = gsv.BasisGSV("approach", gsv.Transform)
    arm = gsv.StateVariable("arm", gsv.Transform)
    prox = gsv.StateVariable("proximity", gsv.Transform)
    for t in np.arange(0.0, 31.0):
        arm.update(t, gsv.Transform.from_components([1.0 - t / 30, 0, 0],
                                                    covariance=np.eye(6) * 1e-4))
    for t in np.arange(20.0, 31.0):
        prox.update(t, gsv.Transform.from_components([1.0 - t / 30 + 0.001, 0, 0],
                                                     covariance=np.eye(6) * 1e-7))
    g.add_edge("effector", "rock", arm, name="arm chain")
    g.add_edge("effector", "rock", prox, name="proximity sensor")
    return g


def test_arbitration_per_time():
    g = approach()
    times = np.array([5.0, 15.0, 25.0, 30.0])
    # one path for all the times: only the arm covers all of them
    one = g.derivations("effector", "rock", t=times, n=2)
    assert len(one) == 1 and one.unavailable == 1
    assert one[0].hops[0].edge.name == "arm chain"
    # per-time choice: the sensor wherever it has data
    v = g.relationship("effector", "rock", t=times, per_time=True)
    assert np.allclose(v.covariance[:, 0, 0], [1e-4, 1e-4, 1e-7, 1e-7])
    assert np.allclose(v.translation[:, 0], 1.0 - times / 30 + np.array([0, 0, 0.001, 0.001]))
    # per-time with a criterion: never the sensor beyond 28 s (say it saturates)
    crit = g.relationship(
        "effector", "rock", t=times, per_time=True,
        accept=lambda d: (d.hops[0].edge.name != "proximity sensor") | (d.t <= 28.0),
    )
    assert np.allclose(crit.covariance[:, 0, 0], [1e-4, 1e-4, 1e-7, 1e-4])
    with pytest.raises(gsv.NoAcceptableDerivationError,
                       match=r"at t=5.0 \(2 of 4 times\): accept refused every candidate"):
        g.relationship("effector", "rock", t=times, per_time=True,
                       accept=lambda d: d.hops[0].edge.name == "proximity sensor")
    # a time no candidate has data at: the range error, as without per_time (a TimelineRangeError
    # for a tf2 user catching extrapolation), from the preferred (fewest hops) candidate
    late = np.array([5.0, 45.0])
    with pytest.raises(gsv.TimelineRangeError) as plain:
        g.relationship("effector", "rock", t=late)
    with pytest.raises(gsv.TimelineRangeError) as per_time:
        g.relationship("effector", "rock", t=late, per_time=True)
    assert "t=45.0" in str(per_time.value)
    assert type(per_time.value) is type(plain.value)


def test_latest_common_time_and_per_edge_latest():
    g = gsv.BasisGSV("tf", gsv.Offset)
    a = gsv.StateVariable("a", gsv.Offset)
    b = gsv.StateVariable("b", gsv.Offset)
    for t in (0.0, 1.0, 2.0, 3.0):
        a.update(t, gsv.Offset(t))
    for t in (0.5, 1.5):
        b.update(t, gsv.Offset(10 * t))
    g.add_edge("x", "y", a)
    g.add_edge("y", "z", b)
    g.add_edge("z", "w", gsv.Offset(100.0))
    value, t = g.relationship_latest("x", "w")
    assert t == 1.5  # tf2's Time(0): the latest time every edge has data
    assert float(value.value) == pytest.approx(1.5 + 15.0 + 100.0)
    value, stamps = g.relationship_latest("x", "w", per_edge=True)
    assert stamps == (3.0, 1.5, None)  # each edge's own latest sample; None: constant
    assert float(value.value) == pytest.approx(3.0 + 15.0 + 100.0)
    d = g.derivation("x", "w", t=1.0)
    assert d.latest_common_time() == 1.5
    c = gsv.StateVariable("c", gsv.Offset)
    c.update(10.0, gsv.Offset(0.0))
    c.update(11.0, gsv.Offset(0.0))
    g.add_edge("w", "v", c)
    with pytest.raises(gsv.TimelineRangeError, match="no time in common"):
        g.relationship_latest("x", "v")


def test_time_travel_like_tf2():
    """Where was the object seen by the camera at t1, relative to the camera at t2? Through the
    odometry frame, assumed fixed."""
    g = gsv.BasisGSV("tf", gsv.Transform)
    base = gsv.StateVariable("odom->base", gsv.Transform)
    for t in np.arange(0.0, 11.0):
        base.update(t, gsv.Transform.from_components([t, 0.0, 0.0],
                                                     Rotation.from_euler("z", 3 * t, degrees=True)))
    g.add_edge("odom", "base", base)
    g.add_edge("base", "camera", gsv.Transform.from_components([0.2, 0.0, 0.5]))
    g.add_edge("camera", "object", gsv.Transform.from_components([2.0, 0.0, 0.0]))
    got = g.relationship_across_times("camera", 8.0, "object", 3.0, fixed="odom")
    expected = g.relationship("camera", "odom", t=8.0) @ g.relationship("odom", "object", t=3.0)
    assert got.allclose(expected, atol=1e-12)
    # the object was 2 m ahead of the camera at t=3; the robot drove 5 m and turned 15° since
    T_odom_cam3 = g.relationship("odom", "camera", t=3.0)
    p_odom = T_odom_cam3.apply([2.0, 0.0, 0.0])
    assert np.allclose(got.translation, g.relationship("camera", "odom", t=8.0).apply(p_odom))


def test_time_required_and_out_of_range_in_queries():
    g = approach()
    with pytest.raises(gsv.TimeRequiredError, match="pass t="):
        g.relationship("effector", "rock")
    with pytest.raises(gsv.TimelineForwardError, match="after its coverage"):
        g.relationship("effector", "rock", t=40.0)
    with pytest.raises(gsv.InvalidTimeError):
        g.relationship("effector", "rock", t=np.nan)


def test_time_helpers_against_astropy():
    time = pytest.importorskip("astropy.time")
    import gsv.time as gt

    iso = ["2026-12-12T07:00:00.123456Z", "2016-12-31T23:59:60.5Z", "1977-09-05T12:56:00Z",
           "2000-01-01T11:58:55.816Z"]
    et = gt.from_iso(iso)
    ref = time.Time([s.rstrip("Z") for s in iso], scale="utc")
    assert np.allclose(et, gt.from_astropy(ref), atol=1e-6, rtol=0)
    assert abs(et[3]) < 1e-3  # J2000 TDB
    assert gt.to_iso(et[0]) == iso[0]
    assert gt.to_iso(et[1]) == "2016-12-31T23:59:60.500000Z"  # the leap second survives
    assert np.allclose(gt.from_astropy(gt.to_astropy(et)), et, atol=1e-6)
    with pytest.raises(gsv.InvalidTimeError, match="ISO-8601"):
        gt.from_iso("12/12/2026")
    # second 60 outside a leap second is refused, not read as the next minute
    with pytest.raises(gsv.InvalidTimeError, match="exists only in a UTC leap second"):
        gt.from_iso("2001-06-21T12:00:60Z")


def test_utc_outside_the_leap_second_table_converts_as_astropy():
    """UTC after pyerfa's last leap second (its "dubious year": 2029 on, within de421's 2053)
    and before 1960 converts as astropy and SPICE convert it (no further leap seconds), without
    a warning from gsv; to_iso writes what from_iso reads; a date no calendar holds and a bad
    element of an array are refused with InvalidTimeError naming the time."""
    import warnings

    time = pytest.importorskip("astropy.time")
    import gsv.time as gt

    iso = ["2029-06-01T00:00:00", "2050-01-01T12:34:56.25", "1955-03-01T00:00:00"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gsv passes no warning on
        et = gt.from_iso(iso)
        back = gt.to_iso(et, digits=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # astropy's own "dubious year" warnings
        ref = gt.from_astropy(time.Time(iso, scale="utc"))
    np.testing.assert_allclose(et, ref, atol=1e-6, rtol=0)
    assert [b.rstrip("Z") for b in back] == ["2029-06-01T00:00:00.00", "2050-01-01T12:34:56.25",
                                             "1955-03-01T00:00:00.00"]
    with pytest.raises(gsv.InvalidTimeError, match=r"to_iso: 1e\+20 .*no UTC calendar date"):
        gt.to_iso(1e20)
    with pytest.raises(gsv.InvalidTimeError, match="invalid UTC time '2017-06-30T23:59:60'"):
        gt.from_iso(["2016-12-31T23:59:60", "2017-06-30T23:59:60", "2030-01-01T00:00:00"])


def test_tdb_calendar_times_as_str2et_reads_them(tmp_path):
    """'... TDB' strings are TDB calendar times, as SPICE's str2et reads them (it wants a
    leapseconds kernel loaded, but leap seconds do not enter): equal to spiceypy to 1e-6 s,
    in a batch mixed with UTC."""
    sp = pytest.importorskip("spiceypy")
    from test_io_ck import LSK

    import gsv.time as gt

    sp.kclear()
    (tmp_path / "leap.tls").write_text(LSK)
    sp.furnsh(str(tmp_path / "leap.tls"))
    tdb = ["2001-06-21T12:00:00.25 TDB", "1990-03-04T05:06:07 TDB", "2000-01-01T12:00:00 TDB"]
    et = gt.from_iso(tdb + ["2000-01-01T11:58:55.816Z"])
    # str2et takes the TDB suffix after a blank-separated date and time
    want = [sp.str2et(x.replace("T", " ", 1)) for x in tdb]
    np.testing.assert_allclose(et[:3], want, atol=1e-6, rtol=0)
    np.testing.assert_allclose(gt.from_iso([x.replace("T", " ", 1) for x in tdb]), want,
                               atol=1e-6, rtol=0)
    assert et[2] == 0.0 and abs(et[3]) < 1e-3
    with pytest.raises(gsv.InvalidTimeError, match="invalid TDB time"):
        gt.from_iso("2000-01-01T12:00:60 TDB")
    sp.kclear()


def test_chunked_batches_equal_unchunked(monkeypatch):
    """Large batches are evaluated in chunks; the result is the same as in one piece."""
    from gsv.derive import _plan as _derivation

    g = mixed_chain([False, True, False, False, True, False])
    d = g.derivation("MCMF", "boresight", t=0.0)
    times = np.linspace(-90.0, 290.0, 3000)
    monkeypatch.setattr(_derivation, "CHUNK", 1000)
    chunked = d.evaluate(times)
    monkeypatch.setattr(_derivation, "CHUNK", 10**9)
    whole = d.evaluate(times)
    assert_ulps_close(chunked.params, whole.params)
    assert_ulps_close(chunked.derivative, whole.derivative)


# ------------------------------------------------------------- batch shape of constant paths

CONSTANT_TYPES = [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link, gsv.Traversability, "Pose2D"]


def _one(cls, rng):
    """A single value of ``cls`` with covariance (and a state variable of such values)."""
    from helpers import MAKERS

    if cls is gsv.Traversability:
        return gsv.Traversability(rng.uniform(1.0, 5.0), rng.uniform(0.01, 0.1))
    return MAKERS[cls](rng, ())


def _type(name):
    if name == "Pose2D":
        from pose2d import Pose2D

        return Pose2D
    return name


def _batch_graph(cls, rng, mixed):
    """A→B→C→D of constants (D→E sampled when ``mixed``), each with covariance."""
    g = gsv.BasisGSV("batch", cls)
    for a, b in (("A", "B"), ("B", "C"), ("C", "D")):
        g.add_edge(a, b, _one(cls, rng))
    if mixed:
        sv = gsv.StateVariable("D.E", cls)
        for t in (-1.0, 0.0, 10.0):
            sv.update(t, _one(cls, rng))
        g.add_edge("D", "E", sv)
    return g


@pytest.mark.parametrize("name", CONSTANT_TYPES, ids=lambda c: getattr(c, "__name__", c))
@pytest.mark.parametrize("shape", [(), (1,), (3, 2), (0,)])
@pytest.mark.parametrize("mixed", [False, True], ids=["constant", "mixed"])
def test_an_array_of_times_gives_its_batch_axis(name, shape, mixed):
    """CONVENTIONS: an array of times gives that batch axis, even on a path of constants; the
    value at each time is the one at a scalar time (first query, compiled plan, chunked)."""
    from gsv.derive import _plan as _derivation

    cls = _type(name)
    g = _batch_graph(cls, np.random.default_rng(3), mixed)
    to = "E" if mixed else "D"
    times = np.linspace(0.5, 9.5, int(np.prod(shape))).reshape(shape) if shape else 2.0
    one = g.relationship("A", to, t=2.0)
    if shape == (0,):
        # an empty array of times: an empty batch (the query itself, which arbitrates on a
        # utility over no times, is the query's business; a derivation evaluates at no times)
        d = g.derivation("A", to, t=2.0)
        got = [d.evaluate(times), d.evaluate(times), d.evaluate(times)]
    else:
        d = g.derivation("A", to, t=times)
        # the query, the first evaluation, the compiled plan (constant runs frozen)
        got = [g.relationship("A", to, t=times), d.value, d.evaluate(times), d.evaluate(times)]
    again = got[-1]
    for x in got:
        assert x.shape == shape
        assert x.params.shape == shape + cls.param_shape
        assert x.covariance.shape == shape + (cls.dof, cls.dof)
        assert x.known.shape == shape
        assert not x.params.flags.writeable and not x.covariance.flags.writeable
        if not mixed and shape:
            flat_p = x.params.reshape((-1,) + cls.param_shape)
            flat_c = x.covariance.reshape((-1, cls.dof, cls.dof))
            # (a compiled plan pre-composes the constants: numeric Jacobians of a user type
            # are then taken about other points, so agreement is to their accuracy)
            assert np.allclose(flat_p, one.params, rtol=1e-12, atol=1e-12)
            assert np.allclose(flat_c, one.covariance, rtol=1e-8, atol=1e-12)
    if shape == (3, 2):
        orig = _derivation.CHUNK
        try:
            _derivation.CHUNK = 4
            chunked = d.evaluate(times)
        finally:
            _derivation.CHUNK = orig
        assert chunked.shape == shape
        assert np.allclose(chunked.params, again.params, rtol=1e-12, atol=1e-12)
        assert np.allclose(chunked.covariance, again.covariance, rtol=1e-8, atol=1e-12)


def test_constant_path_with_rates_broadcasts_the_rate():
    g = gsv.BasisGSV("rates", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(1.0, 0.01).with_derivative([0.5]))
    g.add_edge("b", "c", gsv.Offset(2.0, 0.01).with_derivative([0.25]))
    v = g.relationship("a", "c", t=np.array([1.0, 2.0, 3.0]))
    assert v.shape == (3,)
    assert np.allclose(v.derivative, 0.75) and v.derivative.shape == (3, 1)


def test_per_time_arbitration_on_constant_candidates():
    """per_time=True with candidates of constant edges (shape () before the fix: IndexError)."""
    g = gsv.BasisGSV("two", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(1.0, 0.04))
    g.add_edge("a", "b", gsv.Offset(1.1, 0.01))
    v = g.relationship("a", "b", t=np.array([0.0, 1.0, 2.0]), per_time=True)
    assert v.shape == (3,)
    assert np.allclose(v.value, 1.1) and np.allclose(v.variance, 0.01)


# ------------------------------------------------------------- time travel against Monte Carlo

def _whitened(predicted, sample):
    w = np.linalg.inv(np.linalg.cholesky(predicted))
    return float(np.max(np.abs(np.linalg.eigvalsh(w @ sample @ w.T) - 1.0)))


def _tf2_robot(dependency=False):
    """odom→base sampled (with covariance), base→camera and base→lidar constant mounts with
    covariance; with ``dependency``, the two mounts are correlated (one calibration) and the
    camera mount is correlated with the odometry."""
    g = gsv.BasisGSV("tf", gsv.Transform)
    base = gsv.StateVariable("odom->base", gsv.Transform)
    times = np.arange(0.0, 11.0)
    c_odom = np.diag([4e-4, 4e-4, 1e-4, 1e-5, 1e-5, 4e-4])
    base.update_many(times, gsv.Transform.from_components(
        np.stack([times, 0.1 * times**2 / 10, np.zeros(11)], axis=-1),
        Rotation.from_euler("z", 3 * times[:, None], degrees=True),
        np.broadcast_to(c_odom, (11, 6, 6)) * (1 + times[:, None, None] / 10)))
    e_odom = g.add_edge("odom", "base", base)
    c_cam = np.diag([1e-4, 2e-4, 1e-4, 3e-4, 2e-4, 1e-4])
    e_cam = g.add_edge("base", "camera", gsv.Transform.from_components(
        [0.2, 0.1, 0.5], Rotation.from_euler("xyz", [5, -10, 20], degrees=True), c_cam))
    e_lidar = g.add_edge("base", "lidar", gsv.Transform.from_components(
        [-0.1, 0.0, 0.7], Rotation.from_euler("y", 8, degrees=True), c_cam * 0.5))
    cross = {}
    if dependency:
        cross = {(e_cam, e_lidar): np.diag([4e-5, 6e-5, 3e-5, 1e-4, 6e-5, 3e-5]),
                 (e_odom, e_cam): np.diag([2e-5, 0.0, 0.0, 0.0, 0.0, 2e-5])}
        g.set_dependencies(cross)
    return g, (e_odom, e_cam, e_lidar), cross


def _mc_across(g, edges, cross, frm, t1, to, t0, n, seed):
    """Seeded vectorized quasi-Monte Carlo of frm@t1 vs to@t0 through odom: the constant mounts
    are one draw each, the odometry at t1 and at t0 two independent draws (each correlated with
    the camera mount as its dependency says)."""
    e_odom, e_cam, e_lidar = edges
    o1, o0 = e_odom.value_at(t1), e_odom.value_at(t0)
    cam, lidar = e_cam.source, e_lidar.source
    blocks = [cam.covariance, lidar.covariance, o1.covariance, o0.covariance]
    joint = np.zeros((24, 24))
    for k, c in enumerate(blocks):
        joint[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = c
    key = {e_cam: 0, e_lidar: 1}
    for (a, b), c in cross.items():
        rows = [key[a]] if a in key else [2, 3]
        for r in rows:
            q = key[b]
            joint[6 * r : 6 * r + 6, 6 * q : 6 * q + 6] = c
            joint[6 * q : 6 * q + 6, 6 * r : 6 * r + 6] = np.asarray(c).T
    xi = sobol_mvn(joint, n, seed)  # n (a power of two) scrambled Sobol draws

    def draw(v, k):  # 4x4 matrices in numpy (helpers.se3_exp), independently of gsv
        return se3_exp(xi[:, 6 * k : 6 * k + 6]) @ v.as_matrix()

    mounts = {"camera": draw(cam, 0), "lidar": draw(lidar, 1)}
    odom1, odom0 = draw(o1, 2), draw(o0, 3)
    sample = se3_inv(mounts[frm]) @ se3_inv(odom1) @ odom0 @ mounts[to]
    mean = (cam if frm == "camera" else lidar).with_covariance(None).inv() \
        @ o1.with_covariance(None).inv() @ o0.with_covariance(None) \
        @ (cam if to == "camera" else lidar).with_covariance(None)
    err = se3_log(sample @ se3_inv(mean.as_matrix()))
    return mean, np.cov(err.T)


@pytest.mark.parametrize("case", ["shared mount", "two mounts, dependencies"])
def test_time_travel_covariance_against_monte_carlo(case):
    """camera now vs camera 10 s ago through odom: the mount is on both halves and is one random
    variable; combining the halves as independent (the old way) counted it twice."""
    dep = case != "shared mount"
    g, edges, cross = _tf2_robot(dependency=dep)
    frm, to = ("camera", "camera") if not dep else ("camera", "lidar")
    t1, t0 = 10.0, 0.0
    got = g.relationship_across_times(frm, t1, to, t0, fixed="odom")
    # n: the bound 0.02 on the largest whitened eigenvalue error must hold the reference's own
    # error. 2^14 scrambled Sobol draws, measured offline against the mean of three 2^20-draw
    # runs over 10 scramblings: 0.0014 mean, 0.0019 worst (shared mount), 0.0020 and 0.0031
    # (two mounts). The 400 000 pseudo-random draws used before: 0.0068 mean and 0.0115 at the
    # 99.9 % point (Wishart, 6 dof). Against the 2^20 runs gsv's first order is 0.0081 off
    # (shared mount; 0.0031 with two mounts) and the old way 0.95 (0.42)
    mean, sample = _mc_across(g, edges, cross, frm, t1, to, t0, 1 << 14, seed=12)
    assert got.with_covariance(None).allclose(mean, atol=1e-12)
    assert _whitened(got.covariance, sample) < 0.02
    old = g.relationship(frm, "odom", t=t1) @ g.relationship("odom", to, t=t0)
    assert _whitened(old.covariance, sample) > 0.1  # the old way was off
    # a batch of times equals each time alone, and repeats of equal times cancel exactly
    batch = g.relationship_across_times(frm, np.array([10.0, 5.0]), to, np.array([0.0, 5.0]),
                                        fixed="odom")
    assert batch.shape == (2,)
    assert np.allclose(batch.covariance[0], got.covariance, rtol=1e-12, atol=1e-18)
    if not dep:
        # same time: camera→base→odom→base→camera is the identity, exactly known
        assert np.allclose(batch.params[1], np.eye(4), atol=1e-12)
        assert np.allclose(batch.covariance[1], 0.0, atol=1e-15)


def test_time_travel_through_an_end_node():
    """``fixed`` equal to ``frm`` or ``to``: one half is the identity; arrays of times keep their
    batch axis."""
    g, _, _ = _tf2_robot()
    a = g.relationship_across_times("odom", 8.0, "camera", 3.0, fixed="odom")
    assert a.allclose(g.relationship("odom", "camera", t=3.0), atol=1e-12)
    b = g.relationship_across_times("camera", 8.0, "odom", 3.0, fixed="odom")
    assert b.allclose(g.relationship("camera", "odom", t=8.0), atol=1e-12)
    c = g.relationship_across_times("odom", np.array([1.0, 2.0]), "odom", np.array([3.0, 4.0]),
                                    fixed="odom")
    assert c.shape == (2,) and np.allclose(c.params, np.eye(4))


def test_latest_over_edges_whose_data_has_no_end():
    """An edge whose coverage has no end (a Kepler orbit) bounds no latest time: the latest
    common time is the other edges' (it evaluated at t=inf and raised InvalidTimeError); with
    no edge that ends there is no latest time, and the error says to pass t=."""
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("M", "O", gsv.KeplerConic([7e6, 0, 0], [0, 7.5e3, 0], 0.0, 3.986e14))
    with pytest.raises(gsv.TimeRequiredError, match="no latest time .* pass t="):
        g.relationship_latest("M", "O")
    sv = gsv.StateVariable("s", gsv.Transform)
    sv.update(0.0, gsv.Transform.identity())
    sv.update(5.0, gsv.Transform.identity())
    g.add_edge("O", "P", sv)
    v, t = g.relationship_latest("M", "P")
    assert t == 5.0
    np.testing.assert_allclose(v.translation, g.relationship("M", "P", t=5.0).translation)
    v, stamps = g.relationship_latest("M", "P", per_edge=True)
    assert stamps == (5.0, 5.0)


def test_chunked_batches_raise_what_one_piece_raises(monkeypatch):
    """A batch evaluated in chunks: the range error names every time outside the data (it
    named the first failing chunk's), and a joint covariance that is not PSD at a later
    chunk's times is refused (only the first chunk was checked)."""
    from gsv.derive import _plan

    monkeypatch.setattr(_plan, "CHUNK", 100)
    sv = gsv.StateVariable("sv0", gsv.Offset)
    sv.update_many(np.linspace(0.0, 100.0, 11), gsv.Offset(np.zeros(11)))
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("a", "b", sv)
    t = np.concatenate([[101.0], np.linspace(0.0, 100.0, 250), [150.0, 190.0]])
    for ask in (lambda: g.relationship("a", "b", t=t),
                lambda: g.derivation("a", "b", t=0.0).evaluate(t)):
        with pytest.raises(gsv.TimelineForwardError) as err:
            ask()
        assert list(err.value.times) == [101.0, 150.0, 190.0]
    # an edge whose variance shrinks below what its dependency needs between the dependency's
    # samples (at which it is checked when set, and passes)
    shrink = gsv.StateVariable("shrink", gsv.Offset)
    shrink.update_many(np.array([0.0, 50.0, 100.0]),
                       gsv.Offset(np.zeros(3), variance=[1e-2, 1e-8, 1e-8]))
    h = gsv.BasisGSV("h", gsv.Offset)
    e1 = h.add_edge("a", "b", shrink)
    e2 = h.add_edge("b", "c", gsv.Offset(0.0, variance=1e-2))
    h.set_dependency(e1, e2, gsv.MatrixTimeline(np.array([0.0, 100.0]), [5e-3, 5e-6]))
    with pytest.raises(gsv.CovarianceError):
        h.relationship("a", "c", t=90.0)
    mixed = np.concatenate([np.linspace(0.0, 10.0, 150), np.linspace(90.0, 100.0, 150)])
    with pytest.raises(gsv.CovarianceError):
        h.relationship("a", "c", t=mixed)
    with pytest.raises(gsv.CovarianceError):
        h.derivation("a", "c", t=0.0).evaluate(mixed)


@pytest.mark.parametrize("kernel", [True, False], ids=["kernel", "python"])
@pytest.mark.parametrize("n", [None, 5, 20_000], ids=["one time", "5 times", "20000 times"])
def test_a_values_rate_is_that_of_the_data_it_was_computed_from(kernel, n):
    """A value's rate (read later, for a value computed without it) is that of the samples the
    query read: a sample replaced after the query changes neither the value nor its rate (it
    was computed from the edges' data as it was when read, in the compiled kernel at every
    size and in the Python evaluation over 8192 times); the next query sees the new sample."""
    if kernel and not gsv.native_available():
        pytest.skip("the compiled kernel is not built")
    old = gsv.use_native(kernel)
    try:
        g = gsv.BasisGSV("rates", gsv.Transform)
        sv = gsv.StateVariable("a_b", gsv.Transform, on_duplicate="replace")
        g.add_edge("a", "b", sv)
        g.add_edge("b", "c", gsv.Transform.from_components([1.0, 0.0, 0.0]))
        sv.update(0.0, gsv.Transform.identity())
        sv.update(10.0, gsv.Transform.from_components(
            [10.0, 0.0, 0.0], Rotation.from_rotvec([0.0, 0.0, 1.0])))
        t = 9.0 if n is None else np.linspace(8.0, 9.0, n)
        v = g.relationship("a", "c", t)
        sv.update(10.0, gsv.Transform.from_components(  # after the query: twice as fast
            [20.0, 0.0, 0.0], Rotation.from_rotvec([0.0, 0.0, 2.0])))
        assert np.allclose(v.angular_velocity, [0.0, 0.0, 0.1], rtol=0.0, atol=1e-12)
        now = g.relationship("a", "c", t)
        assert np.allclose(now.angular_velocity, [0.0, 0.0, 0.2], rtol=0.0, atol=1e-12)
        assert not np.allclose(now.translation, v.translation)
        # the value's rate, read again after the next query, is still its own
        assert np.allclose(v.angular_velocity, [0.0, 0.0, 0.1], rtol=0.0, atol=1e-12)
    finally:
        gsv.use_native(old)
