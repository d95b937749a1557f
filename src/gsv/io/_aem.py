"""CCSDS Attitude Ephemeris Messages (AEM 1.0 and 2.0 KVN): :func:`read_aem` and
:func:`write_aem`.

Each segment becomes one edge between its two frames, holding a pure rotation:

- direction: ``ATTITUDE_DIR = A2B`` gives ``REF_FRAME_A -> REF_FRAME_B``, ``B2A`` the reverse
  (required in AEM 1.0); an AEM 2.0 file without it: ``REF_FRAME_A -> REF_FRAME_B``;
- for the edge ``X -> Y``: ``T_X_Y.rotation == Rotation.from_quat([Q1, Q2, Q3, QC])``;
- quaternion order: ``QUATERNION_TYPE = FIRST`` (``QC Q1 Q2 Q3``) or ``LAST``; required in 1.0,
  in 2.0 the order is ``Q1 Q2 Q3 QC`` unless the file says otherwise;
- ``ATTITUDE_TYPE``: ``QUATERNION``; ``QUATERNION/DERIVATIVE`` (the derivative gives each
  sample's angular velocity ``w = 2 vec(dq/dt ⊗ q*)``, of B relative to A in A's axes);
  ``QUATERNION/RATE`` and ``QUATERNION/ANGVEL``, whose rate columns (frame conventions vary)
  are kept (:attr:`AemSegment.extra`) but not used;
- interpolation: spherical linear (slerp) between samples; cubic Hermite on the rotation with
  those angular velocities where ``INTERPOLATION_METHOD = HERMITE`` and the type is
  ``QUATERNION/DERIVATIVE``; the useable window is the coverage.
"""

from __future__ import annotations

import datetime as _dt
import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import InvalidArgumentError
from ..relations import Relationship, Transform
from ..timelines import PiecewiseTimeline, SampledTimeline, Timeline, as_times
from . import _kvn
from ._ccsds_time import TIME_SYSTEMS, round_trip_epochs
from ._format import FormatError
from ._oem import _check_text, _sample

__all__ = ["AemSegment", "AttitudeEphemeris", "read_aem", "write_aem"]

VERSIONS = ("1.0", "2.0")
REQUIRED = ("OBJECT_NAME", "OBJECT_ID", "REF_FRAME_A", "REF_FRAME_B", "TIME_SYSTEM",
            "START_TIME", "STOP_TIME", "ATTITUDE_TYPE")
#: ATTITUDE_TYPE -> number of numbers after the epoch
TYPES = {"QUATERNION": 4, "QUATERNION/DERIVATIVE": 8, "QUATERNION/RATE": 7,
         "QUATERNION/ANGVEL": 7}
_SLACK = 1e-6


@dataclass(frozen=True)
class AemSegment:
    """One AEM segment as read (arrays read-only): ``quaternions (n, 4)`` scalar-last for the
    edge ``frm -> to``; ``extra`` the columns after the quaternion (None for QUATERNION)."""

    index: int
    line: int
    metadata: dict[str, str]
    comments: tuple[str, ...]
    frm: str
    to: str
    times: FloatArray
    quaternions: FloatArray
    extra: FloatArray | None
    useable: tuple[float, float]
    timeline: Timeline


class AttitudeEphemeris(BasisGSV[Transform]):
    """A :class:`~gsv.BasisGSV` of :class:`~gsv.Transform` (rotations) read from an AEM, with
    :attr:`version`, :attr:`header`, :attr:`comments`, :attr:`segments` (:class:`AemSegment`)
    and :attr:`path`."""

    def __init__(self, name: str, path: str, version: str, header: dict[str, str],
                 comments: tuple[str, ...]) -> None:
        super().__init__(name, Transform)
        self.path = path
        self.version = version
        self.header = header
        self.comments = comments
        self.segments: tuple[AemSegment, ...] = ()


class _Useable(Timeline):
    """A timeline answered over a narrower window of its own coverage."""

    def __init__(self, inner: Timeline, start: float, end: float, name: str) -> None:
        super().__init__(inner.relation_type, name=name)
        self.inner = inner
        self._span = (start, end)

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span

    @property
    def version(self) -> int:
        return self._version + self.inner.version

    def _inside(self, tt: FloatArray) -> Relationship:
        return self.inner._query(tt)[0]


