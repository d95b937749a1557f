"""CCSDS Orbit Ephemeris Messages (OEM 1.0, 2.0 and 3.0 KVN): :func:`read_oem` and
:func:`write_oem`.

Each segment becomes the edge ``CENTER_NAME -> OBJECT_NAME`` holding the object's position (m)
and velocity (m/s) relative to the center in ``REF_FRAME`` axes, identity rotation, times in
TDB seconds past J2000. Segments of the same pair are joined over their useable windows
(:class:`~gsv.timelines.PiecewiseTimeline`). Interpolation follows the metadata:
``LAGRANGE`` / ``HERMITE`` with ``INTERPOLATION_DEGREE`` (windows as SPICE SPK types 9 / 13),
``LINEAR``; without ``INTERPOLATION``, Lagrange of degree 5 (as the ``oem`` package does). A
segment with fewer states than its degree needs is interpolated through all of them (degree
``n - 1``, Hermite ``2 n - 1``; one state: that state, at its epoch only), with one
:class:`~gsv.io.FormatWarning` per file naming such segments: CCSDS makes the degree a
recommendation.
Covariance blocks (km², km²/s, km²/s² → SI) stay readable whole; their position block, turned
into ``REF_FRAME`` axes when ``COV_REF_FRAME`` is RTN (alias RSW, RIC), is the edge's translation
covariance, interpolated linearly between epochs.
"""

from __future__ import annotations

import datetime as _dt
import itertools
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..graph import Edge
from ..relations import Transform
from ..timelines import LagrangeTimeline, PiecewiseTimeline, Timeline, as_times
from . import _kvn
from ._ccsds_time import TIME_SYSTEMS, round_trip_epochs
from ._format import FormatError, FormatWarning

__all__ = ["OemSegment", "OrbitEphemeris", "read_oem", "write_oem"]

KM = 1000.0
VERSIONS = ("1.0", "2.0", "3.0")
INTERPOLATIONS = ("LAGRANGE", "HERMITE", "LINEAR")
#: REF_FRAMEs whose axes are J2000's (to the milliarcseconds of the ICRF's frame bias, which
#: SPICE neglects too)
J2000_ALIGNED = frozenset({"EME2000", "J2000", "ICRF", "GCRF"})

REQUIRED = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM",
            "START_TIME", "STOP_TIME")
RTN_FRAMES = ("RTN", "RSW", "RIC")
#: Relative tolerance on times (s) when comparing data epochs with the metadata's windows
#: (epochs are written to a finite number of decimals).
_SLACK = 1e-6


@dataclass(frozen=True)
class OemSegment:
    """One OEM segment as read, in SI units (arrays read-only).

    ``covariances (m, 6, 6)`` are in ``covariance_frames`` (``REF_FRAME`` unless the block
    says ``COV_REF_FRAME``), m², m²/s, m²/s²; ``accelerations`` is None without those columns.
    """

    index: int
    line: int
    metadata: dict[str, str]
    comments: tuple[str, ...]
    times: FloatArray
    positions: FloatArray
    velocities: FloatArray
    accelerations: FloatArray | None
    covariance_times: FloatArray
    covariances: FloatArray
    covariance_frames: tuple[str, ...]
    useable: tuple[float, float]
    timeline: Timeline

    @property
    def center(self) -> str:
        return self.metadata["CENTER_NAME"]

    @property
    def object(self) -> str:
        return self.metadata["OBJECT_NAME"]


class OrbitEphemeris(BasisGSV[Transform]):
    """A :class:`~gsv.BasisGSV` of :class:`~gsv.Transform` read from an OEM, with what the
    file said: :attr:`version`, :attr:`header` (keyword → value), :attr:`comments` (the
    header's), :attr:`segments` (:class:`OemSegment`, file order) and :attr:`path`."""

    def __init__(self, name: str, path: str, version: str, header: dict[str, str],
                 comments: tuple[str, ...]) -> None:
        super().__init__(name, Transform)
        self.path = path
        self.version = version
        self.header = header
        self.comments = comments
        self.segments: tuple[OemSegment, ...] = ()


def _frozen(a: Any) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


