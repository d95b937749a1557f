"""gsv.io.read_ck / read_fk / read_sclk against CSPICE (spiceypy): a type 3 CK written with
ckw03, an SCLK kernel and an FK written here; attitude compared with pxform, clocks with
sct2e / sce2c, TK frames (MATRIX, ANGLES, QUATERNION) with pxform."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import spiceypy as sp
from scipy.spatial.transform import Rotation

import gsv
from gsv.errors import TimelineRangeError
from gsv.io import FormatError, ck_summary, read_ck, read_fk, read_sclk
from gsv.io._textkernel import parse_text_kernel

SC = -999
INST = -999000

SCLK = r"""KPL/SCLK
Spacecraft clock of the test spacecraft -999 (type 1, two fields: 2^32 counts of 256 ticks).
\begindata
SCLK_KERNEL_ID           = ( @2000-01-01/00:00 )
SCLK_DATA_TYPE_999       = ( 1 )
SCLK01_TIME_SYSTEM_999   = ( {system} )
SCLK01_N_FIELDS_999      = ( 2 )
SCLK01_MODULI_999        = ( 4294967296 256 )
SCLK01_OFFSETS_999       = ( 0 0 )
SCLK01_OUTPUT_DELIM_999  = ( 1 )
SCLK_PARTITION_START_999 = ( 0.0000000000000E+00  2.0000000000000E+06 )
SCLK_PARTITION_END_999   = ( 1.0000000000000E+06  1.0995116277750E+12 )
SCLK01_COEFFICIENTS_999  = (
    0.0000000000000E+00     1.0000000000000E+04     1.0000000000000E+00
    2.5600000000000E+05     1.1000000000000E+04     1.0000100000000D+00
    1.2800000000000E+06     1.5000040000000E+04     9.9998000000000D-01
    +2.56E+07               1.1000000000000E+05     1.0D0 )
\begintext
"""

LSK = r"""KPL/LSK
\begindata
DELTET/DELTA_T_A = 32.184
DELTET/K = 1.657D-3
DELTET/EB = 1.671D-2
DELTET/M = ( 6.239996D0 1.99096871D-7 )
DELTET/DELTA_AT = ( 10, @1972-JAN-1 11, @1972-JUL-1 12, @1973-JAN-1 32, @1999-JAN-1
                    33, @2006-JAN-1 34, @2009-JAN-1 35, @2012-JUL-1 36, @2015-JUL-1
                    37, @2017-JAN-1 )
\begintext
"""

FK = r"""KPL/FK
The bus is a CK frame (instrument -999000); the camera a TK frame on it (angles), the
antenna a TK frame on the camera (quaternion), the star tracker one on the bus (matrix).
\begindata
FRAME_SC_BUS              = -999000
FRAME_-999000_NAME        = 'SC_BUS'
FRAME_-999000_CLASS       = 3
FRAME_-999000_CLASS_ID    = -999000
FRAME_-999000_CENTER      = -999
CK_-999000_SCLK           = -999
CK_-999000_SPK            = -999

FRAME_SC_CAMERA           = -999100
FRAME_-999100_NAME        = 'SC_CAMERA'
FRAME_-999100_CLASS       = 4
FRAME_-999100_CLASS_ID    = -999100
FRAME_-999100_CENTER      = -999
TKFRAME_-999100_RELATIVE  = 'SC_BUS'
TKFRAME_-999100_SPEC      = 'ANGLES'
TKFRAME_-999100_UNITS     = 'DEGREES'
TKFRAME_-999100_AXES      = ( 3, 1, 2 )
TKFRAME_-999100_ANGLES    = ( 12.5, -40.0, 101.25 )