def _frozen(a: Any) -> FloatArray:
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


def _segment(seg: _kvn.RawSegment, version: str, path: str) -> dict[str, Any]:
    meta = seg.meta
    keys = meta.keys
    _kvn.require(meta, REQUIRED + (("ATTITUDE_DIR",) if version == "1.0" else ()),
                 f"segment {seg.index}'s metadata", path)
    ts = _kvn.time_system(meta, path)
    start = _kvn.epoch(keys["START_TIME"], ts, path)
    stop = _kvn.epoch(keys["STOP_TIME"], ts, path)
    if stop < start:
        raise FormatError("STOP_TIME precedes START_TIME", path=path, line=keys["STOP_TIME"].line)
    ustart = _kvn.epoch(keys["USEABLE_START_TIME"], ts, path) if "USEABLE_START_TIME" in keys \
        else start
    ustop = _kvn.epoch(keys["USEABLE_STOP_TIME"], ts, path) if "USEABLE_STOP_TIME" in keys \
        else stop
    if ustop < ustart:
        raise FormatError("USEABLE_STOP_TIME precedes USEABLE_START_TIME", path=path,
                          line=keys.get("USEABLE_STOP_TIME", keys["STOP_TIME"]).line)
    te = keys["ATTITUDE_TYPE"]
    kind = te.value.upper()
    if kind not in TYPES:
        raise FormatError(f"unsupported ATTITUDE_TYPE {te.value!r}; supported: "
                          f"{', '.join(TYPES)}", path=path, line=te.line)
    a, b = keys["REF_FRAME_A"].value, keys["REF_FRAME_B"].value
    frm, to = a, b
    if "ATTITUDE_DIR" in keys:
        de = keys["ATTITUDE_DIR"]
        direction = de.value.upper()
        if direction not in ("A2B", "B2A"):
            raise FormatError(f"ATTITUDE_DIR must be A2B or B2A, got {de.value!r}", path=path,
                              line=de.line)
        if direction == "B2A":
            frm, to = b, a
    if frm == to:
        raise FormatError(f"REF_FRAME_A and REF_FRAME_B are the same frame {a!r}; expected two "
                          "frames", path=path, line=keys["REF_FRAME_B"].line)
    if "QUATERNION_TYPE" in keys:
        qe = keys["QUATERNION_TYPE"]
        order = qe.value.upper()
        if order not in ("FIRST", "LAST"):
            raise FormatError(f"QUATERNION_TYPE must be FIRST or LAST, got {qe.value!r}",
                              path=path, line=qe.line)
    elif version == "1.0":
        raise FormatError(f"segment {seg.index}'s metadata lacks QUATERNION_TYPE (FIRST or "
                          "LAST), which AEM 1.0 requires for quaternions", path=path,
                          line=meta.line)
    else:
        order = "LAST"
    et, values = _kvn.data_table(seg.data, (TYPES[kind],), ts, path, f"segment {seg.index}")
    first_line, last_line = seg.data[0][0], seg.data[-1][0]
    tol = _SLACK
    if et[0] < start - tol or et[-1] > stop + tol:
        bad = first_line if et[0] < start - tol else last_line
        raise FormatError(f"data epoch outside the segment's [START_TIME, STOP_TIME] = "
                          f"[{keys['START_TIME'].value}, {keys['STOP_TIME'].value}]",
                          path=path, line=bad)
    if ustart < et[0] - tol or ustop > et[-1] + tol:
        key = "USEABLE_START_TIME" if ustart < et[0] - tol else "USEABLE_STOP_TIME"
        which = keys.get(key, keys[key.replace("USEABLE_", "")])
        raise FormatError(f"{key} {which.value} lies outside the data (lines {first_line}-"
                          f"{last_line}); expected the useable window inside the epochs given",
                          path=path, line=which.line)
    q = values[:, :4]
    qdot = values[:, 4:8] if kind == "QUATERNION/DERIVATIVE" else None
    if order == "FIRST":
        q = np.concatenate([q[:, 1:4], q[:, :1]], axis=1)
        if qdot is not None:
            qdot = np.concatenate([qdot[:, 1:4], qdot[:, :1]], axis=1)
    norm = np.linalg.norm(q, axis=1)
    off = np.flatnonzero(np.abs(norm - 1.0) > 1e-3)
    if off.size:
        i = int(off[0])
        raise FormatError(f"expected a unit quaternion, got norm {norm[i]:.6g}", path=path,
                          line=seg.data[i][0])
    q = q / norm[:, None]
    omega = None
    if qdot is not None:
        # R = from_quat(q), dR/dt = [w]x R: w = 2 vec(qdot (x) q*) (Hamilton product)
        qdot = qdot / norm[:, None]
        qv, qw = q[:, :3], q[:, 3:]
        omega = 2.0 * (qw * qdot[:, :3] - qdot[:, 3:] * qv + np.cross(qv, qdot[:, :3]))
    method = keys["INTERPOLATION_METHOD"].value.upper() if "INTERPOLATION_METHOD" in keys \
        else "LINEAR"
    return {
        "frm": frm, "to": to, "times": et, "q": q, "omega": omega,
        "hermite": omega is not None and method == "HERMITE",
        "extra": values[:, 4:] if values.shape[1] > 4 else None,
        "useable": (max(ustart, float(et[0])), min(ustop, float(et[-1]))),
        "meta": {k: e.value for k, e in keys.items()},
        "comments": tuple(meta.comments + seg.data_comments), "line": meta.line,
    }