def _covariances(
    seg: _kvn.RawSegment, ts: str, path: str
) -> tuple[FloatArray, FloatArray, tuple[str, ...], list[int]]:
    """Covariance blocks: epochs, (m, 6, 6) in km units, frames (None: REF_FRAME), lines."""
    epochs: list[float] = []
    mats: list[FloatArray] = []
    frames: list[str] = []
    lines: list[int] = []
    ref = seg.meta.keys["REF_FRAME"].value
    rows: list[list[float]] = []
    cur_epoch: float | None = None
    cur_frame = ref
    start_line = frame_line = 0
    for ln, text in seg.covariance:
        m = _kvn.KEY_VALUE.match(text)
        if m is not None:
            if rows:
                raise FormatError(f"expected covariance row {len(rows) + 1} of 6 (numbers), got "
                                  f"{text[:40]!r}", path=path, line=ln)
            if m.group(1) == "EPOCH":
                if cur_epoch is not None:
                    raise FormatError("a second EPOCH before the 6 rows of the covariance",
                                      path=path, line=ln)
                cur_epoch = _kvn.epoch(_kvn.Entry(m.group(2), None, ln), ts, path)
                cur_frame = ref
                start_line = frame_line = ln
            elif m.group(1) == "COV_REF_FRAME":
                cur_frame = m.group(2)
                frame_line = ln
            else:
                raise FormatError(f"unexpected {m.group(1)} in a covariance block; expected "
                                  "EPOCH, COV_REF_FRAME or rows of numbers", path=path, line=ln)
            continue
        if cur_epoch is None:
            raise FormatError("expected 'EPOCH = ...' before a covariance matrix", path=path,
                              line=ln)
        toks = text.split()
        if len(toks) != len(rows) + 1:
            raise FormatError(f"expected {len(rows) + 1} numbers in row {len(rows) + 1} of the "
                              f"lower-triangular 6x6 covariance, got {len(toks)}", path=path,
                              line=ln)
        try:
            rows.append([float(x) for x in toks])
        except ValueError:
            raise FormatError(f"bad number in covariance row: {text[:60]!r}; expected decimal "
                              "numbers", path=path, line=ln) from None
        if len(rows) == 6:
            c = np.zeros((6, 6))
            for i, r in enumerate(rows):
                c[i, : i + 1] = r
            c = c + np.tril(c, -1).T
            if not np.all(np.isfinite(c)):
                raise FormatError("covariance has NaN or inf", path=path, line=start_line)
            w = np.linalg.eigvalsh(c)
            if w[0] < -1e-9 * max(float(w[-1]), 0.0) or w[-1] < 0:
                raise FormatError(f"covariance is not positive semi-definite (smallest "
                                  f"eigenvalue {w[0]:.3g}); expected a covariance matrix",
                                  path=path, line=start_line)
            epochs.append(cur_epoch)
            mats.append(c)
            frames.append(cur_frame)
            lines.append(frame_line)
            rows = []
            cur_epoch = None
    if rows or cur_epoch is not None:
        raise FormatError(f"covariance block ends after {len(rows)} of its 6 rows (truncated?)",
                          path=path, line=seg.covariance[-1][0] if seg.covariance else
                          seg.covariance_line)
    et = np.array(epochs)
    back = np.flatnonzero(np.diff(et) <= 0)
    if back.size:
        raise FormatError("covariance epochs must increase", path=path,
                          line=lines[int(back[0]) + 1])
    return et, np.array(mats).reshape(-1, 6, 6), tuple(frames), lines


def _rtn(r: FloatArray, v: FloatArray) -> FloatArray:
    """Rotation matrices (m, 3, 3) whose columns are R, T, N in the reference frame's axes."""
    rh = r / np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    nh = h / np.linalg.norm(h, axis=-1, keepdims=True)
    th = np.cross(nh, rh)
    out: FloatArray = np.stack([rh, th, nh], axis=-1)
    return out