FRAME_SC_ANTENNA          = -999101
FRAME_-999101_NAME        = 'SC_ANTENNA'
FRAME_-999101_CLASS       = 4
FRAME_-999101_CLASS_ID    = -999101
FRAME_-999101_CENTER      = -999
TKFRAME_SC_ANTENNA_RELATIVE = 'SC_CAMERA'
TKFRAME_SC_ANTENNA_SPEC   = 'QUATERNION'
TKFRAME_SC_ANTENNA_Q      = ( 0.5, 0.5, -0.5, 0.5 )

FRAME_SC_TRACKER          = -999102
FRAME_-999102_NAME        = 'SC_TRACKER'
FRAME_-999102_CLASS       = 4
FRAME_-999102_CLASS_ID    = -999102
FRAME_-999102_CENTER      = -999
TKFRAME_-999102_RELATIVE  = 'SC_BUS'
TKFRAME_-999102_SPEC      = 'MATRIX'
TKFRAME_-999102_MATRIX    = ( 0.0  0.0  1.0
                              1.0  0.0  0.0
                              0.0  1.0  0.0 )
\begintext
"""


@pytest.fixture
def spice():
    sp.kclear()
    yield sp
    sp.kclear()


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    """SPICE quaternions (cos, axis sines) of a slowly turning attitude."""
    rv = np.cumsum(rng.normal(size=(n, 3)) * 0.2, axis=0)
    q = Rotation.from_rotvec(rv).as_quat()  # x, y, z, w
    q = np.ascontiguousarray(q[:, [3, 0, 1, 2]])
    q[rng.random(n) < 0.3] *= -1  # either sign, as CKs hold them
    return q


def write_ck(path: Path, segments) -> Path:
    h = sp.ckopn(str(path), "gsv test", 0)
    try:
        for seg in segments:
            sp.ckw03(h, **seg)
    finally:
        sp.ckcls(h)
    return path


def segment(rng, ticks, starts, *, av, ref="J2000", segid="att", begin=None, end=None):
    n = len(ticks)
    return dict(begtim=float(ticks[0] if begin is None else begin),
                endtim=float(ticks[-1] if end is None else end), inst=INST, ref=ref, avflag=av,
                segid=segid, nrec=n, sclkdp=np.asarray(ticks, dtype=float),
                quats=random_quats(rng, n), avvs=rng.normal(size=(n, 3)) * 1e-3,
                nints=len(starts), starts=np.asarray(starts, dtype=float))


@pytest.fixture
def kernels(tmp_path, spice):
    """SCLK (TDB), FK and a two-segment CK: furnished in CSPICE and returned as paths."""
    rng = np.random.default_rng(11)
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    fk = write(tmp_path / "sc.tf", FK)
    ticks_a = np.sort(rng.choice(np.arange(1_000, 900_000, 97), 300, replace=False)) * 1.0
    ticks_b = np.sort(rng.choice(np.arange(2_100_000, 3_000_000, 131), 200, replace=False)) * 1.0
    starts_b = ticks_b[[0, 80, 150]]
    # a second segment on top of the first, with a gap between its intervals
    ticks_c = np.sort(rng.choice(np.arange(200_000, 400_000, 89), 120, replace=False)) * 1.0
    starts_c = ticks_c[[0, 60]]
    ck = write_ck(tmp_path / "sc.bc", [
        segment(rng, ticks_a, ticks_a[[0, 100, 200]], av=True, segid="a"),
        segment(rng, ticks_b, starts_b, av=False, segid="b"),
        segment(rng, ticks_c, starts_c, av=True, segid="c over a"),
    ])
    for k in (sclk, fk, ck):
        spice.furnsh(str(k))
    return dict(sclk=sclk, fk=fk, ck=ck, a=ticks_a, b=ticks_b, c=ticks_c, starts_b=starts_b,
                starts_c=starts_c)


def test_sclk_matches_sct2e_and_sce2c(tmp_path, spice):
    """Encoded ticks -> ET and back over two partitions and four rate records, vectorized,
    against sct2e / sce2c: measured max difference 0 (TDB) and 4e-9 s (TDT, through the
    leapseconds constants)."""
    rng = np.random.default_rng(2)
    for system, tol in ((1, 1e-9), (2, 1e-8)):
        spice.kclear()
        path = write(tmp_path / f"c{system}.tsc", SCLK.format(system=system))
        spice.furnsh(str(path))
        spice.furnsh(str(write(tmp_path / "l.tls", LSK)))
        clock = read_sclk(path, SC)
        ticks = np.concatenate([rng.uniform(0, 3e7, 500), [0.0, 2.56e5, 1.28e6, 2.56e7]])
        et = clock.to_et(ticks)
        want = np.array([spice.sct2e(SC, float(x)) for x in ticks])
        assert np.max(np.abs(et - want)) <= tol
        back = clock.from_et(want)
        want_ticks = np.array([spice.sce2c(SC, float(x)) for x in want])
        assert np.max(np.abs(back - want_ticks) / np.maximum(1.0, want_ticks)) <= 1e-12


def test_ck_attitude_matches_pxform(kernels, spice):
    """T_J2000_SC_BUS.rotation is pxform('SC_BUS', 'J2000', et) == pxform('J2000', 'SC_BUS',
    et).T at 2000 random times inside the interpolation intervals: measured max difference
    6e-13 (≤ 1e-12; the test attitude turns up to 0.5 rad/s, and ET -> ticks rounds the
    instant by ~1e-12 s); and through the TK frames on the bus."""
    g = read_ck(kernels["ck"], sclk=kernels["sclk"], fk=kernels["fk"])
    clock = read_sclk(kernels["sclk"], SC)
    rng = np.random.default_rng(4)
    a, b, c = kernels["a"], kernels["b"], kernels["c"]
    # inside intervals: segment a (with c on top) and the intervals of b
    idx = rng.integers(0, len(b) - 1, 800)
    inside_b = np.isin(idx + 1, np.searchsorted(b, kernels["starts_b"]), invert=True)
    tb = b[idx[inside_b]] + rng.random(inside_b.sum()) * np.diff(b)[idx[inside_b]]
    ta = rng.uniform(a[0], a[-1], 1200)
    starts = [np.searchsorted(x, s) for x, s in ((a, a[[0, 100, 200]]), (b, kernels["starts_b"]),
                                                  (c, kernels["starts_c"]))]
    gap_mid = [(x[k - 1] + x[k]) / 2 for x, ks in zip((a, b, c), starts, strict=True)
               for k in ks[1:]]
    ticks = np.concatenate([ta, tb, a[:5], b[:5], c[:3], gap_mid, [b[-1] + 50.0, 950_000.0]])
    ets = clock.to_et(ticks)
    have = []
    for t in ets:
        try:
            have.append(np.array(spice.pxform("J2000", "SC_BUS", float(t))))
        except sp.utils.exceptions.SpiceyError:
            have.append(None)  # in a gap of a's intervals: no data in CSPICE either
    ok = np.array([h is not None for h in have])
    assert ok.sum() > 1500
    want = np.array([h for h in have if h is not None])
    got = g.relationship("J2000", "SC_BUS", t=ets[ok], per_time=True)
    r = got.as_matrix()[..., :3, :3]
    assert np.max(np.abs(r - np.swapaxes(want, -1, -2))) <= 1e-12
    for frame in ("SC_CAMERA", "SC_ANTENNA", "SC_TRACKER"):
        want_f = np.array([spice.pxform(frame, "J2000", float(t)) for t in ets[ok][:200]])
        got_f = g.relationship("J2000", frame, t=ets[ok][:200]).as_matrix()[..., :3, :3]
        assert np.max(np.abs(got_f - want_f)) <= 1e-12
    # where CSPICE has no pointing, gsv has no data either
    # (an instance time itself may round to a tick just outside its segment in CSPICE's
    # sce2c: such boundary times are left out)
    gaps = ets[~ok & ~np.isin(ticks, np.concatenate([a, b, c]))]
    assert len(gaps) >= 4
    for t in gaps[:20]:
        with pytest.raises(TimelineRangeError):
            g.relationship("J2000", "SC_BUS", t=float(t))


def test_ck_angular_velocity(kernels, spice):
    """The edge's angular velocity: the CK's own, interpolated (ckgpav, tolerance 0) where the
    segment stores it (to 1e-13 rad/s); the interpolation's turn rate elsewhere (finite
    differences)."""
    g = read_ck(kernels["ck"], sclk=kernels["sclk"], fk=kernels["fk"])
    clock = read_sclk(kernels["sclk"], SC)
    c = kernels["c"]
    rng = np.random.default_rng(6)
    i = rng.integers(0, 59, 50)
    ticks = c[i] + rng.random(50) * np.diff(c)[i]
    got = g.relationship("J2000", "SC_BUS", t=clock.to_et(ticks))
    for k, tk in enumerate(ticks):
        cmat, av, _ = spice.ckgpav(INST, float(tk), 0.0, "J2000")
        assert np.allclose(got.angular_velocity[k], av, rtol=0, atol=1e-13)
        assert np.allclose(got.as_matrix()[k, :3, :3], np.array(cmat).T, atol=1e-12)
    b = kernels["b"]
    t_mid = clock.to_et(np.array([(b[3] + b[4]) / 2]))[0]
    h = 1e-3
    r = [g.relationship("J2000", "SC_BUS", t=t_mid + d).as_matrix()[:3, :3] for d in (-h, h)]
    w_fd = Rotation.from_matrix(r[1] @ r[0].T).as_rotvec() / (2 * h)
    w = g.relationship("J2000", "SC_BUS", t=t_mid).angular_velocity
    assert np.allclose(w, w_fd, rtol=1e-6, atol=1e-12)


def test_fk_alone_matches_pxform(tmp_path, spice):
    """read_fk: the three TK specifications against pxform (to 1e-15)."""
    fk = write(tmp_path / "x.tf", FK)
    spice.furnsh(str(fk))
    g = read_fk(fk)
    for rel, frame in (("SC_BUS", "SC_CAMERA"), ("SC_CAMERA", "SC_ANTENNA"),
                       ("SC_BUS", "SC_TRACKER"), ("SC_BUS", "SC_ANTENNA")):
        want = np.array(spice.pxform(frame, rel, 0.0))
        got = g.relationship(rel, frame).as_matrix()[:3, :3]
        assert np.max(np.abs(got - want)) <= 1e-15 * 10
    assert set(g.nodes) == {"SC_BUS", "SC_CAMERA", "SC_ANTENNA", "SC_TRACKER"}


def test_ck_summary_and_without_fk(kernels):
    s = ck_summary(kernels["ck"])
    assert [x.name for x in s] == ["a", "b", "c over a"]
    assert [x.angular_velocity for x in s] == [True, False, True]
    assert all(x.instrument == INST and x.reference == 1 and x.type == 3 for x in s)
    g = read_ck(kernels["ck"], sclk=kernels["sclk"])
    assert set(g.nodes) == {"J2000", str(INST)}


def test_text_kernel_syntax():
    k = parse_text_kernel("x\n\\begindata\nA = ( 1, 2D0\n 3.5d-1 )\nA += 4\nS = 'it''s'\n"
                          "T = @2000-JAN-01T12:00:00\n\\begintext\nB = 1\n")
    assert k.values == {"A": [1.0, 2.0, 0.35, 4.0], "S": ["it's"], "T": [0.0]}
    assert k.lines["A"] == ("<text kernel>", 5)


def test_bad_arguments(kernels):
    with pytest.raises(gsv.ArgumentTypeError, match="sclk"):
        read_ck(kernels["ck"], sclk=None)
    with pytest.raises(gsv.ArgumentTypeError, match="Transform BasisGSV"):
        read_ck(kernels["ck"], sclk=kernels["sclk"], into=gsv.BasisGSV("x", gsv.Offset))
    with pytest.raises(FormatError, match="no clock for spacecraft -5"):
        read_sclk(kernels["sclk"], -5)


def test_bodies_and_frames_in_one_graph(kernels, tmp_path, spice):
    """read_ck(into=read_spk(...), centers=True): the Sun's position relative to the
    spacecraft in camera axes is CSPICE's spkpos('SUN', et, 'SC_CAMERA', 'NONE', '-999')
    (de421 and a type 3 SPK of the spacecraft around the Earth), through EARTH, EARTH
    BARYCENTER and the SSB: measured 1 cm over 1.5e11 m (6e-14: the test attitude turns up to
    0.5 rad/s, and ET's rounding near 1e4 s, 2e-12 s, is 1e-12 rad of it); asserted 5e-13."""
    from test_io_spk import DE421, cheb_segment, write_spk

    clock = read_sclk(kernels["sclk"], SC)
    a = kernels["a"]
    lo, hi = clock.to_et(np.array([a[0], a[-1]]))
    rng = np.random.default_rng(12)
    spk = write_spk(tmp_path / "sc.bsp", [
        cheb_segment(rng, 3, SC, 399, lo - 10.0, hi + 10.0, lo - 10.0, 2_000.0,
                     int(np.ceil((hi - lo + 20.0) / 2_000.0)))])
    spice.furnsh(str(DE421))
    spice.furnsh(str(spk))
    g = gsv.io.read_spk([DE421, spk])
    read_ck(kernels["ck"], sclk=kernels["sclk"], fk=kernels["fk"], into=g, centers=True)
    assert "SC_BUS" in g.nodes and "J2000" not in g.nodes
    ets = clock.to_et(rng.uniform(a[0], a[-1], 300))
    ok, want = [], []
    for t in ets:
        try:
            want.append(np.array(spice.spkpos("SUN", float(t), "SC_CAMERA", "NONE",
                                              str(SC))[0]) * 1000.0)
            ok.append(True)
        except sp.utils.exceptions.SpiceyError:
            ok.append(False)
    got = g.relationship("SC_CAMERA", "SUN", t=ets[np.array(ok)], per_time=True).translation
    assert np.max(np.abs(got - np.array(want))) <= 5e-13 * 1.5e11
    with pytest.raises(gsv.InvalidArgumentError, match="needs an FK"):
        read_ck(kernels["ck"], sclk=kernels["sclk"], centers=True)


def test_ck_type2_matches_pxform_and_ckgpav(tmp_path, spice):
    """A type 2 CK (ckw02: intervals of constant angular velocity, gaps between them) against
    pxform and ckgpav at random times: rotation to 1e-12 (measured 8e-16), angular velocity
    the stored one; gaps have no data in either."""
    rng = np.random.default_rng(21)
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    fk = write(tmp_path / "sc.tf", FK)
    n = 150
    starts = np.cumsum(rng.uniform(500.0, 3000.0, n)) + 1_000.0
    stops = starts + rng.uniform(100.0, 400.0, n)
    quats = random_quats(rng, n)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    avs = rng.normal(size=(n, 3)) * 0.02
    h = sp.ckopn(str(tmp_path / "t2.bc"), "gsv test", 0)
    try:
        sp.ckw02(h, float(starts[0]), float(stops[-1]), INST, "J2000", "type 2", n, starts, stops,
                 quats, avs, np.full(n, 1.0 / 256.0))
    finally:
        sp.ckcls(h)
    ck = tmp_path / "t2.bc"
    for k in (sclk, fk, ck):
        spice.furnsh(str(k))
    g = read_ck(ck, sclk=sclk, fk=fk)
    clock = read_sclk(sclk, SC)
    i = rng.integers(0, n, 400)
    ticks = starts[i] + rng.random(400) * (stops[i] - starts[i])
    et = clock.to_et(ticks)
    got = g.relationship("J2000", "SC_BUS", t=et)
    for k in range(0, 400, 4):
        cmat, av, _ = spice.ckgpav(INST, float(ticks[k]), 0.0, "J2000")
        assert np.max(np.abs(got.as_matrix()[k, :3, :3] - np.array(cmat).T)) <= 1e-12
        assert np.allclose(got.angular_velocity[k], av, rtol=0, atol=1e-15)
    want = np.array([spice.pxform("SC_BUS", "J2000", float(t)) for t in et])
    assert np.max(np.abs(got.as_matrix()[:, :3, :3] - want)) <= 1e-12
    gap = clock.to_et(np.array([(stops[5] + starts[6]) / 2]))[0]
    with pytest.raises(TimelineRangeError):
        g.relationship("J2000", "SC_BUS", t=gap)
    with pytest.raises(sp.utils.exceptions.SpiceyError):
        spice.pxform("SC_BUS", "J2000", float(gap))


CENTER_FK = r"""KPL/FK
\begindata
FRAME_SC_BUS              = -999000
FRAME_-999000_NAME        = 'SC_BUS'
FRAME_-999000_CLASS       = 3
FRAME_-999000_CLASS_ID    = -999000
FRAME_-999000_CENTER      = {center}
CK_-999000_SCLK           = -999
NAIF_BODY_NAME            = ( 'MY PROBE' )
NAIF_BODY_CODE            = ( -999 )
\begintext
"""


@pytest.mark.parametrize("center", ["'EARTH'", "' earth  barycenter '", "'SSB'", "'My Probe'",
                                    "399"])
def test_fk_center_given_by_name(tmp_path, spice, center):
    """FRAME_<id>_CENTER may name the body (SPICE allows it): the id is frinfo's (it was read
    as body 0, the solar system barycentre, for any name); read_ck(centers=True) starts the CK
    edge at that body's node."""
    from gsv.io._fk import frame_table
    from gsv.io._textkernel import read_text_kernel

    fk = write(tmp_path / "c.tf", CENTER_FK.format(center=center))
    spice.furnsh(str(fk))
    want = spice.frinfo(-999000)[0]
    assert frame_table(read_text_kernel(fk))[-999000].center == want
    rng = np.random.default_rng(3)
    ticks = np.arange(1_000.0, 50_000.0, 1_000.0)
    ck = write_ck(tmp_path / "c.bc", [segment(rng, ticks, ticks[:1], av=False)])
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    g = read_ck(ck, sclk=sclk, fk=fk, centers=True)
    assert [(e.frm, e.to) for e in g.edges] == [(gsv.io.naif_name(want), "SC_BUS")]


def test_fk_center_unknown_name(tmp_path):
    """An unknown centre name is a FormatError naming the file, the variable and the name."""
    fk = write(tmp_path / "c.tf", CENTER_FK.format(center="'EARTHH'"))
    with pytest.raises(FormatError, match=r"c\.tf, line 7: FRAME_-999000_CENTER: unknown body "
                                          r"name 'EARTHH'; did you mean 'EARTH'") as info:
        read_fk(fk)
    assert info.value.line == 7


CASE_FK = r"""KPL/FK
\begindata
FRAME_SC_BUS              = -999000
FRAME_-999000_NAME        = ' sc_bus '
FRAME_-999000_CLASS       = 3
FRAME_-999000_CLASS_ID    = -999000
FRAME_-999000_CENTER      = -999
CK_-999000_SCLK           = -999
FRAME_CAM                 = -999100
FRAME_-999100_NAME        = 'Cam'
FRAME_-999100_CLASS       = 4
FRAME_-999100_CLASS_ID    = -999100
FRAME_-999100_CENTER      = -999
TKFRAME_Cam_RELATIVE      = 'Sc_Bus'
TKFRAME_Cam_SPEC          = 'MATRIX'
TKFRAME_Cam_MATRIX        = ( 0 1 0 -1 0 0 0 0 1 )
FRAME_CAM2                = -999200
FRAME_-999200_NAME        = 'CAM2'
FRAME_-999200_CLASS       = 4
FRAME_-999200_CLASS_ID    = -999200
FRAME_-999200_CENTER      = -999
TKFRAME_-999200_RELATIVE  = ' j2000'
TKFRAME_-999200_SPEC      = 'ANGLES'
TKFRAME_-999200_UNITS     = 'DEGREES'
TKFRAME_-999200_AXES      = ( 3, 1, 3 )
TKFRAME_-999200_ANGLES    = ( 10.0, 20.0, 30.0 )
\begintext
"""


def test_frame_names_case_insensitive(tmp_path, spice):
    """Frame names in an FK and the frames a CK refers to are case-insensitive (and blanks
    around them ignored), as in SPICE: 'j2000', 'Sc_Bus' and 'Cam' are the nodes J2000,
    SC_BUS and CAM (they were separate nodes), and the whole chain matches pxform."""
    fk = write(tmp_path / "case.tf", CASE_FK)
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    rng = np.random.default_rng(5)
    ticks = np.arange(1_000.0, 50_000.0, 1_000.0)
    ck = write_ck(tmp_path / "c.bc", [segment(rng, ticks, ticks[:1], av=False, ref="j2000")])
    for k in (fk, sclk, ck):
        spice.furnsh(str(k))
    assert set(read_fk(fk).nodes) == {"SC_BUS", "CAM", "CAM2", "J2000"}
    g = read_ck(ck, sclk=sclk, fk=fk)
    assert set(g.nodes) == {"SC_BUS", "CAM", "CAM2", "J2000"}
    et = read_sclk(sclk, SC).to_et(np.linspace(ticks[0], ticks[-1], 20))
    for frame in ("CAM", "CAM2"):
        want = np.array([spice.pxform(frame, "J2000", float(t)) for t in et])
        got = g.relationship("J2000", frame, t=et).as_matrix()[:, :3, :3]
        assert np.max(np.abs(got - want)) <= 1e-12


def inertial_fk(relatives) -> str:
    out = ["KPL/FK", "\\begindata"]
    for k, rel in enumerate(relatives):
        fid = -999300 - k
        out += [f"FRAME_TK{k} = {fid}", f"FRAME_{fid}_NAME = 'TK{k}'", f"FRAME_{fid}_CLASS = 4",
                f"FRAME_{fid}_CLASS_ID = {fid}", f"FRAME_{fid}_CENTER = -999",
                f"TKFRAME_{fid}_RELATIVE = '{rel}'", f"TKFRAME_{fid}_SPEC = 'ANGLES'",
                f"TKFRAME_{fid}_UNITS = 'DEGREES'", f"TKFRAME_{fid}_AXES = ( 1, 2, 3 )",
                f"TKFRAME_{fid}_ANGLES = ( {10 + k}, {-20 - k}, {30 + 2 * k} )"]
    return "\n".join(out + ["\\begintext", ""])


def test_fk_relative_to_builtin_inertial_frames(tmp_path, spice):
    """TK frames relative to built-in inertial frames other than J2000 join J2000 through
    that frame's constant edge J2000 -> frame (they were dead ends): pxform(TKk, 'J2000') to
    1e-15, and only the frames referred to get an edge, once even when read into twice."""
    rels = ["ECLIPJ2000", "B1950", "galactic", "FK4", "MARSIAU", "DE-118", "J2000"]
    fk = write(tmp_path / "i.tf", inertial_fk(rels))
    spice.furnsh(str(fk))
    g = read_fk(fk)
    assert set(g.nodes) == {f"TK{k}" for k in range(len(rels))} | {
        "J2000", "ECLIPJ2000", "B1950", "GALACTIC", "FK4", "MARSIAU", "DE-118"}
    for k in range(len(rels)):
        got = g.relationship("J2000", f"TK{k}").as_matrix()[:3, :3]
        assert np.max(np.abs(got - np.array(spice.pxform(f"TK{k}", "J2000", 0.0)))) <= 1e-15
    for rel in ("ECLIPJ2000", "B1950", "GALACTIC"):
        got = g.relationship(rel, "J2000").as_matrix()[:3, :3]
        assert np.max(np.abs(got - np.array(spice.pxform("J2000", rel, 0.0)))) <= 1e-15
    n = len(g.edges)
    read_fk(write(tmp_path / "j.tf", inertial_fk(["ECLIPJ2000"]).replace("TK0", "TKX")
                  .replace("-999300", "-999400")), into=g)
    assert len(g.edges) == n + 1


def test_ck_relative_to_eclipj2000(tmp_path, spice):
    """A CK segment referenced to ECLIPJ2000 (and a TK frame on B1950) relates to J2000:
    pxform('SC_BUS', 'J2000') to 1e-12."""
    fk = write(tmp_path / "sc.tf", FK + inertial_fk(["B1950"]))
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    rng = np.random.default_rng(8)
    ticks = np.arange(1_000.0, 50_000.0, 1_000.0)
    ck = write_ck(tmp_path / "e.bc", [segment(rng, ticks, ticks[:1], av=False,
                                              ref="ECLIPJ2000")])
    for k in (fk, sclk, ck):
        spice.furnsh(str(k))
    g = read_ck(ck, sclk=sclk, fk=fk)
    et = read_sclk(sclk, SC).to_et(np.linspace(ticks[0], ticks[-1], 30))
    for frame in ("SC_BUS", "SC_CAMERA", "TK0"):
        want = np.array([spice.pxform(frame, "J2000", float(t)) for t in et])
        got = g.relationship("J2000", frame, t=et).as_matrix()[:, :3, :3]
        assert np.max(np.abs(got - want)) <= 1e-12


def test_ck_unsupported_skip(tmp_path, spice):
    """read_ck(unsupported='skip') leaves segments of types it does not read out (as
    read_spk's option): a kernel with a type 1 segment was unreadable; by default it still
    raises, naming the option."""
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    fk = write(tmp_path / "sc.tf", FK)
    rng = np.random.default_rng(9)
    ticks = np.arange(1_000.0, 50_000.0, 1_000.0)
    path = tmp_path / "mix.bc"
    h = sp.ckopn(str(path), "gsv test", 0)
    try:
        sp.ckw01(h, 60_000.0, 90_000.0, INST - 1, "J2000", False, "type 1", 4,
                 np.array([60_000.0, 70_000.0, 80_000.0, 90_000.0]), random_quats(rng, 4),
                 np.zeros((4, 3)))
        sp.ckw03(h, **segment(rng, ticks, ticks[:1], av=False))
    finally:
        sp.ckcls(h)
    with pytest.raises(FormatError, match=r"CK type 1; supported types: 2, 3 \(pass "
                                          r"unsupported='skip'"):
        read_ck(path, sclk=sclk, fk=fk)
    with pytest.raises(gsv.InvalidArgumentError, match="'raise' or 'skip'"):
        read_ck(path, sclk=sclk, fk=fk, unsupported="ignore")
    seen = []
    g = read_ck(path, sclk=sclk, fk=fk, unsupported="skip",
                progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (2, 2)
    assert str(INST - 1) not in g.nodes
    for k in (sclk, fk, path):
        spice.furnsh(str(k))
    et = read_sclk(sclk, SC).to_et(np.linspace(ticks[0], ticks[-1], 25))
    want = np.array([spice.pxform("SC_BUS", "J2000", float(t)) for t in et])
    got = g.relationship("J2000", "SC_BUS", t=et).as_matrix()[:, :3, :3]
    assert np.max(np.abs(got - want)) <= 1e-12
