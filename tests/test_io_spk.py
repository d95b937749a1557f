"""gsv.io.read_spk against jplephem (JPL's de421.bsp from skyfield-data) and CSPICE (spiceypy):
kernels written by spiceypy (types 2, 3, several segments, overlapping, several files, another
inertial frame, both byte orders) read by both; NAIF's body table against bodc2n / bodn2c."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
import pytest
import skyfield_data
import spiceypy as sp
from jplephem.spk import SPK

import gsv
from gsv.errors import ArgumentTypeError, InvalidArgumentError, TimelineRangeError
from gsv.io import naif_id, naif_name, read_spk, spk_summary

DE421 = Path(skyfield_data.__file__).parent / "data" / "de421.bsp"
DAY = 86400.0


@pytest.fixture
def spice():
    """spiceypy with an empty kernel pool before and after the test."""
    sp.kclear()
    yield sp
    sp.kclear()


def exact_times(rng: np.random.Generator, lo: float, hi: float, n: int) -> np.ndarray:
    """Random ET in [lo, hi] on a 675 s grid (ET / 86400 exact: jplephem's days and gsv's
    seconds then mean the same instant, with no rounding of the time between the two)."""
    k = rng.integers(int(np.ceil(lo / 675.0)), int(np.floor(hi / 675.0)), size=n)
    return k * 675.0


# ---------------------------------------------------------------------------- de421
def test_de421_every_segment_matches_jplephem():
    """All 15 segments of de421 at 20 000 random times each against jplephem: measured max
    relative errors 7.5e-16 (position; 2 mm at Pluto's 7e12 m) and 9.3e-16 (velocity, the
    series' derivative); asserted at 5e-15."""
    g = read_spk(DE421)
    k = SPK.open(str(DE421))
    rng = np.random.default_rng(421)
    try:
        for seg in k.segments:
            lo, hi = (seg.start_jd - 2451545.0) * DAY, (seg.end_jd - 2451545.0) * DAY
            et = exact_times(rng, lo, hi, 20_000)
            p, v = seg.compute_and_differentiate(2451545.0, et / DAY)
            t = g.relationship(naif_name(seg.center), naif_name(seg.target), t=et)
            scale = np.max(np.abs(p)) * 1000.0
            assert np.max(np.abs(t.translation - p.T * 1000.0)) <= 5e-15 * scale
            vscale = np.max(np.abs(v)) * 1000.0 / DAY
            assert np.max(np.abs(t.velocity - v.T * 1000.0 / DAY)) <= 5e-15 * vscale
            assert np.allclose(t.as_matrix()[..., :3, :3], np.eye(3), rtol=0, atol=0)
    finally:
        k.close()


def test_de421_derived_pairs_match_spkezr(spice):
    """Pairs through the barycentres against CSPICE's spkezr (aberration NONE, J2000) at 300
    times: measured max error 1.2e-4 m (3e-16 of the Earth–Mars distance, 8e-16 of the
    Moon–Sun one), 3e-11 m/s in velocity."""
    g = read_spk(DE421)
    spice.furnsh(str(DE421))
    rng = np.random.default_rng(7)
    lo, hi = spice.spkcov(str(DE421), 399)[0], spice.spkcov(str(DE421), 399)[1]
    et = rng.uniform(lo, hi, 300)
    for frm, to in [("EARTH", "MARS BARYCENTER"), ("MOON", "SUN"), ("MARS", "EARTH"),
                    ("VENUS", "MOON"), ("SOLAR SYSTEM BARYCENTER", "EARTH")]:
        want = np.array([spice.spkezr(to, x, "J2000", "NONE", frm)[0] for x in et]) * 1000.0
        got = g.relationship(frm, to, t=et)
        dist = np.max(np.linalg.norm(want[:, :3], axis=1))
        assert np.max(np.abs(got.translation - want[:, :3])) <= 2e-15 * dist
        assert np.max(np.abs(got.velocity - want[:, 3:])) <= 1e-9
        # one time at a time: the same answer as in the batch
        one = g.relationship(frm, to, t=float(et[0]))
        assert np.allclose(one.translation, got.translation[0], rtol=1e-15, atol=1e-9)


def test_de421_batch_of_100000_times():
    """A batch of 100 000 times is one value of batch shape (100000,), equal to answers at
    slices of it (to 1e-9 m)."""
    g = read_spk(DE421)
    et = np.linspace(-3.0e9, 1.5e9, 100_000)
    t = g.relationship("EARTH", "MARS BARYCENTER", t=et)
    assert t.shape == (100_000,)
    part = g.relationship("EARTH", "MARS BARYCENTER", t=et[::997])
    assert np.max(np.abs(t.translation[::997] - part.translation)) <= 1e-9 * 4e11


def test_de421_opens_lazily():
    """Opening maps the file: the coefficient arrays are views of the mapping, not copies."""
    g = read_spk(DE421)
    edge = next(e for e in g.edges if e.to == "EARTH")
    cheb = edge.source.pieces[0]
    assert not cheb.coefficients.flags.owndata and not cheb.coefficients.flags.writeable
    base = cheb.coefficients
    while isinstance(base, np.ndarray) and base.base is not None:
        base = base.base
    assert not isinstance(base, np.ndarray)  # the mmap itself
    assert cheb.coefficients.shape[1:] == (13, 3)


def test_de421_nodes_and_summary():
    g = read_spk(DE421)
    assert {"SOLAR SYSTEM BARYCENTER", "EARTH BARYCENTER", "EARTH", "MOON", "SUN",
            "MARS BARYCENTER", "PLUTO BARYCENTER", "MERCURY"} <= set(g.nodes)
    assert len(g.edges) == 15
    s = spk_summary(DE421)
    k = SPK.open(str(DE421))
    try:
        assert [(x.center, x.target, x.frame, x.type) for x in s] == [
            (seg.center, seg.target, seg.frame, seg.data_type) for seg in k.segments]
        for x, seg in zip(s, k.segments, strict=True):
            assert x.start == pytest.approx((seg.start_jd - 2451545.0) * DAY, abs=1e-3)
    finally:
        k.close()
    text = str(s)
    assert "EARTH (399)" in text and "EARTH BARYCENTER (3)" in text and "1899-07-29" in text
    with pytest.raises(TimelineRangeError):
        g.relationship("EARTH", "MOON", t=s[0].end + 1.0)


def test_progress_is_called():
    calls = []
    read_spk(DE421, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (15, 15) and 1 <= len(calls) <= 100
    assert all(a <= b for (a, _), (b, _) in itertools.pairwise(calls))


# ---------------------------------------------------------------------------- NAIF table
def test_body_table_matches_bodc2n_and_bodn2c(spice):
    """Every entry of the built-in table: its name is bodc2n's, its synonyms bodn2c's."""
    from gsv.io._naif import _BODIES

    assert len(_BODIES) > 300
    for i, names in _BODIES.items():
        assert naif_name(i) == spice.bodc2n(i)
        for n in names:
            assert naif_id(n) == spice.bodn2c(n) == i
    assert naif_id("  earth   barycenter ") == 3 == naif_id("emb")
    assert naif_id("SSB") == 0 and naif_id("-82") == -82
    assert naif_name(-123456) == "-123456"
    with pytest.raises(InvalidArgumentError, match="did you mean 'EARTH'"):
        naif_id("EARHT")
    with pytest.raises(ArgumentTypeError):
        naif_name("399")


# ---------------------------------------------------------------------------- written kernels
def cheb_records(rng: np.random.Generator, n: int, deg: int, comps: int) -> np.ndarray:
    """n records of (deg + 1) coefficients for each of ``comps`` components (km, km/s),
    decaying like a smooth ephemeris."""
    decay = 0.5 ** np.arange(deg + 1)
    return (rng.normal(size=(n, comps, deg + 1)) * decay * 1e4).reshape(n, -1)


def write_spk(path: Path, segments) -> Path:
    """Write an SPK with spiceypy; ``segments``: (writer, kwargs) in file order."""
    h = sp.spkopn(str(path), "gsv test", 0)
    try:
        for kind, kw in segments:
            getattr(sp, f"spkw{kind:02d}")(h, **kw)
    finally:
        sp.spkcls(h)
    return path


def cheb_segment(rng, kind, body, center, first, last, btime, intlen, n, deg=7, frame="J2000",
                 segid="seg"):
    comps = 3 if kind == 2 else 6
    return kind, dict(body=body, center=center, inframe=frame, first=first, last=last,
                      segid=segid, intlen=intlen, n=n, polydg=deg,
                      cdata=cheb_records(rng, n, deg, comps).ravel(), btime=btime)


def spice_states(target: int, center: int, et: np.ndarray, frame: str = "J2000") -> np.ndarray:
    return np.array([sp.spkgeo(target, x, frame, center)[0] for x in et]) * 1000.0


def assert_states(g, center: int, target: int, et: np.ndarray, *, rel: float = 1e-14) -> None:
    want = spice_states(target, center, et)
    got = g.relationship(naif_name(center), naif_name(target), t=et)
    scale = np.max(np.abs(want[:, :3]))
    assert np.max(np.abs(got.translation - want[:, :3])) <= rel * scale
    vscale = np.max(np.abs(want[:, 3:]))
    assert np.max(np.abs(got.velocity - want[:, 3:])) <= rel * vscale * 10


@pytest.mark.parametrize("kind", [2, 3])
def test_written_chebyshev_kernel_both_directions(tmp_path, spice, kind):
    """A type 2 or 3 kernel written by spkw02/spkw03 for a spacecraft around Mars: gsv and
    spkgeo agree to 1e-14 relative (measured 3e-16), in both directions of the query."""
    rng = np.random.default_rng(kind)
    path = write_spk(tmp_path / "a.bsp", [
        cheb_segment(rng, kind, -777, 499, 100.0, 9_000.0, 0.0, 1_000.0, 9),
        cheb_segment(rng, kind, 499, 4, 0.0, 9_000.0, 0.0, 3_000.0, 3),
    ])
    spice.furnsh(str(path))
    g = read_spk(path)
    et = rng.uniform(100.0, 9_000.0, 200)
    assert_states(g, 499, -777, et)
    assert_states(g, -777, 4, et)
    assert_states(g, 4, -777, et)
    assert "-777" in g.nodes


def test_overlapping_segments_later_wins(tmp_path, spice):
    """Three overlapping segments of one body in one file and a fourth in a later file: at
    every time the later-loaded segment whose window holds it answers, as in CSPICE; the
    windows' ends themselves included."""
    rng = np.random.default_rng(3)
    a = write_spk(tmp_path / "a.bsp", [
        cheb_segment(rng, 2, -555, 10, 0.0, 10_000.0, 0.0, 2_000.0, 5, segid="wide"),
        cheb_segment(rng, 3, -555, 10, 2_000.0, 4_000.0, 1_500.0, 500.0, 6, segid="inner"),
        cheb_segment(rng, 2, -555, 10, 3_000.0, 6_000.0, 3_000.0, 1_000.0, 3, segid="late"),
    ])
    b = write_spk(tmp_path / "b.bsp", [
        cheb_segment(rng, 2, -555, 10, 5_500.0, 7_000.0, 5_000.0, 1_000.0, 2, segid="b"),
    ])
    spice.furnsh(str(a))
    spice.furnsh(str(b))
    g = read_spk([a, b])
    edges = [e for e in g.edges if e.to == "-555"]
    assert len(edges) == 1
    ends = np.array([0.0, 2_000.0, 3_000.0, 4_000.0, 5_500.0, 6_000.0, 7_000.0, 10_000.0])
    et = np.concatenate([rng.uniform(0.0, 10_000.0, 400), ends, np.nextafter(ends, -1)[1:],
                         np.nextafter(ends, 2e4)[:-1]])
    assert_states(g, 10, -555, et)
    # files in the other order: b first, a loaded last
    spice.kclear()
    spice.furnsh(str(b))
    spice.furnsh(str(a))
    assert_states(read_spk([b, a]), 10, -555, et)
    # into=: a graph read earlier takes the later kernel's segments on top
    g2 = read_spk(b)
    assert read_spk(a, into=g2) is g2
    assert len([e for e in g2.edges if e.to == "-555"]) == 1
    assert_states(g2, 10, -555, et)


def test_target_with_two_centers_per_time(tmp_path, spice):
    """The same body relative to the Earth in one segment and to the Sun in a later one: SPICE
    takes, at each time, the later segment that covers it; gsv gives each center an edge with
    data only where its segments win, so a per_time query follows SPICE."""
    rng = np.random.default_rng(5)
    path = write_spk(tmp_path / "c.bsp", [
        cheb_segment(rng, 2, 399, 3, 0.0, 10_000.0, 0.0, 5_000.0, 2, segid="earth"),
        cheb_segment(rng, 2, 10, 3, 0.0, 10_000.0, 0.0, 5_000.0, 2, segid="sun"),
        cheb_segment(rng, 2, -999, 399, 0.0, 10_000.0, 0.0, 1_000.0, 10, segid="near earth"),
        cheb_segment(rng, 2, -999, 10, 4_000.0, 6_000.0, 4_000.0, 1_000.0, 2, segid="near sun"),
    ])
    spice.furnsh(str(path))
    g = read_spk(path)
    assert len([e for e in g.edges if e.to == "-999"]) == 2
    et = np.sort(rng.uniform(0.0, 10_000.0, 300))
    want = spice_states(-999, 3, et)
    got = g.relationship("EARTH BARYCENTER", "-999", t=et, per_time=True)
    assert np.max(np.abs(got.translation - want[:, :3])) <= 1e-14 * np.max(np.abs(want))
    near_earth = next(e for e in g.edges if e.to == "-999" and e.frm == "EARTH")
    with pytest.raises(TimelineRangeError, match="takes priority"):
        near_earth.source.at(5_000.0)
    assert near_earth.source.covers([3_000.0, 5_000.0, 7_000.0]).tolist() == [True, False, True]


def test_other_inertial_frame(tmp_path, spice):
    """A segment in ECLIPJ2000 (and one in B1950) is rotated into J2000 as spkgeo does."""
    rng = np.random.default_rng(8)
    path = write_spk(tmp_path / "e.bsp", [
        cheb_segment(rng, 3, -333, 10, 0.0, 4_000.0, 0.0, 1_000.0, 4, frame="ECLIPJ2000"),
        cheb_segment(rng, 2, -444, 10, 0.0, 4_000.0, 0.0, 1_000.0, 4, frame="B1950"),
    ])
    spice.furnsh(str(path))
    g = read_spk(path)
    et = rng.uniform(0.0, 4_000.0, 100)
    assert_states(g, 10, -333, et)
    assert_states(g, 10, -444, et)


def big_endian_copy(src: Path, dst: Path) -> Path:
    """The same DAF written BIG-IEEE: every int and double of the file record, summary records
    and data byte-swapped, names and comments kept (what a big-endian machine writes)."""
    raw = bytearray(src.read_bytes())
    nd, ni = np.frombuffer(raw, "<i4", 2, 8)
    fward = int(np.frombuffer(raw, "<i4", 1, 76)[0])
    out = bytearray(raw)
    out[8:16] = np.frombuffer(raw, "<i4", 2, 8).astype(">i4").tobytes()
    out[76:88] = np.frombuffer(raw, "<i4", 3, 76).astype(">i4").tobytes()
    out[88:96] = b"BIG-IEEE"
    summary_records, rec = set(), fward
    ss = nd + (ni + 1) // 2
    while rec:
        summary_records.add(rec)
        off = (rec - 1) * 1024
        head = np.frombuffer(raw, "<f8", 3, off)
        out[off : off + 24] = head.astype(">f8").tobytes()
        for k in range(int(head[2])):
            o = off + 24 + 8 * ss * k
            out[o : o + 8 * nd] = np.frombuffer(raw, "<f8", nd, o).astype(">f8").tobytes()
            o2 = o + 8 * nd
            out[o2 : o2 + 4 * ni] = np.frombuffer(raw, "<i4", ni, o2).astype(">i4").tobytes()
        rec = int(head[0])
    names = {r + 1 for r in summary_records}
    for r in range(fward, len(raw) // 1024 + 1):
        if r not in summary_records and r not in names:
            off = (r - 1) * 1024
            out[off : off + 1024] = np.frombuffer(raw, "<f8", 128, off).astype(">f8").tobytes()
    dst.write_bytes(bytes(out))
    return dst


def test_big_endian_file(tmp_path, spice):
    """A BIG-IEEE copy of a kernel reads as the original (and as jplephem reads it)."""
    rng = np.random.default_rng(9)
    little = write_spk(tmp_path / "l.bsp", [
        cheb_segment(rng, 2, -1777, 10, 0.0, 8_000.0, 0.0, 1_000.0, 8),
        cheb_segment(rng, 3, 10, 0, 0.0, 8_000.0, 0.0, 4_000.0, 2),
    ])
    big = big_endian_copy(little, tmp_path / "b.bsp")
    et = exact_times(rng, 0.0, 8_000.0, 300)
    a = read_spk(little).relationship("SOLAR SYSTEM BARYCENTER", "-1777", t=et)
    b = read_spk(big).relationship("SOLAR SYSTEM BARYCENTER", "-1777", t=et)
    assert np.allclose(a.translation, b.translation, rtol=1e-15, atol=0)
    k = SPK.open(str(big))
    try:
        p = k[10, -1777].compute(2451545.0, et / DAY)
        direct = read_spk(big).relationship("SUN", "-1777", t=et)
        assert np.max(np.abs(direct.translation - p.T * 1000)) <= 1e-14 * np.max(np.abs(p)) * 1e3
    finally:
        k.close()


def test_bad_arguments(tmp_path):
    with pytest.raises(ArgumentTypeError, match="path"):
        read_spk(42)
    with pytest.raises(ArgumentTypeError, match="path"):
        read_spk([])
    with pytest.raises(InvalidArgumentError, match="'raise' or 'skip'"):
        read_spk(DE421, unsupported="ignore")
    with pytest.raises(ArgumentTypeError, match="Transform BasisGSV"):
        read_spk(DE421, into=gsv.BasisGSV("o", gsv.Offset))
    with pytest.raises(FileNotFoundError):
        read_spk(tmp_path / "missing.bsp")
    assert os.path.exists(DE421)


def test_chebyshev_views_without_copy():
    """ChebyshevTimeline(copy=False) keeps the caller's float64 array (either byte order) as a
    read-only view and answers as the copying constructor does; other inputs are refused."""
    from gsv.timelines import ChebyshevTimeline

    rng = np.random.default_rng(3)
    c = rng.normal(size=(4, 6, 3))
    big = c.astype(">f8")
    a = ChebyshevTimeline(gsv.Transform, 0.0, 10.0, c)
    b = ChebyshevTimeline(gsv.Transform, 0.0, 10.0, big, copy=False)
    assert np.shares_memory(b.coefficients, big) and not b.coefficients.flags.writeable
    t = np.linspace(0.0, 40.0, 101)
    assert np.allclose(a.at(t).translation, b.at(t).translation, rtol=1e-15, atol=0)
    with pytest.raises(ArgumentTypeError, match="copy=False takes a float64 numpy array"):
        ChebyshevTimeline(gsv.Transform, 0.0, 10.0, c.tolist(), copy=False)


def test_kernel_comments(tmp_path):
    """The comment area as CSPICE's dafac wrote it (and de421's own)."""
    rng = np.random.default_rng(4)
    path = write_spk(tmp_path / "c.bsp", [cheb_segment(rng, 2, -777, 10, 0.0, 100.0, 0.0,
                                                       100.0, 1)])
    h = sp.dafopw(str(path))
    sp.dafac(h, ["first line", "", "third line, 'quoted'"])
    sp.dafcls(h)
    assert gsv.io.kernel_comments(path) == "first line\n\nthird line, 'quoted'"
    assert read_spk(path).relationship("SUN", "-777", t=50.0).shape == ()
    assert gsv.io.kernel_comments(DE421).startswith("; de421.bsp LOG FILE\n")


# ---------------------------------------------------------------------------- types 8, 9, 12, 13
def discrete_segment(rng, kind, body, center, epochs, degree, first=None, last=None,
                     segid="states"):
    """A spacecraft-like orbit sampled at ``epochs`` (km, km/s) for spkw08/09/12/13."""
    w = 2 * np.pi / 5_400.0
    t = np.asarray(epochs, dtype=float)
    r = 7_000.0 + rng.normal() * 10
    pos = np.stack([r * np.cos(w * t), r * np.sin(w * t), 50.0 * np.sin(3 * w * t)], axis=1)
    vel = np.stack([-r * w * np.sin(w * t), r * w * np.cos(w * t),
                    150.0 * w * np.cos(3 * w * t)], axis=1)
    states = np.ascontiguousarray(np.hstack([pos, vel]) + rng.normal(size=(len(t), 6)) * 1e-3)
    kw = dict(body=body, center=center, inframe="J2000",
              first=float(t[0] if first is None else first),
              last=float(t[-1] if last is None else last), segid=segid, degree=degree,
              n=len(t), states=states)
    if kind in (8, 12):
        kw.update({"epoch1" if kind == 8 else "epoch0": float(t[0]), "step": float(t[1] - t[0])})
    else:
        kw.update(epochs=t)
    return kind, kw


@pytest.mark.parametrize(("kind", "degree"), [(8, 7), (9, 5), (9, 8), (12, 7), (13, 3),
                                              (13, 9)])
def test_discrete_state_kernels_match_spkgeo(tmp_path, spice, kind, degree):
    """Types 8 and 9 (Lagrange) and 12 and 13 (Hermite), even and odd windows, written by
    spkw08/09/12/13 and read by both: positions to 1e-13 relative (measured 3e-15 at most),
    velocities to 1e-11 relative (measured 2e-15 Lagrange, 1e-13 Hermite derivatives), at
    random times and at the samples themselves, in both directions of the query."""
    rng = np.random.default_rng(kind * 100 + degree)
    if kind in (8, 12):
        epochs = 100.0 + 60.0 * np.arange(120)
    else:
        epochs = np.cumsum(rng.uniform(20.0, 90.0, 150))
    path = write_spk(tmp_path / "d.bsp", [discrete_segment(rng, kind, -777, 399, epochs,
                                                           degree)])
    spice.furnsh(str(path))
    g = read_spk(path)
    et = np.concatenate([rng.uniform(epochs[0], epochs[-1], 300), epochs[:4], epochs[-3:]])
    want = spice_states(-777, 399, et)
    got = g.relationship("EARTH", "-777", t=et)
    scale = np.max(np.abs(want[:, :3]))
    assert np.max(np.abs(got.translation - want[:, :3])) <= 1e-13 * scale
    assert np.max(np.abs(got.velocity - want[:, 3:])) <= 1e-11 * np.max(np.abs(want[:, 3:]))
    back = g.relationship("-777", "EARTH", t=et)
    assert np.max(np.abs(back.translation + want[:, :3])) <= 1e-13 * scale


def two_body_states(rng, epochs, gm, a=7_000.0, e=0.1):
    """Noisy states (km, km/s) of an elliptical orbit at ``epochs``: no conic passes through
    two of them, so the blend between them is what is tested."""
    n_mean = np.sqrt(gm / a**3)
    M = n_mean * np.asarray(epochs)
    E = M.copy()
    for _ in range(30):
        E = E - (E - e * np.sin(E) - M) / (1 - e * np.cos(E))
    b = a * np.sqrt(1 - e * e)
    pos = np.stack([a * (np.cos(E) - e), b * np.sin(E), 0.3 * a * np.sin(E)], axis=1)
    edot = n_mean / (1 - e * np.cos(E))
    vel = np.stack([-a * np.sin(E) * edot, b * np.cos(E) * edot, 0.3 * a * np.cos(E) * edot],
                   axis=1)
    return np.ascontiguousarray(np.hstack([pos + rng.normal(size=pos.shape),
                                           vel + rng.normal(size=vel.shape) * 1e-3]))


@pytest.mark.parametrize(("n", "frame", "beyond"), [(1, "J2000", 600.0), (7, "J2000", 0.0),
                                                    (250, "J2000", 3_000.0),
                                                    (40, "ECLIPJ2000", 100.0)])
def test_type5_two_body_states_match_spkgeo(tmp_path, spice, n, frame, beyond):
    """SPK type 5 (spkw05: discrete states, each propagated on its conic and blended with
    CSPICE's cosine weights), a window reaching past the first and last states (propagated
    alone there), one state only, more than 100 states (the epoch directory), a segment in
    ECLIPJ2000: against spkgeo, positions to 1e-13 relative, velocities to 1e-12 (measured
    1.4e-15 and 3.5e-15 at most), at the states themselves too, both directions of the
    query."""
    rng = np.random.default_rng(n)
    gm = 398_600.4418
    epochs = 1_000.0 + np.cumsum(rng.uniform(60.0, 900.0, n))
    first, last = float(epochs[0]) - beyond, float(epochs[-1]) + beyond
    path = write_spk(tmp_path / "t5.bsp", [(5, dict(
        body=-777, center=399, inframe=frame, first=first, last=last, segid="two-body",
        gm=gm, n=n, states=two_body_states(rng, epochs, gm), epochs=epochs))])
    spice.furnsh(str(path))
    g = read_spk(path)
    et = np.concatenate([rng.uniform(first, last, 400), epochs[:3], epochs[-3:],
                         [first, last]])
    want = spice_states(-777, 399, et)
    got = g.relationship("EARTH", "-777", t=et)
    scale = np.max(np.abs(want[:, :3]))
    assert np.max(np.abs(got.translation - want[:, :3])) <= 1e-13 * scale
    assert np.max(np.abs(got.velocity - want[:, 3:])) <= 1e-12 * np.max(np.abs(want[:, 3:]))
    back = g.relationship("-777", "EARTH", t=et[:50])
    assert np.max(np.abs(back.translation + want[:50, :3])) <= 1e-13 * scale
    with pytest.raises(gsv.TimelineRangeError):
        g.relationship("EARTH", "-777", t=last + 1.0)
    assert [x.type for x in spk_summary(path)] == [5]


def test_type9_over_type2_priority(tmp_path, spice):
    """Overlapping segments of different types (a long type 2 arc, type 9 and type 13
    updates over parts of it, in two files): the later-loaded one answers, as spkgeo."""
    rng = np.random.default_rng(99)
    a = write_spk(tmp_path / "a.bsp", [
        cheb_segment(rng, 2, -777, 399, 0.0, 20_000.0, 0.0, 2_000.0, 10, segid="arc"),
        discrete_segment(rng, 9, -777, 399, np.cumsum(rng.uniform(30, 60, 100)) + 3_000.0, 7,
                         segid="update 9"),
    ])
    b = write_spk(tmp_path / "b.bsp", [
        discrete_segment(rng, 13, -777, 399, np.cumsum(rng.uniform(30, 60, 80)) + 5_000.0, 5,
                         segid="update 13"),
    ])
    spice.furnsh(str(a))
    spice.furnsh(str(b))
    g = read_spk([a, b])
    et = np.sort(rng.uniform(0.0, 20_000.0, 600))
    assert_states(g, 399, -777, et, rel=1e-13)


# ---------------------------------------------------------------------------- type 18
def orbit_packets(rng, epochs, subtype):
    """Packets of a spacecraft-like orbit at ``epochs`` for spkw18: subtype 0 position,
    velocity, velocity (slightly different: interpolated apart), acceleration; subtype 1
    position, velocity (km, km/s, km/s^2), with noise so no polynomial is exact."""
    w = 2 * np.pi / 5_400.0
    t = np.asarray(epochs, dtype=float)
    pos = np.stack([7_000.0 * np.cos(w * t), 7_000.0 * np.sin(w * t),
                    50.0 * np.sin(3 * w * t)], axis=1)
    vel = np.stack([-7_000.0 * w * np.sin(w * t), 7_000.0 * w * np.cos(w * t),
                    150.0 * w * np.cos(3 * w * t)], axis=1)
    rows = [pos, vel, vel + rng.normal(size=vel.shape) * 1e-4, -w * w * pos] if subtype == 0 \
        else [pos, vel]
    out = np.hstack(rows)
    return np.ascontiguousarray(out + rng.normal(size=out.shape) * 1e-3)


@pytest.mark.parametrize(("subtype", "degree", "n"), [(0, 3, 40), (0, 7, 5), (0, 15, 120),
                                                      (1, 1, 30), (1, 5, 4), (1, 7, 150),
                                                      (1, 15, 60)])
def test_type18_matches_spkgeo(tmp_path, spice, subtype, degree, n):
    """SPK type 18 (spkw18), subtype 0 (Hermite: position from position and velocity, velocity
    apart from velocity and acceleration) and 1 (Lagrange), windows that shrink near the ends
    (CSPICE's SPKR18; fewer packets than a window too), an ECLIPJ2000 segment, against spkgeo
    at random times, at every epoch and between epochs: positions and velocities to 1e-13
    relative (measured 2e-14 at most, degree 15)."""
    rng = np.random.default_rng(1800 + 10 * degree + subtype)
    epochs = np.cumsum(rng.uniform(20.0, 90.0, n))
    first, last = float(epochs[0] + 5.0), float(epochs[-1] - 7.0)
    h = sp.spkopn(str(tmp_path / "t18.bsp"), "gsv test", 0)
    try:
        sp.spkw18(h, subtype, -777, 399, "J2000", first, last, "type 18", degree,
                  orbit_packets(rng, epochs, subtype), epochs)
        sp.spkw18(h, subtype, -778, 399, "ECLIPJ2000", float(epochs[0]), float(epochs[-1]),
                  "ecliptic", degree, orbit_packets(rng, epochs, subtype), epochs)
    finally:
        sp.spkcls(h)
    spice.furnsh(str(tmp_path / "t18.bsp"))
    g = read_spk(tmp_path / "t18.bsp")
    inner = (epochs > first) & (epochs < last)
    et = np.concatenate([rng.uniform(first, last, 300), epochs[inner],
                         (epochs[1:] + epochs[:-1])[inner[1:]] / 2, [first, last]])
    assert_states(g, 399, -777, et, rel=1e-13)
    every = np.concatenate([rng.uniform(epochs[0], epochs[-1], 200), epochs])
    assert_states(g, 399, -778, every, rel=1e-13)
    back = g.relationship("-777", "EARTH", t=et)
    assert np.max(np.abs(back.translation + spice_states(-777, 399, et)[:, :3])) <= 1e-13 * 7e6
    for t in (first - 1.0, last + 1.0):
        with pytest.raises(TimelineRangeError):
            g.relationship("EARTH", "-777", t=t)
        with pytest.raises(sp.utils.exceptions.SpiceyError):
            sp.spkgeo(-777, t, "J2000", 399)


# ---------------------------------------------------------------------------- type 20
def type20_records(rng, n, degree):
    """n records for spkw20: per component, degree + 1 velocity coefficients (decaying), then
    the position at the record's midpoint."""
    out = []
    for _ in range(n * 3):
        out += [*(rng.normal(size=degree + 1) * 0.5 ** np.arange(degree + 1) * 1e-4),
                rng.normal() * 10.0]
    return np.array(out)


@pytest.mark.parametrize(("degree", "dscale", "tscale", "initjd", "initfr", "intlen"), [
    (5, 1.0, 1.0, 2451545.0, 0.25, 0.5),
    (12, 149597870.7, 86400.0, 2451000.5, 0.125, 8.0),  # au and days, as JPL's files
    (0, 1.0, 1.0, 2451545.0, 0.0, 1.0),
])
def test_type20_matches_spkgeo(tmp_path, spice, degree, dscale, tscale, initjd, initfr, intlen):
    """SPK type 20 (spkw20: Chebyshev velocity, the position its integral plus the midpoint
    position), distance and time scales and a two-part start date, against spkgeo at random
    times and at every record boundary and the window's ends: positions and velocities to
    1e-14 relative (measured 5e-16); outside the window no data in either."""
    rng = np.random.default_rng(2000 + degree)
    n = 7
    init = ((initjd - 2451545.0) + initfr) * DAY
    end = init + n * intlen * DAY
    first, last = init + 1.0, end - 3.0
    h = sp.spkopn(str(tmp_path / "t20.bsp"), "gsv test", 0)
    try:
        sp.spkw20(h, -777, 10, "J2000", first, last, "type 20", intlen, n, degree,
                  type20_records(rng, n, degree), dscale, tscale, initjd, initfr)
        sp.spkw20(h, -778, 10, "B1950", init, end, "b1950", intlen, n, degree,
                  type20_records(rng, n, degree), dscale, tscale, initjd, initfr)
    finally:
        sp.spkcls(h)
    spice.furnsh(str(tmp_path / "t20.bsp"))
    g = read_spk(tmp_path / "t20.bsp")
    bounds = init + np.arange(1, n) * intlen * DAY
    et = np.concatenate([rng.uniform(first, last, 300), bounds, np.nextafter(bounds, 0),
                         [first, last]])
    assert_states(g, 10, -777, et)
    assert_states(g, 10, -778, np.concatenate([et, [init, end]]))
    for t in (first - 0.5, last + 0.5):
        with pytest.raises(TimelineRangeError):
            g.relationship("SUN", "-777", t=t)
        with pytest.raises(sp.utils.exceptions.SpiceyError):
            sp.spkgeo(-777, t, "J2000", 10)
