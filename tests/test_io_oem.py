"""gsv.io.read_oem / write_oem against the `oem` package (PyPI), astropy's time scales, an
analytic orbit, and round trips."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from helpers import assert_ulps_close

import gsv
from gsv.timelines import KeplerConic, LagrangeTimeline

oem = pytest.importorskip("oem")
Time = pytest.importorskip("astropy.time").Time
TimeDelta = pytest.importorskip("astropy.time").TimeDelta

MU = 3.986004418e14  # m^3/s^2
ET0 = 6.3e8  # 2019-12-18 TDB


def conic():
    return KeplerConic([7.0e6, 1.0e5, 2.0e5], [-50.0, 7300.0, 1200.0], ET0, MU)


def states(times):
    v = conic().at(times)
    return v.translation / 1000.0, v.velocity / 1000.0  # km, km/s


def oem_text(times, *, time_system="TDB", interpolation="LAGRANGE", degree=7, version="2.0",
             covariance=None, extra_meta="", accel=False, epochs=None):
    """An OEM 2.0 KVN written by hand (this test's own writer, independent of gsv's)."""
    from gsv.io._ccsds_time import from_et

    r, v = states(times)
    ep = epochs if epochs is not None else from_et(np.asarray(times), time_system, 9)
    lines = [f"CCSDS_OEM_VERS = {version}", "COMMENT made by hand",
             "CREATION_DATE = 2020-01-01T00:00:00", "ORIGINATOR = TEST", "",
             "META_START", "COMMENT segment one", "OBJECT_NAME = SAT", "OBJECT_ID = 2020-001A",
             "CENTER_NAME = EARTH", "REF_FRAME = EME2000", f"TIME_SYSTEM = {time_system}",
             f"START_TIME = {ep[0]}", f"STOP_TIME = {ep[-1]}"]
    if interpolation:
        lines.append(f"INTERPOLATION = {interpolation}")
        lines.append(f"INTERPOLATION_DEGREE = {degree}")
    if extra_meta:
        lines.append(extra_meta)
    lines += ["META_STOP", ""]
    for k, e in enumerate(ep):
        row = [*r[k], *v[k]] + ([1e-6, 2e-6, 3e-6] if accel else [])
        lines.append(e + " " + " ".join(f"{x:.16e}" for x in row))
    if covariance is not None:
        lines += ["", "COVARIANCE_START"]
        for e, frame, c in covariance:
            lines.append(f"EPOCH = {e}")
            if frame:
                lines.append(f"COV_REF_FRAME = {frame}")
            lines += [" ".join(f"{x:.16e}" for x in c[i, : i + 1]) for i in range(6)]
        lines.append("COVARIANCE_STOP")
    return "\n".join(lines) + "\n"


def uneven(n, seed=0, start=ET0):
    rng = np.random.default_rng(seed)
    return start + np.concatenate([[0.0], np.cumsum(rng.uniform(40.0, 80.0, n - 1))])


def et_of(t):
    tdb = t.tdb
    return ((tdb.jd1 - 2451545.0) + tdb.jd2) * 86400.0


# ---------------------------------------------------------------------- reading


def test_reads_states_metadata_comments_and_interpolates_like_the_orbit(tmp_path):
    """Samples every 40-80 s of a 7000 km orbit, Lagrange degree 7: gsv answers at the samples
    to 1e-8 m (the file's 17 digits) and between them within 1e-3 m of the exact orbit
    (measured 2.9e-4 m), velocities 2e-6 m/s."""
    times = uneven(60)
    path = tmp_path / "a.oem"
    path.write_text(oem_text(times))
    g = gsv.io.read_oem(path)
    assert isinstance(g, gsv.BasisGSV) and set(g.nodes) == {"EARTH", "SAT"}
    assert g.version == "2.0" and g.header["ORIGINATOR"] == "TEST"
    assert g.comments == ("made by hand",)
    seg = g.segments[0]
    assert seg.comments == ("segment one",) and seg.metadata["REF_FRAME"] == "EME2000"
    assert seg.center == "EARTH" and seg.object == "SAT" and seg.accelerations is None
    assert np.allclose(seg.times, times, rtol=0, atol=1e-6)
    exact = conic().at(times)
    assert np.max(np.abs(seg.positions - exact.translation)) < 1e-8
    at = g.relationship("EARTH", "SAT", t=seg.times)
    assert np.max(np.abs(at.translation - exact.translation)) < 1e-8
    q = np.random.default_rng(1).uniform(times[0], times[-1], 400)
    got = g.relationship("EARTH", "SAT", t=q)
    ref = conic().at(q)
    assert got.shape == (400,)
    assert np.max(np.abs(got.translation - ref.translation)) < 1e-3
    assert np.max(np.abs(got.velocity - ref.velocity)) < 2e-6
    back = g.relationship("SAT", "EARTH", t=q[:3])
    assert np.allclose(back.translation, -got.translation[:3], atol=1e-6)


@pytest.mark.parametrize("time_system", ["TDB", "TT", "TAI", "UTC", "GPS", "TCB", "TCG"])
def test_time_systems_against_astropy(tmp_path, time_system):
    """The same epochs written on seven clocks become the same TDB seconds, as astropy
    converts them (to 1e-6 s: the strings have 6 decimals). TCB and TCG (the IAU's linear
    rescalings of TDB and TT, 20 s and 1 s apart from them in 2020) were refused."""
    strings = ["2020-03-01T00:00:00.000000", "2020-03-01T00:01:00.250000",
               "2020-03-01T00:02:00.500000", "2020-03-01T00:03:01.000000",
               "2020-03-01T00:04:00.000000", "2020-03-01T00:05:00.000000",
               "2020-03-01T00:06:00.000000", "2020-03-01T00:07:00.000000"]
    scale = "tai" if time_system == "GPS" else time_system.lower()
    t = Time(strings, format="isot", scale=scale)
    if time_system == "GPS":
        t = t + TimeDelta(19.0, format="sec")  # GPS = TAI - 19 s
    expect = et_of(t)
    path = tmp_path / "t.oem"
    path.write_text(oem_text(expect, time_system=time_system, epochs=strings))
    g = gsv.io.read_oem(path)
    assert np.max(np.abs(g.segments[0].times - expect)) < 1e-6


def test_the_oem_package_reads_the_same_states(tmp_path):
    """`oem` (PyPI) opens the same file: its states equal gsv's (km -> m), epochs to 1 µs."""
    times = uneven(30, seed=2)
    path = tmp_path / "b.oem"
    path.write_text(oem_text(times, time_system="UTC"))
    ref = oem.OrbitEphemerisMessage.open(str(path))
    g = gsv.io.read_oem(path)
    seg = g.segments[0]
    st = ref.states
    assert len(st) == len(seg.times)
    pos = np.array([s.position for s in st]) * 1000.0
    vel = np.array([s.velocity for s in st]) * 1000.0
    et = et_of(Time([s.epoch for s in st]))
    assert np.max(np.abs(et - seg.times)) < 1e-6
    assert_ulps_close(pos, seg.positions, ulps=4)
    assert_ulps_close(vel, seg.velocities, ulps=4)


@pytest.mark.parametrize(("interpolation", "degree"), [("LAGRANGE", 7), ("HERMITE", 7),
                                                        ("LAGRANGE", 5)])
def test_interpolation_against_the_oem_package(tmp_path, interpolation, degree):
    """oem's interpolator (its own window choice: the window whose mean epoch is nearest; a
    Vandermonde solve) at 40 random times. Measured: gsv and oem agree to 5.6e-4 m, 4.4e-6 m/s;
    against the exact orbit gsv is within 3.7e-4 m (Lagrange 7), 1.1e-6 m (Hermite 7), oem
    within 5.6e-4 m (Lagrange 5: both 4.2e-2 m). Bounds 2e-3 m and 1e-5 m/s."""
    times = uneven(40, seed=3)
    path = tmp_path / "c.oem"
    path.write_text(oem_text(times, time_system="UTC", interpolation=interpolation,
                             degree=degree))
    ref = oem.OrbitEphemerisMessage.open(str(path))
    g = gsv.io.read_oem(path)
    start = Time(ref.segments[0].useable_start_time)
    span = (times[-1] - times[0]) * 0.999
    offsets = np.sort(np.random.default_rng(4).uniform(0, span, 40))
    epochs = start + TimeDelta(offsets, format="sec")
    r_ref = np.array([ref(e).position for e in epochs]) * 1000.0
    v_ref = np.array([ref(e).velocity for e in epochs]) * 1000.0
    got = g.relationship("EARTH", "SAT", t=et_of(epochs))
    assert np.max(np.abs(got.translation - r_ref)) < 2e-3
    assert np.max(np.abs(got.velocity - v_ref)) < 1e-5


@pytest.mark.parametrize(("interpolation", "degree", "n", "used"),
                         [("LAGRANGE", 7, 4, 3), ("HERMITE", 9, 3, 5), ("LAGRANGE", 5, 2, 1)])
def test_fewer_states_than_the_degree_needs(tmp_path, interpolation, degree, n, used):
    """A segment with fewer states than INTERPOLATION_DEGREE + 1 (a recommendation in CCSDS)
    is interpolated through all its states, degree n - 1 (Hermite 2 n - 1), with one
    FormatWarning naming the segment and the degree; it was unreadable. Against the oem
    package reading the same states at that degree (it cannot interpolate at the file's):
    measured 3e-4 m, 3e-7 m/s (its epochs, as in the test above); and exactly gsv's answer for
    the file that asks for that degree."""
    times = uneven(n, seed=7)
    path = tmp_path / "short.oem"
    path.write_text(oem_text(times, interpolation=interpolation, degree=degree))
    with pytest.warns(gsv.io.FormatWarning, match=rf"short\.oem: segment 1 \(line 6, SAT\) "
                      rf"has {n} states, fewer than {interpolation} of degree {degree} needs.*"
                      rf"interpolated with degree {used}, all {n} states"):
        g = gsv.io.read_oem(path)
    assert g.segments[0].timeline.degree == used
    same = tmp_path / "same.oem"
    same.write_text(oem_text(times, interpolation=interpolation, degree=used))
    ref = oem.OrbitEphemerisMessage.open(str(same))
    q = np.linspace(times[0] + 1e-3, times[-1] - 1e-3, 25)
    epochs = Time(2451545.0, q / 86400.0, format="jd", scale="tdb")
    got = g.relationship("EARTH", "SAT", t=q)
    assert np.max(np.abs(got.translation - np.array([ref(e).position for e in epochs]) * 1e3)
                  ) < 2e-3
    assert np.max(np.abs(got.velocity - np.array([ref(e).velocity for e in epochs]) * 1e3)
                  ) < 1e-5
    want = gsv.io.read_oem(same).relationship("EARTH", "SAT", t=q)
    assert np.array_equal(got.translation, want.translation)
    assert np.array_equal(got.velocity, want.velocity)


def test_a_single_state_segment(tmp_path):
    """One state: that state, valid only at its epoch (a TimelineRangeError a second later),
    with a FormatWarning saying so."""
    times = uneven(1)
    path = tmp_path / "one.oem"
    path.write_text(oem_text(times))
    with pytest.warns(gsv.io.FormatWarning, match="has 1 state, fewer than LAGRANGE of degree "
                      "7 needs \\(8\\); interpolated with degree 0: its one state, valid only"):
        g = gsv.io.read_oem(path)
    seg = g.segments[0]
    at = g.relationship("EARTH", "SAT", t=seg.times[0])
    assert np.array_equal(at.translation, seg.positions[0])
    assert np.array_equal(at.velocity, seg.velocities[0])
    with pytest.raises(gsv.TimelineRangeError):
        g.relationship("EARTH", "SAT", t=seg.times[0] + 1.0)


def test_files_the_oem_package_writes(tmp_path):
    """oem opens a file and saves it (its own writer: 6-decimal epochs, %.14e numbers); gsv
    reads that and finds oem's states, to 1e-7 relative (the 15 digits written)."""
    times = uneven(20, seed=5)
    src = tmp_path / "src.oem"
    src.write_text(oem_text(times, time_system="UTC"))
    first = oem.OrbitEphemerisMessage.open(str(src))
    out = tmp_path / "by_oem.oem"
    first.save_as(str(out))
    g = gsv.io.read_oem(out)
    pos = np.array([s.position for s in first.states]) * 1000.0
    assert np.max(np.abs(g.segments[0].positions - pos) / 7.2e6) < 1e-13
    assert np.max(np.abs(g.segments[0].times - et_of(Time([s.epoch for s in first.states]))))\
        < 1e-6


def test_accelerations_are_kept_in_2_0(tmp_path):
    times = uneven(10, seed=6)
    path = tmp_path / "acc.oem"
    path.write_text(oem_text(times, accel=True))
    seg = gsv.io.read_oem(path).segments[0]
    assert seg.accelerations is not None
    assert np.allclose(seg.accelerations, [[1e-3, 2e-3, 3e-3]] * 10)


def test_segments_of_one_pair_join_over_their_useable_windows(tmp_path):
    """Two segments of EARTH -> SAT (the second starting where the first's useable window
    ends) and one of EARTH -> MOONLET: a piecewise edge, another edge, a derived path."""
    t1, t2 = uneven(30, seed=7), uneven(30, seed=8, start=ET0 + 1500.0)
    from gsv.io._ccsds_time import from_et

    e1, e2 = from_et(t1, "TDB"), from_et(t2, "TDB")
    a = oem_text(t1, extra_meta=f"USEABLE_START_TIME = {e1[0]}\nUSEABLE_STOP_TIME = "
                 f"{from_et(np.array([ET0 + 1500.0]), 'TDB')[0]}")
    b = oem_text(t2).split("\n", 5)[5]
    c = b.replace("OBJECT_NAME = SAT", "OBJECT_NAME = MOONLET")
    path = tmp_path / "multi.oem"
    path.write_text(a + b + c)
    g = gsv.io.read_oem(path)
    assert len(g.segments) == 3 and len(g.edges) == 2
    assert g.segments[0].useable == (pytest.approx(t1[0]), pytest.approx(ET0 + 1500.0))
    q = np.linspace(t1[0], t2[-1], 200)
    got = g.relationship("EARTH", "SAT", t=q)
    assert np.max(np.abs(got.translation - conic().at(q).translation)) < 1e-3
    both = g.relationship("SAT", "MOONLET", t=t2[3:6])
    assert np.allclose(both.translation, 0.0, atol=1e-6)
    assert e2[0] in path.read_text()


def test_covariance_blocks(tmp_path):
    """Position block (km^2 -> m^2) as the edge's translation covariance, linear in time
    between epochs, held outside; the full 6x6 readable; an RTN block turned into EME2000."""
    times = uneven(20, seed=9)
    from gsv.io._ccsds_time import from_et

    ep = from_et(times, "TDB")
    rng = np.random.default_rng(10)
    a = rng.normal(size=(6, 6))
    c1 = a @ a.T * 1e-3
    c2 = np.diag([4.0, 5.0, 6.0, 1e-6, 1e-6, 1e-6])
    path = tmp_path / "cov.oem"
    path.write_text(oem_text(times, covariance=[(ep[2], None, c1), (ep[10], "RTN", c2)]))
    g = gsv.io.read_oem(path)
    seg = g.segments[0]
    assert np.allclose(seg.covariances, np.stack([c1, c2]) * 1e6, rtol=1e-14)
    assert seg.covariance_frames == ("EME2000", "RTN")
    before = g.relationship("EARTH", "SAT", t=times[1]).covariance
    assert np.allclose(before[:3, :3], c1[:3, :3] * 1e6, rtol=1e-12)
    assert np.allclose(before[3:], 0.0)
    # RTN: R along r, N along r x v; the EME2000 block is M diag M^T
    s = conic().at(times[10])
    r, v = s.translation, s.velocity
    rh = r / np.linalg.norm(r)
    nh = np.cross(r, v) / np.linalg.norm(np.cross(r, v))
    m = np.stack([rh, np.cross(nh, rh), nh], axis=-1)
    at = g.relationship("EARTH", "SAT", t=times[10]).covariance[:3, :3]
    assert np.allclose(at, m @ (c2[:3, :3] * 1e6) @ m.T, rtol=1e-6)
    mid = g.relationship("EARTH", "SAT", t=0.5 * (times[2] + times[10])).covariance[:3, :3]
    assert np.allclose(mid, 0.5 * (before[:3, :3] + at), rtol=1e-5)
    assert np.all(np.linalg.eigvalsh(mid) > 0)


def test_progress_is_reported(tmp_path):
    times = uneven(50, seed=11)
    path = tmp_path / "p.oem"
    path.write_text(oem_text(times))
    calls = []
    gsv.io.read_oem(path, progress=lambda done, total: calls.append((done, total)))
    size = path.stat().st_size
    assert calls and calls[-1] == (size, size) and len(calls) <= 101
    with pytest.raises(gsv.ArgumentTypeError, match="progress"):
        gsv.io.read_oem(path, progress=3)


def test_a_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        gsv.io.read_oem(tmp_path / "nope.oem")


# ---------------------------------------------------------------------- writing


def _graph():
    g = gsv.BasisGSV("orbit", gsv.Transform)
    g.add_edge("EARTH", "SC", conic())
    g.add_edge("SC", "CAM", gsv.Transform.from_components([1.0, 2.0, 3.0]))
    return g


def test_tcb_and_tcg_follow_the_iau_formulas():
    """The TCB and TCG conversions are the IAU formulas, evaluated here independently in
    astropy's two-part Julian dates: TDB = TCB - L_B (JD_TCB - 2443144.5003725) 86400 + TDB0,
    TT = TCG - L_G (JD_TCG - 2443144.5003725) 86400, 1974-2024: to 2 units in the last place
    of the seconds (TCG: and 1 ns, pyerfa's TDB - TT against astropy's)."""
    from gsv.io._ccsds_time import from_et, to_et

    days = np.linspace(-9500.0, 9000.0, 50)  # days past J2000 of the clock's calendar
    strings = [s[:19] for s in from_et(days * 86400.0, "TDB", 0)]
    jd = Time(strings, format="isot", scale="tdb")  # calendar only: jd1 + jd2 of the strings
    elapsed = ((jd.jd1 - 2443144.5003725) + jd.jd2) * 86400.0
    clock = ((jd.jd1 - 2451545.0) + jd.jd2) * 86400.0
    tdb = clock - 1.550519768e-8 * elapsed - 6.55e-5
    assert np.all(np.abs(to_et(strings, "TCB") - tdb) <= 2 * np.spacing(np.abs(tdb)))
    tt = clock - 6.969290134e-10 * elapsed
    want = et_of(Time(2451545.0, tt / 86400.0, format="jd", scale="tt"))
    assert np.all(np.abs(to_et(strings, "TCG") - want) <= 2 * np.spacing(np.abs(want)) + 1e-9)
    for ts in ("TCB", "TCG"):
        assert [s[:19] for s in from_et(to_et(strings, ts), ts, 3)] == strings


@pytest.mark.parametrize("time_system", ["TDB", "UTC", "TT", "TCB", "TCG"])
def test_write_then_read_gives_the_same_answers(tmp_path, time_system):
    """A derived relationship (conic @ constant) sampled at 80 uneven times, written and read
    back: the same values at the samples (1e-5 m; 17 digits, epochs to 1 ns) and the orbit
    between them (interpolation, 1e-3 m; measured 1.2e-4 m)."""
    g = _graph()
    times = uneven(80, seed=12)
    path = tmp_path / "w.oem"
    gsv.io.write_oem(path, g, "EARTH", "CAM", times, time_system=time_system,
                     object_name="CAMERA", comments=["written by gsv"])
    back = gsv.io.read_oem(path)
    assert set(back.nodes) == {"EARTH", "CAMERA"} and back.comments == ("written by gsv",)
    assert np.array_equal(back.segments[0].times, times)  # 9 decimals, read back exactly
    want = g.relationship("EARTH", "CAM", t=times)
    got = back.relationship("EARTH", "CAMERA", t=times)
    assert np.max(np.abs(got.translation - want.translation)) < 1e-5
    q = np.random.default_rng(13).uniform(times[0], times[-1], 300)
    between = back.relationship("EARTH", "CAMERA", t=q)
    assert np.max(np.abs(between.translation - g.relationship("EARTH", "CAM", t=q).translation))\
        < 1e-3


def test_the_oem_package_reads_what_gsv_writes(tmp_path):
    """gsv's file passes oem's checks; its states are gsv's to 1e-15 relative, its epochs to
    1 µs (astropy); its interpolation (Hermite, degree 5) agrees with gsv's within 1e-3 m."""
    g = _graph()
    times = uneven(40, seed=14)
    path = tmp_path / "for_oem.oem"
    gsv.io.write_oem(path, g, "EARTH", "CAM", times, time_system="UTC",
                     interpolation="HERMITE", degree=5, covariance=True)
    ref = oem.OrbitEphemerisMessage.open(str(path))
    st = ref.states
    want = g.relationship("EARTH", "CAM", t=times)
    pos = np.array([s.position for s in st]) * 1000.0
    assert np.max(np.abs(pos - want.translation)) < 1e-8
    assert np.max(np.abs(et_of(Time([s.epoch for s in st])) - times)) < 1e-6
    assert len(ref.covariances) == 40
    mid = Time(ref.segments[0].useable_start_time) + TimeDelta(1234.5, format="sec")
    back = gsv.io.read_oem(path)
    r = back.relationship("EARTH", "CAM", t=float(et_of(mid))).translation
    assert np.max(np.abs(r - ref(mid).position * 1000.0)) < 1e-3


def test_write_oem_takes_a_derivation_or_a_timeline(tmp_path):
    g = _graph()
    times = uneven(12, seed=17)
    d = g.derivations("EARTH", "CAM", t=times[0])[0]
    gsv.io.write_oem(tmp_path / "d.oem", d, "EARTH", "CAM", times)
    gsv.io.write_oem(tmp_path / "t.oem", conic(), "EARTH", "SC", times)
    a = gsv.io.read_oem(tmp_path / "d.oem").segments[0].positions
    b = gsv.io.read_oem(tmp_path / "t.oem").segments[0].positions
    assert np.allclose(a - b, [1.0, 2.0, 3.0], atol=1e-6)


def test_write_oem_covariance_round_trips(tmp_path):
    tl = LagrangeTimeline(uneven(10), states(uneven(10))[0] * 1000.0,
                          velocities=states(uneven(10))[1] * 1000.0, degree=3,
                          covariance=np.diag([1.0, 4.0, 9.0, 0.0, 0.0, 0.0]))
    path = tmp_path / "cov.oem"
    gsv.io.write_oem(path, tl, "E", "S", uneven(10), covariance=True, degree=3)
    back = gsv.io.read_oem(path)
    assert np.allclose(back.relationship("E", "S", t=uneven(10)[4]).covariance[:3, :3],
                       np.diag([1.0, 4.0, 9.0]), rtol=1e-14)


@pytest.mark.parametrize(("kw", "error", "match"), [
    ({"times": [ET0, ET0]}, gsv.InvalidArgumentError, "strictly increasing"),
    ({"time_system": "MET"}, gsv.InvalidArgumentError, "TDB, TT, TAI, UTC, GPS, TCB, TCG"),
    ({"interpolation": "SPLINE"}, gsv.InvalidArgumentError, "LAGRANGE, HERMITE, LINEAR"),
    ({"degree": 0}, gsv.InvalidArgumentError, "degree"),
    ({"object_name": "two\nlines"}, gsv.InvalidArgumentError, "one-line"),
    ({"source": 42}, gsv.ArgumentTypeError, "a GSV"),
    ({"frm": "MARS"}, gsv.UnknownNodeError, "MARS"),
])
def test_write_oem_refuses_bad_arguments(tmp_path, kw, error, match):
    args = {"source": _graph(), "frm": "EARTH", "to": "CAM", "times": uneven(10)}
    args.update(kw)
    path = tmp_path / "bad.oem"
    with pytest.raises(error, match=match):
        gsv.io.write_oem(path, args.pop("source"), args.pop("frm"), args.pop("to"),
                         args.pop("times"), **args)
    assert not path.exists()


# ---------------------------------------------------------------------- NDM/XML


def test_xml_written_by_the_oem_package(tmp_path):
    """oem saves an OEM (with a covariance) as NDM/XML; gsv reads it to the KVN original's
    values: positions to 1e-8 m, epochs to 1 µs (oem writes 6 decimals), covariance 1e-13
    relative (oem's 15 digits)."""
    from gsv.io._ccsds_time import from_et

    times = uneven(20, seed=15)
    rng = np.random.default_rng(16)
    a = rng.normal(size=(6, 6))
    cov = a @ a.T
    src = tmp_path / "src.oem"
    src.write_text(oem_text(times, time_system="UTC",
                            covariance=[(from_et(times, "UTC")[3], None, cov)]))
    oem.OrbitEphemerisMessage.open(str(src)).save_as(str(tmp_path / "x.xml"), file_format="xml")
    x = gsv.io.read_oem(tmp_path / "x.xml")
    k = gsv.io.read_oem(src)
    assert set(x.nodes) == {"EARTH", "SAT"} and x.version == "2.0"
    assert np.max(np.abs(x.segments[0].positions - k.segments[0].positions)) < 1e-8
    assert np.max(np.abs(x.segments[0].times - k.segments[0].times)) < 1e-6
    assert np.allclose(x.segments[0].covariances, k.segments[0].covariances, rtol=1e-13,
                       atol=0)
    q = np.linspace(times[1], times[-2], 50)
    assert np.max(np.abs(x.relationship("EARTH", "SAT", t=q).translation
                         - k.relationship("EARTH", "SAT", t=q).translation)) < 1e-2


@pytest.mark.parametrize("time_system", ["UTC", "TT", "TDB", "TCG"])
def test_written_epochs_carry_no_float_noise(tmp_path, time_system):
    """write_oem writes each epoch with the fewest decimals that read back as the same float:
    epochs read from a file of whole and half seconds (a UTC leap second among them) are
    written as they were (they were written as 2016-12-31T23:59:00.000000001 and
    23:59:59.999999981 for 23:59:60), and reading the file back gives the same times; so does
    write_aem."""
    ep = ["2016-12-31T23:58:00", "2016-12-31T23:59:00", "2016-12-31T23:59:30.5",
          "2016-12-31T23:59:60", "2017-01-01T00:00:59", "2017-01-01T00:01:59.25",
          "2017-01-01T00:03:00"]
    if time_system != "UTC":
        ep[3] = "2016-12-31T23:59:59.75"
    from gsv.io._ccsds_time import to_et

    times = to_et(ep, time_system)
    path = tmp_path / "e.oem"
    path.write_text(oem_text(times, time_system=time_system, epochs=ep, degree=5))
    g = gsv.io.read_oem(path)
    assert np.array_equal(g.segments[0].times, times)
    out = tmp_path / "w.oem"
    gsv.io.write_oem(out, g, "EARTH", "SAT", g.segments[0].times, time_system=time_system,
                     degree=5)
    written = [ln.split()[0] for ln in out.read_text().splitlines() if ln[:4] in ("2016", "2017")]
    assert written == ep
    assert np.array_equal(gsv.io.read_oem(out).segments[0].times, times)
    att = gsv.BasisGSV("att", gsv.Transform)
    att.add_edge("A", "B", gsv.Transform.identity())
    gsv.io.write_aem(tmp_path / "w.aem", att, "A", "B", times, time_system=time_system)
    text = (tmp_path / "w.aem").read_text().splitlines()
    assert [ln.split()[0] for ln in text if ln[:4] in ("2016", "2017")] == ep


def test_a_ref_frame_other_than_j2000s_axes_is_said(tmp_path):
    """An OEM in IAU_MARS (body-fixed) was read like one in EME2000, and `gsv query` added its
    vectors to DE421's J2000 chain without a word; reading it now warns that the edges are in
    that frame's axes. EME2000, J2000, ICRF and GCRF read silently."""
    g = _graph()
    times = uneven(10, seed=3)
    for frame, warned in (("IAU_MARS", True), ("EME2000", False), ("ICRF", False)):
        path = tmp_path / f"{frame}.oem"
        gsv.io.write_oem(path, g, "EARTH", "CAM", times, ref_frame=frame)
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            gsv.io.read_oem(path)
        said = [w for w in seen if issubclass(w.category, gsv.io.FormatWarning)
                and "not J2000's" in str(w.message)]
        assert bool(said) is warned, (frame, [str(w.message) for w in seen])
        if warned:
            assert "REF_FRAME IAU_MARS" in str(said[0].message)