def _segment(
    seg: _kvn.RawSegment, version: str, path: str
) -> tuple[dict[str, str], dict[str, Any]]:
    """Validate one segment and compute everything needed to build it (nothing built)."""
    meta = seg.meta
    _kvn.require(meta, REQUIRED, f"segment {seg.index}'s metadata", path)
    ts = _kvn.time_system(meta, path)
    start = _kvn.epoch(meta.keys["START_TIME"], ts, path)
    stop = _kvn.epoch(meta.keys["STOP_TIME"], ts, path)
    if stop < start:
        raise FormatError("STOP_TIME precedes START_TIME", path=path,
                          line=meta.keys["STOP_TIME"].line)
    ustart = (_kvn.epoch(meta.keys["USEABLE_START_TIME"], ts, path)
              if "USEABLE_START_TIME" in meta.keys else start)
    ustop = (_kvn.epoch(meta.keys["USEABLE_STOP_TIME"], ts, path)
             if "USEABLE_STOP_TIME" in meta.keys else stop)
    if ustop < ustart:
        raise FormatError("USEABLE_STOP_TIME precedes USEABLE_START_TIME", path=path,
                          line=meta.keys.get("USEABLE_STOP_TIME", meta.keys["STOP_TIME"]).line)
    method = "LAGRANGE"
    degree = 5
    if "INTERPOLATION" in meta.keys:
        e = meta.keys["INTERPOLATION"]
        method = e.value.upper()
        if method not in INTERPOLATIONS:
            raise FormatError(f"unsupported INTERPOLATION {e.value!r}; supported: "
                              f"{', '.join(INTERPOLATIONS)}", path=path, line=e.line)
        if method == "LINEAR":
            degree = 1
        elif "INTERPOLATION_DEGREE" not in meta.keys:
            raise FormatError(f"INTERPOLATION = {method} needs INTERPOLATION_DEGREE", path=path,
                              line=e.line)
    if method != "LINEAR" and "INTERPOLATION_DEGREE" in meta.keys:
        degree = _kvn.integer(meta.keys["INTERPOLATION_DEGREE"], "INTERPOLATION_DEGREE", path)
    cols = (6,) if version == "1.0" else (6, 9)
    et, values = _kvn.data_table(seg.data, cols, ts, path, f"segment {seg.index}")
    first_line, last_line = seg.data[0][0], seg.data[-1][0]
    tol = _SLACK * max(1.0, float(np.max(np.abs(et))) * 1e-9)
    if et[0] < start - tol or et[-1] > stop + tol:
        bad = first_line if et[0] < start - tol else last_line
        raise FormatError(f"data epoch outside the segment's [START_TIME, STOP_TIME] = "
                          f"[{meta.keys['START_TIME'].value}, {meta.keys['STOP_TIME'].value}]",
                          path=path, line=bad)
    if ustart < et[0] - tol or ustop > et[-1] + tol:
        key = "USEABLE_START_TIME" if ustart < et[0] - tol else "USEABLE_STOP_TIME"
        which = meta.keys.get(key, meta.keys[key.replace("USEABLE_", "")])
        raise FormatError(f"{key} {which.value} lies outside the data "
                          f"(lines {first_line}-{last_line}); expected the useable window "
                          "inside the epochs given", path=path, line=which.line)
    ustart, ustop = max(ustart, float(et[0])), min(ustop, float(et[-1]))
    n = et.shape[0]
    need = max(1, (degree + 1) // 2) if method == "HERMITE" else degree + 1
    note = None
    if n < need:  # the degree is a recommendation (CCSDS 502.0-B-3 5.2.4): use all n states
        asked = f"{method} of degree {degree}"
        if n == 1:
            method, degree = "HERMITE", 1  # the one state, at its epoch only
            used = "degree 0: its one state, valid only at its epoch"
        else:
            degree = 2 * n - 1 if method == "HERMITE" else n - 1
            used = f"degree {degree}, all {n} states"
        note = (f"segment {seg.index} (line {meta.line}, {meta.keys['OBJECT_NAME'].value}) has "
                f"{n} state{'s' if n > 1 else ''}, fewer than {asked} needs "
                f"({need}); interpolated with {used}")
    ct, cov, frames, cov_lines = _covariances(seg, ts, path)
    ref = meta.keys["REF_FRAME"].value
    for f, ln in zip(frames, cov_lines, strict=True):
        if f != ref and f.upper() not in RTN_FRAMES:
            raise FormatError(f"unsupported COV_REF_FRAME {f!r}: expected the segment's "
                              f"REF_FRAME {ref!r} or one of {', '.join(RTN_FRAMES)}",
                              path=path, line=ln)
    spec = {
        "times": et, "values": values * KM, "method": method.lower(), "degree": degree,
        "useable": (ustart, ustop), "cov_times": ct, "cov": cov * KM * KM, "frames": frames,
        "ref": ref, "comments": tuple(meta.comments + seg.data_comments), "line": meta.line,
        "note": note,
    }
    return {k: e.value for k, e in meta.keys.items()}, spec


def _timeline(spec: dict[str, Any], name: str) -> LagrangeTimeline:
    et, values = spec["times"], spec["values"]
    pos, vel = values[:, :3], values[:, 3:6]
    method = "lagrange" if spec["method"] == "linear" else spec["method"]
    kw: dict[str, Any] = {
        "velocities": vel, "degree": spec["degree"], "method": method,
        "start": spec["useable"][0], "end": spec["useable"][1], "name": name,
    }
    cov = spec["cov"]
    if cov.shape[0]:
        pc = np.zeros((cov.shape[0], 6, 6))
        block = cov[:, :3, :3]
        rtn = np.array([f != spec["ref"] for f in spec["frames"]])
        if np.any(rtn):
            bare = LagrangeTimeline(et, pos, **{**kw, "start": None, "end": None})
            ct = np.clip(spec["cov_times"][rtn], et[0], et[-1])
            s = bare.at(ct)
            assert isinstance(s, Transform) and s.velocity is not None
            m = _rtn(s.translation, s.velocity)
            block = np.array(block)
            block[rtn] = m @ block[rtn] @ np.swapaxes(m, -1, -2)
        pc[:, :3, :3] = 0.5 * (block + np.swapaxes(block, -1, -2))
        kw["covariance"] = (spec["cov_times"], pc)
    return LagrangeTimeline(et, pos, **kw)


def read_oem(path: Any, *, progress: _kvn.Progress = None) -> OrbitEphemeris:
    """Read a CCSDS OEM (KVN, versions 1.0, 2.0 and 3.0, or NDM/XML) into an
    :class:`OrbitEphemeris`.

    Nodes are ``CENTER_NAME`` and ``OBJECT_NAME``; the edge between them holds the object's
    position and velocity relative to the center (see the module docstring). A bad file raises
    :class:`~gsv.io.FormatError` naming the line (XML: the element, as ``record``); a missing
    file ``FileNotFoundError``. ``progress(done, total)`` (bytes) is called at most ~100 times
    (KVN). XML is parsed with defusedxml (no entity expansion, no external entities).
    """
    progress = _kvn.check_progress(progress)
    if _kvn.is_xml(path):
        raw, records = _kvn.parse_oem_xml(path)
        try:
            return _build(raw)
        except FormatError as exc:  # name the XML element, not a line
            raise FormatError(exc.reason, path=exc.path,
                              record=records.get(exc.line or 0, "document")) from None
    return _build(_kvn.parse(path, "CCSDS_OEM_VERS", progress))


def _build(raw: _kvn.RawMessage) -> OrbitEphemeris:
    p = raw.path
    ve = raw.header.keys["CCSDS_OEM_VERS"]
    version = ve.value
    if version not in VERSIONS:
        raise FormatError(f"unsupported CCSDS_OEM_VERS {version!r}; supported: "
                          f"{', '.join(VERSIONS)}", path=p, line=ve.line)
    built = [_segment(s, version, p) for s in raw.segments]
    # group the segments of each pair; check frames and useable windows before building
    pairs: dict[tuple[str, str], list[int]] = {}
    for i, (meta, _) in enumerate(built):
        pairs.setdefault((meta["CENTER_NAME"], meta["OBJECT_NAME"]), []).append(i)
    for (center, obj), idx in pairs.items():
        frames = {built[i][0]["REF_FRAME"] for i in idx}
        if len(frames) > 1:
            raise FormatError(f"segments of {obj} relative to {center} are in different "
                              f"REF_FRAMEs ({', '.join(sorted(frames))}); expected one frame per "
                              "pair of nodes", path=p, line=built[idx[-1]][1]["line"])
        order = sorted(idx, key=lambda i: built[i][1]["useable"][0])
        for a, b in itertools.pairwise(order):
            if built[b][1]["useable"][0] < built[a][1]["useable"][1]:
                raise FormatError(
                    f"segments {a + 1} and {b + 1} of {obj} relative to {center} overlap in "
                    "their useable windows; expected disjoint windows (USEABLE_START_TIME / "
                    "USEABLE_STOP_TIME)", path=p, line=built[b][1]["line"])
    timelines = []
    for i, (meta, spec) in enumerate(built):
        try:
            timelines.append(_timeline(
                spec, f"OEM {meta['OBJECT_NAME']} wrt {meta['CENTER_NAME']} (segment {i + 1})"))
        except (InvalidArgumentError, ValueError) as exc:  # e.g. a bad covariance
            raise FormatError(str(exc), path=p, line=spec["line"]) from None
    notes = [spec["note"] for _, spec in built if spec["note"] is not None]
    other = sorted({meta["REF_FRAME"] for meta, _ in built} - J2000_ALIGNED)
    if other:  # the edges are in those axes, not J2000's: say so before they are composed
        notes.append(
            f"REF_FRAME {', '.join(other)}: the edges hold positions and velocities in "
            f"{'that frame' if len(other) == 1 else 'those frames'}'s axes, not J2000's (as "
            "SPK kernels read by read_spk are); composing them with J2000 data needs the "
            "rotation between the two (a body-fixed frame rotates with its body)")
    if notes:
        warnings.warn(FormatWarning(f"{p}: {'; '.join(notes)}"), stacklevel=3)
    header = {k: e.value for k, e in raw.header.keys.items()}
    g = OrbitEphemeris(f"OEM {os.path.basename(p)}", p, version, header,
                       tuple(raw.header.comments))
    segments: list[OemSegment] = []
    edges: dict[tuple[str, str], Edge] = {}
    for (center, obj), idx in pairs.items():
        order = sorted(idx, key=lambda i: built[i][1]["useable"][0])
        source: Timeline = timelines[order[0]]
        if len(order) > 1:
            source = PiecewiseTimeline([timelines[i] for i in order],
                                       name=f"OEM {obj} wrt {center}")
        edges[(center, obj)] = g.add_edge(center, obj, source)
    for i, (meta, spec) in enumerate(built):
        values = spec["values"]
        segments.append(OemSegment(
            index=i + 1, line=spec["line"], metadata=meta, comments=spec["comments"],
            times=_frozen(spec["times"]), positions=_frozen(values[:, :3]),
            velocities=_frozen(values[:, 3:6]),
            accelerations=_frozen(values[:, 6:9]) if values.shape[1] == 9 else None,
            covariance_times=_frozen(spec["cov_times"]), covariances=_frozen(spec["cov"]),
            covariance_frames=spec["frames"], useable=spec["useable"], timeline=timelines[i],
        ))
    g.segments = tuple(segments)
    return g


# ---------------------------------------------------------------------- writer


def _sample(source: Any, frm: str, to: str, times: FloatArray) -> Transform:
    if hasattr(source, "relationship"):
        value = source.relationship(frm, to, t=times)
    elif hasattr(source, "evaluate"):
        value = source.evaluate(times)
    elif isinstance(source, Timeline) or hasattr(source, "at"):
        value = source.at(times)
    else:
        raise ArgumentTypeError(
            "source must be a GSV (relationship(frm, to, t=)), a Derivation (evaluate(t)) or a "
            f"timeline (at(t)); got {type(source).__name__}"
        )
    if not isinstance(value, Transform):
        raise ArgumentTypeError(f"source must answer Transform values; got "
                                f"{type(value).__name__}")
    return value


def _check_text(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value.strip() or "\n" in value:
        raise InvalidArgumentError(f"{what} must be a one-line, non-empty string; got {value!r}")
    return value.strip()


def _fmt(x: FloatArray) -> list[str]:
    return [" ".join(f"{v:.16e}" for v in row) for row in x.tolist()]


def write_oem(
    path: Any,
    source: Any,
    frm: str,
    to: str,
    times: Any,
    *,
    object_name: str | None = None,
    object_id: str | None = None,
    center_name: str | None = None,
    ref_frame: str = "EME2000",
    time_system: str = "TDB",
    interpolation: str = "LAGRANGE",
    degree: int = 7,
    covariance: bool = False,
    originator: str = "gsv",
    comments: Sequence[str] = (),
    version: str = "2.0",
    digits: int = 9,
) -> None:
    """Write the relationship ``frm -> to`` of ``source`` sampled at ``times`` as an OEM (KVN).

    ``source`` is a GSV (``relationship(frm, to, t=times)``), a Derivation (``evaluate``) or a
    timeline (``at``); values must carry velocities. Positions and velocities are written in km
    and km/s (17 significant digits), epochs on ``time_system`` with the fewest decimals (at
    most ``digits``) that read back as the same float (no digits of its rounding noise:
    ``23:59:60`` stays ``23:59:60``, not ``23:59:59.999999981``).
    ``covariance=True`` writes each sample's translation covariance as the position block
    (velocity blocks zero). Names default to ``to`` (object) and ``frm`` (center).
    """
    tt = as_times(times, "write_oem: times")
    if tt.ndim != 1 or tt.shape[0] < 1 or np.any(np.diff(tt) <= 0):
        raise InvalidArgumentError("write_oem: times must be a 1-D array of strictly increasing "
                                   f"seconds; got shape {tt.shape}")
    ts = _check_text(time_system, "time_system").upper()
    if ts not in TIME_SYSTEMS:
        raise InvalidArgumentError(f"write_oem: time_system must be one of "
                                   f"{', '.join(TIME_SYSTEMS)}; got {time_system!r}")
    interp = _check_text(interpolation, "interpolation").upper()
    if interp not in INTERPOLATIONS:
        raise InvalidArgumentError(f"write_oem: interpolation must be one of "
                                   f"{', '.join(INTERPOLATIONS)}; got {interpolation!r}")
    if version not in VERSIONS:
        raise InvalidArgumentError(f"write_oem: version must be one of {', '.join(VERSIONS)}; "
                                   f"got {version!r}")
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 1:
        raise InvalidArgumentError(f"write_oem: degree must be an integer >= 1; got {degree!r}")
    if isinstance(digits, bool) or not isinstance(digits, int) or not 0 <= digits <= 9:
        raise InvalidArgumentError(f"write_oem: digits must be an integer in [0, 9]; got "
                                   f"{digits!r}")
    obj = _check_text(object_name if object_name is not None else to, "object_name")
    oid = _check_text(object_id if object_id is not None else obj, "object_id")
    center = _check_text(center_name if center_name is not None else frm, "center_name")
    frame = _check_text(ref_frame, "ref_frame")
    notes = [_check_text(c, "comments") for c in comments]
    value = _sample(source, frm, to, tt)
    vel = value.velocity
    if vel is None:
        raise InvalidArgumentError(f"write_oem: the relationship {frm} -> {to} carries no "
                                   "velocity at these times; an OEM needs one")
    pos = np.reshape(value.translation, (-1, 3)) / KM
    vel = np.reshape(vel, (-1, 3)) / KM
    epochs = round_trip_epochs(tt, ts, digits)
    created = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    out = [f"CCSDS_OEM_VERS = {version}"]
    out += [f"COMMENT {c}" for c in notes]
    out += [f"CREATION_DATE = {created}", f"ORIGINATOR = {_check_text(originator, 'originator')}",
            "", "META_START", f"OBJECT_NAME = {obj}", f"OBJECT_ID = {oid}",
            f"CENTER_NAME = {center}", f"REF_FRAME = {frame}", f"TIME_SYSTEM = {ts}",
            f"START_TIME = {epochs[0]}", f"USEABLE_START_TIME = {epochs[0]}",
            f"USEABLE_STOP_TIME = {epochs[-1]}", f"STOP_TIME = {epochs[-1]}",
            f"INTERPOLATION = {interp}"]
    if interp != "LINEAR":
        out.append(f"INTERPOLATION_DEGREE = {degree}")
    out += ["META_STOP", ""]
    rows = _fmt(np.hstack([pos, vel]))
    out += [f"{e} {r}" for e, r in zip(epochs, rows, strict=True)]
    if covariance:
        c = np.reshape(value.covariance, (-1, 6, 6))[:, :3, :3] / (KM * KM)
        out += ["", "COVARIANCE_START"]
        for e, m in zip(epochs, c, strict=True):
            full = np.zeros((6, 6))
            full[:3, :3] = 0.5 * (m + m.T)
            out.append(f"EPOCH = {e}")
            out += [" ".join(f"{v:.16e}" for v in full[i, : i + 1]) for i in range(6)]
        out.append("COVARIANCE_STOP")
    text = "\n".join(out) + "\n"
    with open(os.fspath(path), "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
