"""gsv.io.read_aem / write_aem: quaternion order and direction as AEM 1.0 and 2.0 say, the
contract's rule T_A_B.rotation == Rotation.from_quat([Q1, Q2, Q3, QC]), slerp against scipy's
Slerp, round trips."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

import gsv
from gsv.io._ccsds_time import from_et
from gsv.timelines import ConstantRateRotation

ET0 = 6.4e8


def samples(n=12, seed=0):
    rng = np.random.default_rng(seed)
    times = ET0 + np.concatenate([[0.0], np.cumsum(rng.uniform(5.0, 15.0, n - 1))])
    rot = Rotation.from_rotvec(np.cumsum(rng.normal(size=(n, 3)) * 0.2, axis=0))
    return times, rot


def aem_text(times, rot, *, version="2.0", order="LAST", direction="A2B", kind="QUATERNION",
             extra_meta="", useable=None, frames=("EME2000", "SC_BODY")):
    q = rot.as_quat()  # x y z w
    if direction == "B2A":
        q = rot.inv().as_quat()
    if order == "FIRST":
        q = np.concatenate([q[:, 3:], q[:, :3]], axis=1)
    ep = from_et(times, "TDB")
    lines = [f"CCSDS_AEM_VERS = {version}", "COMMENT attitude by hand",
             "CREATION_DATE = 2020-01-01T00:00:00", "ORIGINATOR = TEST", "", "META_START",
             "COMMENT one segment", "OBJECT_NAME = SC", "OBJECT_ID = 2020-001A",
             "CENTER_NAME = EARTH", f"REF_FRAME_A = {frames[0]}", f"REF_FRAME_B = {frames[1]}"]
    if version == "1.0":
        lines.append(f"ATTITUDE_DIR = {direction}")
    lines += ["TIME_SYSTEM = TDB", f"START_TIME = {ep[0]}", f"STOP_TIME = {ep[-1]}"]
    if useable:
        lines += [f"USEABLE_START_TIME = {from_et(np.array([useable[0]]), 'TDB')[0]}",
                  f"USEABLE_STOP_TIME = {from_et(np.array([useable[1]]), 'TDB')[0]}"]
    lines += [f"ATTITUDE_TYPE = {kind}"]
    if order and version == "1.0":
        lines.append(f"QUATERNION_TYPE = {order}")
    if extra_meta:
        lines.append(extra_meta)
    lines += ["INTERPOLATION_METHOD = LINEAR", "META_STOP", "", "DATA_START"]
    for e, row in zip(ep, q, strict=True):
        more = [0.01, 0.02, 0.03] if kind == "QUATERNION/RATE" else []
        lines.append(e + " " + " ".join(f"{x:.16e}" for x in [*row, *more]))
    lines.append("DATA_STOP")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("time_system", ["TCB", "TCG"])
def test_aem_tcb_and_tcg(tmp_path, time_system):
    """AEM epochs on TCB or TCG (refused before) are the TDB seconds astropy gives (1e-6 s),
    and write_aem writes them back."""
    astropy_time = pytest.importorskip("astropy.time")
    times, rot = samples()
    strings = [s[:26] for s in from_et(times, "TDB", 6)]
    t = astropy_time.Time(strings, format="isot", scale=time_system.lower()).tdb
    expect = ((t.jd1 - 2451545.0) + t.jd2) * 86400.0
    path = tmp_path / "t.aem"
    path.write_text(aem_text(times, rot).replace("TIME_SYSTEM = TDB",
                                                 f"TIME_SYSTEM = {time_system}"))
    g = gsv.io.read_aem(path)
    assert np.max(np.abs(g.segments[0].times - expect)) < 1e-6
    gsv.io.write_aem(tmp_path / "w.aem", g, "EME2000", "SC_BODY", g.segments[0].times,
                     time_system=time_system)
    assert np.array_equal(gsv.io.read_aem(tmp_path / "w.aem").segments[0].times,
                          g.segments[0].times)


def test_aem_2_rotations_follow_the_contract_rule_and_slerp(tmp_path):
    """At the samples T_A_B.rotation is from_quat([Q1, Q2, Q3, QC]) (1e-15); between them
    gsv's slerp equals scipy's Slerp to 1e-12 (measured 4e-16)."""
    times, rot = samples()
    path = tmp_path / "a.aem"
    path.write_text(aem_text(times, rot))
    g = gsv.io.read_aem(path)
    assert isinstance(g, gsv.BasisGSV) and g.version == "2.0"
    assert g.comments == ("attitude by hand",) and g.segments[0].comments == ("one segment",)
    seg = g.segments[0]
    assert (seg.frm, seg.to) == ("EME2000", "SC_BODY") and seg.extra is None
    at = g.relationship("EME2000", "SC_BODY", t=seg.times)
    assert np.allclose(at.rotation.as_matrix(), rot.as_matrix(), atol=1e-15)
    assert np.allclose(at.translation, 0.0)
    q = np.random.default_rng(1).uniform(times[0], times[-1], 200)
    got = g.relationship("EME2000", "SC_BODY", t=q).rotation
    ref = Slerp(seg.times, rot)(q)
    assert np.max(np.abs(got.as_matrix() - ref.as_matrix())) < 1e-12
    back = g.relationship("SC_BODY", "EME2000", t=q[:5]).rotation
    assert np.allclose(back.as_matrix(), ref[:5].inv().as_matrix(), atol=1e-12)


@pytest.mark.parametrize(("order", "direction"), [("FIRST", "A2B"), ("LAST", "A2B"),
                                                  ("FIRST", "B2A"), ("LAST", "B2A")])
def test_aem_1_quaternion_order_and_direction(tmp_path, order, direction):
    """The same attitude written four ways (QC first or last; the quaternion of A -> B or of
    B -> A) is the same relationship; the edge runs as ATTITUDE_DIR says."""
    times, rot = samples(seed=2)
    path = tmp_path / "b.aem"
    path.write_text(aem_text(times, rot, version="1.0", order=order, direction=direction))
    g = gsv.io.read_aem(path)
    seg = g.segments[0]
    expect = ("EME2000", "SC_BODY") if direction == "A2B" else ("SC_BODY", "EME2000")
    assert (seg.frm, seg.to) == expect and len(g.edges) == 1
    edge = g.edges[0]
    assert (edge.frm, edge.to) == expect
    # the contract's rule on the stored edge
    stored = edge.source.at(seg.times).rotation
    assert np.allclose(stored.as_quat(canonical=True),
                       Rotation.from_quat(seg.quaternions).as_quat(canonical=True), atol=1e-15)
    got = g.relationship("EME2000", "SC_BODY", t=seg.times).rotation
    assert np.allclose(got.as_matrix(), rot.as_matrix(), atol=1e-14)


def test_aem_2_honours_attitude_dir_and_quaternion_type_when_given(tmp_path):
    """Some AEM 2.0 writers keep ATTITUDE_DIR and QUATERNION_TYPE: they are honoured."""
    times, rot = samples(seed=5)
    text = aem_text(times, rot, direction="B2A", order="FIRST").replace(
        "ATTITUDE_TYPE = QUATERNION", "ATTITUDE_DIR = B2A\nQUATERNION_TYPE = FIRST\n"
        "ATTITUDE_TYPE = QUATERNION")
    path = tmp_path / "v2.aem"
    path.write_text(text)
    g = gsv.io.read_aem(path)
    assert (g.edges[0].frm, g.edges[0].to) == ("SC_BODY", "EME2000")
    got = g.relationship("EME2000", "SC_BODY", t=times).rotation
    assert np.allclose(got.as_matrix(), rot.as_matrix(), atol=1e-14)


def test_aem_1_without_quaternion_type_is_refused(tmp_path):
    times, rot = samples()
    path = tmp_path / "c.aem"
    path.write_text(aem_text(times, rot, version="1.0", order=None))
    with pytest.raises(gsv.io.FormatError, match="QUATERNION_TYPE"):
        gsv.io.read_aem(path)


def test_rate_columns_kept_and_useable_window_is_the_coverage(tmp_path):
    times, rot = samples(seed=3)
    path = tmp_path / "d.aem"
    path.write_text(aem_text(times, rot, kind="QUATERNION/RATE",
                             useable=(times[1] + 0.5, times[-2] - 0.5)))
    g = gsv.io.read_aem(path)
    seg = g.segments[0]
    assert seg.extra.shape == (12, 3) and np.allclose(seg.extra[:, 2], 0.03)
    assert g.edges[0].source.coverage == pytest.approx((times[1] + 0.5, times[-2] - 0.5),
                                                       abs=1e-6)
    with pytest.raises(gsv.TimelineRangeError):
        g.relationship("EME2000", "SC_BODY", t=times[0])
    g.relationship("EME2000", "SC_BODY", t=times[1] + 0.5)


@pytest.mark.parametrize("order", ["FIRST", "LAST"])
def test_quaternion_derivative_gives_the_angular_velocity(tmp_path, order):
    """A spin written as QUATERNION/DERIVATIVE (dq/dt = w/2 ⊗ q, exact): the samples
    carry the spin's angular velocity (measured 4e-17 rad/s), and with INTERPOLATION_METHOD =
    HERMITE (cubic Hermite on the rotation) it follows the spin between samples (6e-16 rad)."""
    w = np.array([0.01, -0.02, 0.05])
    spin = ConstantRateRotation(Rotation.from_euler("xyz", [10, 20, 30], degrees=True), w, ET0)
    times = ET0 + np.arange(0.0, 30.0, 2.0)
    q = spin.at(times).rotation.as_quat()
    qd = 0.5 * np.array([_hamilton([*w, 0.0], qq) for qq in q])  # dq/dt = w/2 (x) q, exact
    if order == "FIRST":
        q, qd = np.roll(q, 1, axis=1), np.roll(qd, 1, axis=1)
    ep = from_et(times, "TDB")
    lines = ["CCSDS_AEM_VERS = 1.0", "CREATION_DATE = 2020-01-01T00:00:00", "ORIGINATOR = T",
             "META_START", "OBJECT_NAME = SC", "OBJECT_ID = 1", "REF_FRAME_A = J2000",
             "REF_FRAME_B = BODY", "ATTITUDE_DIR = A2B", "TIME_SYSTEM = TDB",
             f"START_TIME = {ep[0]}", f"STOP_TIME = {ep[-1]}",
             "ATTITUDE_TYPE = QUATERNION/DERIVATIVE", f"QUATERNION_TYPE = {order}",
             "INTERPOLATION_METHOD = HERMITE", "INTERPOLATION_DEGREE = 3", "META_STOP",
             "DATA_START"]
    lines += [e + " " + " ".join(f"{x:.16e}" for x in [*a, *b])
              for e, a, b in zip(ep, q, qd, strict=True)]
    lines.append("DATA_STOP")
    path = tmp_path / "qd.aem"
    path.write_text("\n".join(lines) + "\n")
    g = gsv.io.read_aem(path)
    at = g.relationship("J2000", "BODY", t=times)
    assert np.max(np.abs(at.angular_velocity - w)) < 1e-15
    mid = times[:-1] + 0.7
    got = g.relationship("J2000", "BODY", t=mid).rotation
    assert np.max((got * spin.at(mid).rotation.inv()).magnitude()) < 1e-12


def _hamilton(a, b):
    """Hamilton product of scalar-last quaternions."""
    av, aw, bv, bw = np.asarray(a[:3]), a[3], np.asarray(b[:3]), b[3]
    return np.array([*(aw * bv + bw * av + np.cross(av, bv)), aw * bw - av @ bv])


@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_write_then_read_round_trips(tmp_path, version):
    """A spinning body (ConstantRateRotation) sampled every 0.5 s, written and read back: the
    same rotations at the samples (measured 2.5e-16 rad) and between them, where slerp is exact
    for a constant angular velocity (measured 6.5e-16 rad); bounds 1e-14 and 1e-12."""
    spin = ConstantRateRotation(Rotation.from_euler("xyz", [10, 20, 30], degrees=True),
                                [0.01, -0.02, 0.05], ET0)
    g = gsv.BasisGSV("att", gsv.Transform)
    g.add_edge("J2000", "BODY", spin)
    times = ET0 + np.arange(0.0, 60.0, 0.5)
    path = tmp_path / "w.aem"
    gsv.io.write_aem(path, g, "J2000", "BODY", times, version=version, comments=["spin"])
    back = gsv.io.read_aem(path)
    assert back.version == version and back.comments == ("spin",)
    want = spin.at(times).rotation
    got = back.relationship("J2000", "BODY", t=times).rotation
    assert np.max((got * want.inv()).magnitude()) < 1e-14
    q = times[:-1] + 0.25
    mid = back.relationship("J2000", "BODY", t=q).rotation
    assert np.max((mid * spin.at(q).rotation.inv()).magnitude()) < 1e-12


def test_segments_join_and_two_directions_of_one_pair_are_refused(tmp_path):
    t1, r1 = samples(seed=4)
    t2 = t1 + (t1[-1] - t1[0])
    a = aem_text(t1, r1)
    b = aem_text(t2, r1).split("\n", 5)[5]
    path = tmp_path / "j.aem"
    path.write_text(a + b)
    g = gsv.io.read_aem(path)
    assert len(g.segments) == 2 and len(g.edges) == 1
    assert g.edges[0].source.coverage == (pytest.approx(t1[0]), pytest.approx(t2[-1]))
    c = aem_text(t2, r1, frames=("SC_BODY", "EME2000")).split("\n", 5)[5]
    path.write_text(a + c)
    with pytest.raises(gsv.io.FormatError, match="one direction per pair") as info:
        gsv.io.read_aem(path)
    assert info.value.line is not None


@pytest.mark.parametrize(("kw", "error", "match"), [
    ({"times": [ET0, ET0 - 1.0]}, gsv.InvalidArgumentError, "strictly increasing"),
    ({"version": "3.0"}, gsv.InvalidArgumentError, "1.0, 2.0"),
    ({"time_system": "UT1"}, gsv.InvalidArgumentError, "TDB"),
    ({"digits": 12}, gsv.InvalidArgumentError, "digits"),
])
def test_write_aem_refuses_bad_arguments(tmp_path, kw, error, match):
    g = gsv.BasisGSV("att", gsv.Transform)
    g.add_edge("A", "B", gsv.Transform.identity())
    args = {"times": [ET0, ET0 + 1.0]}
    args.update(kw)
    path = tmp_path / "bad.aem"
    with pytest.raises(error, match=match):
        gsv.io.write_aem(path, g, "A", "B", args.pop("times"), **args)
    assert not path.exists()


def test_an_aem_in_xml_says_only_kvn_is_read(tmp_path):
    """An AEM in NDM/XML failed with "expected the first line to be 'CCSDS_AEM_VERS = ...'",
    which did not say that XML is the problem; it now does."""
    path = tmp_path / "att.aem"
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<aem id="CCSDS_AEM_VERS" '
                    'version="2.0"></aem>\n')
    with pytest.raises(gsv.io.FormatError, match="an XML message: this reader takes the KVN"):
        gsv.io.read_aem(path)