def _timeline(spec: dict[str, Any], name: str) -> Timeline:
    tl = SampledTimeline(Transform, name=name,
                         interpolation="hermite" if spec["hermite"] else "linear")
    et = spec["times"]
    zeros = np.zeros((et.shape[0], 3))
    if spec["omega"] is None:
        tl.extend(et, Transform.from_components(zeros, spec["q"]))
    else:
        tl.extend(et, Transform.from_components(zeros, spec["q"], velocity=zeros,
                                                angular_velocity=spec["omega"]))
    lo, hi = spec["useable"]
    if lo > et[0] or hi < et[-1]:
        return _Useable(tl, lo, hi, name)
    return tl


def read_aem(path: Any, *, progress: _kvn.Progress = None) -> AttitudeEphemeris:
    """Read a CCSDS AEM (KVN, versions 1.0 and 2.0) into an :class:`AttitudeEphemeris` (see
    the module docstring for direction and quaternion order). A bad file raises
    :class:`~gsv.io.FormatError` naming the line; a missing file ``FileNotFoundError``."""
    raw = _kvn.parse(path, "CCSDS_AEM_VERS", progress)
    p = raw.path
    ve = raw.header.keys["CCSDS_AEM_VERS"]
    version = ve.value
    if version not in VERSIONS:
        raise FormatError(f"unsupported CCSDS_AEM_VERS {version!r}; supported: "
                          f"{', '.join(VERSIONS)}", path=p, line=ve.line)
    specs = [_segment(s, version, p) for s in raw.segments]
    pairs: dict[tuple[str, str], list[int]] = {}
    for i, spec in enumerate(specs):
        key = (spec["frm"], spec["to"])
        if (spec["to"], spec["frm"]) in pairs:
            raise FormatError(f"segment {i + 1} gives {spec['frm']} -> {spec['to']}, an earlier "
                              "one the reverse direction; expected one direction per pair of "
                              "frames", path=p, line=spec["line"])
        pairs.setdefault(key, []).append(i)
    for (frm, to), idx in pairs.items():
        order = sorted(idx, key=lambda i: specs[i]["useable"][0])
        for a, b in itertools.pairwise(order):
            if specs[b]["useable"][0] < specs[a]["useable"][1]:
                raise FormatError(
                    f"segments {a + 1} and {b + 1} of {frm} -> {to} overlap in their useable "
                    "windows; expected disjoint windows", path=p, line=specs[b]["line"])
    timelines = [_timeline(s, f"AEM {s['frm']} -> {s['to']} (segment {i + 1})")
                 for i, s in enumerate(specs)]
    header = {k: e.value for k, e in raw.header.keys.items()}
    g = AttitudeEphemeris(f"AEM {os.path.basename(p)}", p, version, header,
                          tuple(raw.header.comments))
    for (frm, to), idx in pairs.items():
        order = sorted(idx, key=lambda i: specs[i]["useable"][0])
        source = timelines[order[0]] if len(order) == 1 else PiecewiseTimeline(
            [timelines[i] for i in order], name=f"AEM {frm} -> {to}")
        g.add_edge(frm, to, source)
    g.segments = tuple(
        AemSegment(index=i + 1, line=s["line"], metadata=s["meta"], comments=s["comments"],
                   frm=s["frm"], to=s["to"], times=_frozen(s["times"]), quaternions=_frozen(
                       s["q"]), extra=None if s["extra"] is None else _frozen(s["extra"]),
                   useable=s["useable"], timeline=timelines[i])
        for i, s in enumerate(specs)
    )
    return g


def write_aem(
    path: Any,
    source: Any,
    frm: str,
    to: str,
    times: Any,
    *,
    object_name: str | None = None,
    object_id: str | None = None,
    center_name: str | None = None,
    time_system: str = "TDB",
    originator: str = "gsv",
    comments: Sequence[str] = (),
    version: str = "2.0",
    digits: int = 9,
) -> None:
    """Write the rotation of ``frm -> to`` from ``source`` (a GSV, a Derivation or a timeline)
    sampled at ``times`` as an AEM (KVN): ``REF_FRAME_A = frm``, ``REF_FRAME_B = to``,
    ``QUATERNION`` rows ``Q1 Q2 Q3 QC`` (1.0: ``ATTITUDE_DIR = A2B``, ``QUATERNION_TYPE =
    LAST``), ``INTERPOLATION_METHOD = LINEAR``. The object's name defaults to ``to``. Epochs
    have the fewest decimals (at most ``digits``) that read back as the same float, as
    :func:`~gsv.io.write_oem` writes them."""
    tt = as_times(times, "write_aem: times")
    if tt.ndim != 1 or tt.shape[0] < 1 or np.any(np.diff(tt) <= 0):
        raise InvalidArgumentError("write_aem: times must be a 1-D array of strictly increasing "
                                   f"seconds; got shape {tt.shape}")
    ts = _check_text(time_system, "time_system").upper()
    if ts not in TIME_SYSTEMS:
        raise InvalidArgumentError(f"write_aem: time_system must be one of "
                                   f"{', '.join(TIME_SYSTEMS)}; got {time_system!r}")
    if version not in VERSIONS:
        raise InvalidArgumentError(f"write_aem: version must be one of {', '.join(VERSIONS)}; "
                                   f"got {version!r}")
    if isinstance(digits, bool) or not isinstance(digits, int) or not 0 <= digits <= 9:
        raise InvalidArgumentError(f"write_aem: digits must be an integer in [0, 9]; got "
                                   f"{digits!r}")
    obj = _check_text(object_name if object_name is not None else to, "object_name")
    oid = _check_text(object_id if object_id is not None else obj, "object_id")
    a = _check_text(frm, "frm")
    b = _check_text(to, "to")
    notes = [_check_text(c, "comments") for c in comments]
    value = _sample(source, frm, to, tt)
    q = np.reshape(value.rotation.as_quat(), (-1, 4))
    epochs = round_trip_epochs(tt, ts, digits)
    created = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    out = [f"CCSDS_AEM_VERS = {version}"]
    out += [f"COMMENT {c}" for c in notes]
    out += [f"CREATION_DATE = {created}", f"ORIGINATOR = {_check_text(originator, 'originator')}",
            "", "META_START", f"OBJECT_NAME = {obj}", f"OBJECT_ID = {oid}"]
    if center_name is not None:
        out.append(f"CENTER_NAME = {_check_text(center_name, 'center_name')}")
    out += [f"REF_FRAME_A = {a}", f"REF_FRAME_B = {b}"]
    if version == "1.0":
        out.append("ATTITUDE_DIR = A2B")
    out += [f"TIME_SYSTEM = {ts}", f"START_TIME = {epochs[0]}",
            f"USEABLE_START_TIME = {epochs[0]}", f"USEABLE_STOP_TIME = {epochs[-1]}",
            f"STOP_TIME = {epochs[-1]}", "ATTITUDE_TYPE = QUATERNION"]
    if version == "1.0":
        out.append("QUATERNION_TYPE = LAST")
    out += ["INTERPOLATION_METHOD = LINEAR", "META_STOP", "", "DATA_START"]
    out += [e + " " + " ".join(f"{v:.16e}" for v in row)
            for e, row in zip(epochs, q.tolist(), strict=True)]
    out.append("DATA_STOP")
    with open(os.fspath(path), "w", encoding="utf-8", newline="\n") as f:
        f.write("\n".join(out) + "\n")
