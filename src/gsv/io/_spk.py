"""JPL SPK ephemerides (DAF/SPK) as a graph of bodies: :func:`read_spk`, :func:`spk_summary`.

Nodes are bodies named as SPICE names them (``"EARTH"``, ``"MARS BARYCENTER"``; unknown ids keep
their number, ``"-82"``). Edge ``center -> target`` holds the target's position (m) and velocity
(m/s) relative to the center in J2000 axes, identity rotation; times are TDB seconds past J2000
(SPICE ET). Segment types: 2 and 3 (Chebyshev, planetary ephemerides: coefficients stay in the
memory-mapped file, opening reads only the summary records and the first and last record of
each segment), 5 (discrete states under two-body motion, blended as CSPICE's ``SPKE05``), 8
and 9 (Lagrange), 12 and 13 (Hermite) over equally or unequally spaced states
(spacecraft trajectories: :class:`~gsv.timelines.LagrangeTimeline`, windows as CSPICE's), 18
(ESA's orbit files: Hermite or Lagrange packets, windows shrinking near the ends as CSPICE's
``SPKR18``: a :class:`~gsv.timelines.PiecewiseTimeline` of LagrangeTimelines) and 20 (Chebyshev
velocity; its integral, the position, becomes one more Chebyshev series per record).

Priority (SPICE's rule): among the segments for one target, the one loaded last (later in its
file, or from a later file) whose window holds the time answers. Every edge is one
:class:`~gsv.io._daf.SegmentStack` that applies the rule, so a plain ``relationship()`` query
gets SPICE's answer. When a target has segments relative to two centers (the same target
relative to the Earth in one kernel and to the Sun in another), each center gets an edge that
answers only where its segments win: ``per_time=True`` queries then take, at each time, the
one edge that has data, as SPICE does.

Segment frames: J2000 as stored; the other built-in inertial frames (ECLIPJ2000, B1950, FK4,
GALACTIC, the DE-nnn frames, MARSIAU) are rotated into J2000 by their fixed matrix (that
segment's coefficients are then copied); any other frame raises :class:`FormatError`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..relations import Relationship, Transform
from ..timelines import ChebyshevTimeline, LagrangeTimeline, PiecewiseTimeline, Timeline
from ..timelines._kepler import propagate
from ..timelines._timeline import WindowedTimeline
from ._daf import DAF, Descriptor, SegmentStack, open_daf
from ._format import FormatError
from ._naif import frame_name, inertial_to_j2000, naif_name

__all__ = ["SpkSegment", "SpkSummary", "kernel_comments", "read_spk", "spk_summary"]

Progress = Callable[[int, int], Any] | None
_KM = 1000.0
_J2000 = datetime(2000, 1, 1, 12)  # TDB calendar (what brief prints by default)
_J2000_JD = 2451545.0
_DAY = 86400.0


@dataclass(frozen=True)
class SpkSegment:
    """One SPK segment as its descriptor states it (``brief``'s view of a kernel).

    ``target``, ``center``, ``frame`` NAIF ids, ``type`` the SPK data type, ``start`` and
    ``end`` its window (TDB seconds past J2000), ``file``, ``index`` (0-based, file order) and
    ``name`` (the segment identifier)."""

    file: str
    index: int
    name: str
    target: int
    center: int
    frame: int
    type: int
    start: float
    end: float

    @property
    def target_name(self) -> str:
        return naif_name(self.target)

    @property
    def center_name(self) -> str:
        return naif_name(self.center)

    @property
    def frame_name(self) -> str:
        return frame_name(self.frame)

    @property
    def label(self) -> str:
        return f"{os.path.basename(self.file)}#{self.index + 1} ({self.name or 'unnamed'})"


class SpkSummary(list[SpkSegment]):
    """The segments of one or more SPK files in load order; ``str()`` is a table like
    NAIF's ``brief`` (body, center, frame, type, coverage as TDB calendar dates)."""

    def __str__(self) -> str:
        def day(t: float) -> str:
            try:
                return (_J2000 + timedelta(seconds=t)).strftime("%Y-%m-%d %H:%M:%S")
            except OverflowError:
                return f"{t:.6g} s"

        rows = [f"{'body':28s} {'center':28s} {'frame':10s} type  coverage (TDB)"]
        for s in self:
            rows.append(f"{s.target_name + f' ({s.target})':28s} "
                        f"{s.center_name + f' ({s.center})':28s} {s.frame_name:10s} "
                        f"{s.type:4d}  {day(s.start)} .. {day(s.end)}")
        return "\n".join(rows)


def _paths(paths: Any) -> list[str]:
    if isinstance(paths, str | bytes | os.PathLike):
        return [os.fsdecode(paths)]
    if isinstance(paths, Sequence) and paths:
        out = []
        for p in paths:
            if not isinstance(p, str | bytes | os.PathLike):
                raise ArgumentTypeError(f"read_spk: expected file paths; got {type(p).__name__} "
                                        f"{p!r}")
            out.append(os.fsdecode(p))
        return out
    raise ArgumentTypeError(
        f"read_spk: expected a path or a non-empty list of paths; got {type(paths).__name__}"
    )


def _segments(daf: DAF) -> list[tuple[SpkSegment, Descriptor]]:
    out = []
    for d in daf.descriptors:
        start, end = d.doubles
        target, center, frame, kind, _, _ = d.ints
        seg = SpkSegment(daf.path, d.index, d.name, target, center, frame, kind, start, end)
        if not (np.isfinite(start) and np.isfinite(end) and start <= end):
            raise FormatError(
                f"segment {seg.label}: window [{start!r}, {end!r}] goes backwards or is not "
                "finite; expected start <= end (TDB seconds past J2000)",
                path=daf.path, record=d.record,
            )
        out.append((seg, d))
    return out


def kernel_comments(path: Any) -> str:
    """The comment area of a DAF kernel (SPK or CK: what NAIF's ``commnt -r`` prints), lines
    joined by newlines."""
    return DAF(os.fspath(path)).comments()


def spk_summary(paths: Any) -> SpkSummary:
    """The segments of one SPK file or of several (in load order), without reading data."""
    out = SpkSummary()
    for p in _paths(paths):
        out.extend(s for s, _ in _segments(open_daf(p, "SPK")))
    return out


def _whole(x: float, what: str, seg: SpkSegment, d: Descriptor, low: int) -> int:
    if not (np.isfinite(x) and x == int(x) and x >= low):
        raise FormatError(f"segment {seg.label}: {what} is {x!r}, expected a whole number >= "
                          f"{low}", path=seg.file, record=d.record)
    return int(x)


def _chebyshev(daf: DAF, seg: SpkSegment, d: Descriptor) -> Timeline:
    """Types 2 and 3: records of (MID, RADIUS, coefficients); directory INIT, INTLEN, RSIZE, N."""
    first, last = d.ints[-2], d.ints[-1]
    if last - first + 1 < 4:
        raise FormatError(f"segment {seg.label}: {last - first + 1} double words, expected at "
                          "least the 4 of the record directory", path=seg.file, record=d.record)
    init, intlen, rsize_f, n_f = (float(x) for x in daf.array(last - 3, last))
    rsize = _whole(rsize_f, "the record size RSIZE", seg, d, 3)
    n = _whole(n_f, "the record count N", seg, d, 1)
    comps = 3 if seg.type == 2 else 6
    if (rsize - 2) % comps or rsize - 2 < comps:
        raise FormatError(
            f"segment {seg.label}: record size {rsize} does not fit type {seg.type} "
            f"(expected 2 + {comps} x number of coefficients)", path=seg.file, record=d.record,
        )
    if n * rsize + 4 != last - first + 1:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {n} records of {rsize} doubles "
            f"+ 4 is {n * rsize + 4} double words, but the segment has {last - first + 1}",
            path=seg.file, record=d.record,
        )
    if not (np.isfinite(init) and np.isfinite(intlen) and intlen > 0):
        raise FormatError(f"segment {seg.label}: INIT {init!r}, INTLEN {intlen!r}; expected "
                          "finite numbers, INTLEN > 0", path=seg.file, record=d.record)
    data = daf.array(first, last - 4).reshape(n, rsize)
    tol = _check_records_cover(seg, d, init, intlen * n)
    for r in (0, n - 1):
        mid, radius = float(data[r, 0]), float(data[r, 1])
        if not (abs(mid - (init + (r + 0.5) * intlen)) <= tol and abs(2 * radius - intlen) <= tol):
            raise FormatError(
                f"segment {seg.label}: record {r + 1} has MID {mid!r}, RADIUS {radius!r}; "
                f"expected {init + (r + 0.5) * intlen!r} and {intlen / 2!r} (INIT {init!r}, "
                f"INTLEN {intlen!r})", path=seg.file, record=(first - 1 + r * rsize) // 128 + 1,
            )
    k = (rsize - 2) // comps
    pos = data[:, 2 : 2 + 3 * k].reshape(n, 3, k).transpose(0, 2, 1)
    vel = None if seg.type == 2 else data[:, 2 + 3 * k :].reshape(n, 3, k).transpose(0, 2, 1)
    copy = False
    if seg.frame != 1:
        rot = _frame_matrix(seg, d)
        pos = pos @ rot.T
        vel = None if vel is None else vel @ rot.T
        copy = True
    return ChebyshevTimeline(
        Transform, init, intlen, pos, velocity_coefficients=vel, position_scale=_KM,
        name=f"{seg.label}: {seg.center_name} -> {seg.target_name} (SPK type {seg.type})",
        copy=copy,
    )


def _states_trailer(daf: DAF, seg: SpkSegment, d: Descriptor
                    ) -> tuple[int, int, int, float, int]:
    """A discrete-state segment's (types 5, 8, 9, 12, 13) first and last addresses, size, the
    number before N in its trailer (GM, the degree, the window size - 1), and N."""
    first, last = d.ints[-2], d.ints[-1]
    size = last - first + 1
    if size < 2:
        raise FormatError(f"segment {seg.label}: {size} double words, expected at least 2",
                          path=seg.file, record=d.record)
    stored, n_f = (float(x) for x in daf.array(last - 1, last))
    return first, last, size, stored, _whole(n_f, "the number of states N", seg, d, 1)


def _discrete(daf: DAF, seg: SpkSegment, d: Descriptor) -> Timeline:
    """Types 8, 9 (Lagrange) and 12, 13 (Hermite): N states (km, km/s) at epochs, unequally
    spaced (9, 13: N epochs and a directory of every 100th) or equally (8, 12: first epoch
    and step); then the degree (8, 9) or the window size - 1 (12, 13), and N."""
    first, last, size, stored_f, n = _states_trailer(daf, seg, d)
    hermite = seg.type in (12, 13)
    stored = _whole(stored_f, "the window size - 1" if hermite else "the polynomial degree",
                    seg, d, 0 if hermite else 1)
    equal = seg.type in (8, 12)
    want = 6 * n + (4 if equal else n + (n - 1) // 100 + 2)
    if want != size:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {n} states make {want} double "
            f"words in a type {seg.type} segment, but it has {size}",
            path=seg.file, record=d.record,
        )
    window = stored + 1
    if window > n:
        raise FormatError(
            f"segment {seg.label}: a window of {window} states, but the segment holds {n}",
            path=seg.file, record=d.record,
        )
    data = daf.array(first, last)
    states = np.asarray(data[: 6 * n], dtype=np.float64).reshape(n, 6)
    if equal:
        begin, step = (float(x) for x in data[6 * n : 6 * n + 2])
        if not (np.isfinite(begin) and np.isfinite(step) and step > 0):
            raise FormatError(f"segment {seg.label}: first epoch {begin!r}, step {step!r}; "
                              "expected finite numbers, step > 0", path=seg.file,
                              record=d.record)
        epochs: FloatArray = begin + step * np.arange(n, dtype=np.float64)
    else:
        epochs = np.asarray(data[6 * n : 7 * n], dtype=np.float64)
        _check_epochs(seg, epochs, first - 1 + 6 * n, "state")
    _check_states(seg, states, first - 1, "state")
    _check_window(seg, d, epochs)
    pos, vel = states[:, :3], states[:, 3:]
    if seg.frame != 1:
        rot = _frame_matrix(seg, d)
        pos, vel = pos @ rot.T, vel @ rot.T
    return LagrangeTimeline(
        epochs, pos, velocities=vel, degree=2 * window - 1 if hermite else stored,
        method="hermite" if hermite else "lagrange", position_scale=_KM,
        start=max(seg.start, float(epochs[0])), end=min(seg.end, float(epochs[-1])),
        name=f"{seg.label}: {seg.center_name} -> {seg.target_name} (SPK type {seg.type})",
    )


def _check_records_cover(seg: SpkSegment, d: Descriptor, init: float, span: float) -> float:
    """The descriptor's window inside the records' coverage ``[init, init + span]`` (to 1e-9
    of their scale: the tolerance, returned)."""
    tol = 1e-9 * max(abs(init), span, 1.0)
    if seg.start < init - tol or seg.end > init + span + tol:
        raise FormatError(
            f"segment {seg.label}: window [{seg.start!r}, {seg.end!r}] is outside its records' "
            f"coverage [{init!r}, {init + span!r}]", path=seg.file, record=d.record,
        )
    return tol


def _check_epochs(seg: SpkSegment, epochs: FloatArray, offset: int, what: str) -> None:
    """Epochs finite and strictly increasing; ``offset``: the double words before the first
    (0-based address, for the record of an error)."""
    bad = np.flatnonzero(~(np.diff(epochs) > 0))
    if bad.size or not np.all(np.isfinite(epochs)):
        k = int(bad[0]) + 1 if bad.size else int(np.flatnonzero(~np.isfinite(epochs))[0])
        raise FormatError(
            f"segment {seg.label}: epochs go backwards at {what} {k + 1} "
            f"({float(epochs[k])!r} after {float(epochs[max(k - 1, 0)])!r}); expected "
            "increasing TDB seconds", path=seg.file, record=(offset + k) // 128 + 1,
        )


def _check_states(seg: SpkSegment, rows: FloatArray, offset: int, what: str) -> None:
    """Every row (a state, a packet) finite; ``offset`` as in :func:`_check_epochs`."""
    if not np.all(np.isfinite(rows)):
        k = int(np.flatnonzero(~np.all(np.isfinite(rows), axis=1))[0])
        raise FormatError(f"segment {seg.label}: {what} {k + 1} is not finite", path=seg.file,
                          record=(offset + rows.shape[1] * k) // 128 + 1)


def _check_window(seg: SpkSegment, d: Descriptor, epochs: FloatArray) -> None:
    """The descriptor's window inside the epochs (to 1e-9 of their scale)."""
    tol = 1e-9 * max(abs(float(epochs[0])), float(epochs[-1] - epochs[0]), 1.0)
    if seg.start < epochs[0] - tol or seg.end > epochs[-1] + tol:
        raise FormatError(
            f"segment {seg.label}: window [{seg.start!r}, {seg.end!r}] is outside its "
            f"states' epochs [{float(epochs[0])!r}, {float(epochs[-1])!r}]",
            path=seg.file, record=d.record,
        )


class _PositionVelocity(Timeline):
    """``T_A_B(t)`` taking its translation from ``position`` and its velocity from the
    translation of ``velocity`` (two interpolations of one coverage: SPK type 18 subtype 0
    interpolates velocity and acceleration separately from position and velocity, as CSPICE's
    ``SPKE18`` does, instead of differentiating the position's polynomial)."""

    def __init__(self, position: Timeline, velocity: Timeline, *, name: str) -> None:
        super().__init__(Transform, name=name)
        self.position = position
        self.velocity = velocity

    @property
    def coverage(self) -> tuple[float, float]:
        return self.position.coverage

    def _inside(self, tt: FloatArray) -> Relationship:
        p = self.position._query(tt)[0]
        v = self.velocity._query(tt)[0]
        assert isinstance(p, Transform) and isinstance(v, Transform)
        shape = tt.shape
        m = np.array(p.as_matrix(), dtype=np.float64).reshape(shape + (4, 4))
        vel = np.asarray(v.translation, dtype=np.float64).reshape(shape + (3,))
        rate = np.concatenate([vel, np.zeros_like(vel)], axis=-1)
        return Transform.core.new(m, None, True, rate)


def _type18_windows(n: int, size: int) -> list[tuple[int, int, int, int]]:
    """CSPICE ``SPKR18``'s windows of an SPK type 18 segment of ``n`` packets and even window
    ``size``, grouped: ``(k0, k1, first, last)`` 0-based, the intervals ``[t_k, t_k+1]`` for
    ``k0 <= k <= k1`` interpolated through packets ``first..last``; ``first`` is -1 for the
    intervals of the full, sliding window. Near the ends the window shrinks (it is not
    shifted as in types 9 and 13): ``size / 2`` packets on each side of the interval, or as
    many as there are."""
    half = size // 2
    out: list[tuple[int, int, int, int]] = []
    for k in range(n - 1):
        left, right = min(half, k + 1), min(half, n - k - 1)
        first, last = (-1, -1) if left == right == half else (k - left + 1, k + right)
        if out and out[-1][2:] == (first, last):
            out[-1] = (out[-1][0], k, first, last)
        else:
            out.append((k, k, first, last))
    return out


def _type18(daf: DAF, seg: SpkSegment, d: Descriptor) -> Timeline:
    """Type 18 (ESA's MEX/Rosetta orbit files): N packets at N epochs (a directory of every
    100th), then the subtype, the window size, N. Subtype 0: packets of position, velocity
    (its derivative), velocity, acceleration (km, km/s, km/s^2), Hermite interpolation of
    each pair; subtype 1: position and velocity, Lagrange interpolation of each."""
    first, last = d.ints[-2], d.ints[-1]
    size = last - first + 1
    if size < 3:
        raise FormatError(f"segment {seg.label}: {size} double words, expected at least 3",
                          path=seg.file, record=d.record)
    sub_f, win_f, n_f = (float(x) for x in daf.array(last - 2, last))
    if sub_f not in (0.0, 1.0):
        raise FormatError(
            f"segment {seg.label}: SPK type 18 subtype {sub_f!r}; expected 0 (Hermite, "
            "12-element packets) or 1 (Lagrange, 6-element packets)",
            path=seg.file, record=d.record,
        )
    hermite = sub_f == 0.0
    n = _whole(n_f, "the number of packets N", seg, d, 2)
    window = _whole(win_f, "the window size", seg, d, 2)
    most = 8 if hermite else 16  # CSPICE's MAXDEG 15
    if window % 2 or window > most:
        raise FormatError(
            f"segment {seg.label}: window size {window}; expected an even number from 2 to "
            f"{most} (subtype {int(sub_f)}, as CSPICE reads it)", path=seg.file,
            record=d.record,
        )
    packet = 12 if hermite else 6
    want = n * packet + n + (n - 1) // 100 + 3
    if want != size:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {n} packets of {packet} "
            f"doubles make {want} double words (with epochs and directory), but the segment "
            f"has {size}", path=seg.file, record=d.record,
        )
    data = daf.array(first, last)
    packets = np.asarray(data[: n * packet], dtype=np.float64).reshape(n, packet)
    epochs = np.asarray(data[n * packet : n * packet + n], dtype=np.float64)
    _check_epochs(seg, epochs, first - 1 + n * packet, "packet")
    _check_states(seg, packets, first - 1, "packet")
    _check_window(seg, d, epochs)
    if seg.frame != 1:
        rot = _frame_matrix(seg, d)
        packets = (packets.reshape(n, -1, 3) @ rot.T).reshape(n, packet)
    label = f"{seg.label}: {seg.center_name} -> {seg.target_name} (SPK type 18)"

    def piece(lo: int, hi: int, a: int, b: int) -> Timeline:
        k = slice(None) if a < 0 else slice(a, b + 1)
        w = window if a < 0 else b - a + 1
        t = epochs[k]
        start, end = float(epochs[lo]), float(epochs[hi + 1])
        if not hermite:
            return LagrangeTimeline(t, packets[k, :3], velocities=packets[k, 3:], degree=w - 1,
                                    position_scale=_KM, start=start, end=end, name=label)
        pos, vel = (LagrangeTimeline(t, packets[k, j : j + 3], velocities=packets[k, j + 3 : j + 6],
                                     degree=2 * w - 1, method="hermite", position_scale=_KM,
                                     start=start, end=end, name=label) for j in (0, 6))
        return _PositionVelocity(pos, vel, name=label)

    pieces = [piece(*g) for g in _type18_windows(n, window)]
    return pieces[0] if len(pieces) == 1 else PiecewiseTimeline(pieces, name=label)


class _TwoBodyStates(WindowedTimeline):
    """SPK type 5: discrete states under two-body motion (CSPICE ``SPKR05``/``SPKE05``).
    Between two states each is propagated to ``t`` (universal variables, the segment's GM)
    and the two are blended with ``w = (1 + cos(pi (t - t1) / (t2 - t1))) / 2``: position
    ``w p1 + (1 - w) p2``, velocity ``w v1 + (1 - w) v2 + dw/dt (p1 - p2)``; before the first
    state or after the last (the segment's window may reach past them) the nearest state is
    propagated alone. Positions and velocities in km and km/s, as stored; the Transform in m."""

    def __init__(self, epochs: FloatArray, pos: FloatArray, vel: FloatArray, gm: float,
                 start: float, end: float, name: str) -> None:
        super().__init__(Transform, name=name)
        self._set_window(start, end)
        self.epochs, self.pos, self.vel, self.gm = epochs, pos, vel, gm

    def _propagated(self, k: np.ndarray[Any, Any], tt: FloatArray) -> tuple[FloatArray, ...]:
        """State ``k[i]`` propagated to ``tt[i]`` (one propagation per state used)."""
        r = np.empty(tt.shape + (3,))
        v = np.empty(tt.shape + (3,))
        for j in np.unique(k).tolist():
            sel = k == j
            r[sel], v[sel] = propagate(self.pos[j], self.vel[j], self.gm,
                                       tt[sel] - self.epochs[j])
        return r, v

    def _inside(self, tt: FloatArray) -> Transform:
        shape = tt.shape
        t = tt.reshape(-1)
        n = len(self.epochs)
        i = np.searchsorted(self.epochs, t, "right") - 1  # the last epoch at or before t
        alone = (i < 0) | (i >= n - 1)
        first = np.clip(i, 0, n - 1)  # before the first state: the first, after the last: it
        r, v = self._propagated(first, t)
        if not np.all(alone):
            pair = ~alone
            j = i[pair]
            t1, t2 = self.epochs[j], self.epochs[j + 1]
            r2, v2 = self._propagated(j + 1, t[pair])
            darg = np.pi / (t2 - t1)
            arg = (t[pair] - t1) * darg
            w = (0.5 + 0.5 * np.cos(arg))[:, None]
            dw = (-0.5 * darg * np.sin(arg))[:, None]
            r1, v1 = r[pair], v[pair]
            r[pair] = w * r1 + (1 - w) * r2
            v[pair] = w * v1 + (1 - w) * v2 + dw * (r1 - r2)
        m = np.zeros((len(t), 4, 4))
        m[:, :3, :3] = np.eye(3)
        m[:, :3, 3] = r * _KM
        m[:, 3, 3] = 1.0
        rate = np.concatenate([v * _KM, np.zeros_like(v)], axis=-1)
        return Transform.core.new(m.reshape(shape + (4, 4)), None, True,
                                  rate.reshape(shape + (6,)))


def _type05(daf: DAF, seg: SpkSegment, d: Descriptor) -> Timeline:
    """Type 5 (discrete states, two-body propagation): N states (km, km/s), N epochs, a
    directory of every 100th epoch, then GM (km^3/s^2) and N."""
    first, last, size, gm, n = _states_trailer(daf, seg, d)
    want = 7 * n + (n - 1) // 100 + 2
    if want != size:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {n} states make {want} double "
            f"words in a type 5 segment, but it has {size}", path=seg.file, record=d.record)
    if not (np.isfinite(gm) and gm > 0):
        raise FormatError(f"segment {seg.label}: GM {gm!r} km^3/s^2; expected a finite number "
                          "> 0", path=seg.file, record=d.record)
    data = daf.array(first, last)
    states = np.asarray(data[: 6 * n], dtype=np.float64).reshape(n, 6)
    epochs = np.asarray(data[6 * n : 7 * n], dtype=np.float64)
    _check_epochs(seg, epochs, first - 1 + 6 * n, "state")
    _check_states(seg, states, first - 1, "state")
    pos, vel = states[:, :3], states[:, 3:]
    if np.any(np.linalg.norm(np.cross(pos, vel), axis=1) == 0):
        k = int(np.flatnonzero(np.linalg.norm(np.cross(pos, vel), axis=1) == 0)[0])
        raise FormatError(f"segment {seg.label}: state {k + 1} is rectilinear or at the "
                          "center (no conic through it)", path=seg.file,
                          record=(first - 1 + 6 * k) // 128 + 1)
    if seg.frame != 1:  # two-body motion commutes with a fixed rotation
        rot = _frame_matrix(seg, d)
        pos, vel = pos @ rot.T, vel @ rot.T
    return _TwoBodyStates(
        epochs, np.ascontiguousarray(pos), np.ascontiguousarray(vel), gm, seg.start, seg.end,
        name=f"{seg.label}: {seg.center_name} -> {seg.target_name} (SPK type 5)")


def _type20(daf: DAF, seg: SpkSegment, d: Descriptor) -> Timeline:
    """Type 20 (Chebyshev velocity only, some JPL ephemerides): records of, per component,
    the velocity's Chebyshev coefficients and the position at the record's midpoint; then
    DSCALE (km per distance unit), TSCALE (seconds per time unit), INITJD and INITFR (the
    first record's start, Julian date TDB in two parts), INTLEN (days per record), RSIZE, N.
    The position is the velocity series' integral, zero at the midpoint, plus that position
    (CSPICE's ``SPKE20``): its Chebyshev series is formed once per record (``chebint``)."""
    first, last = d.ints[-2], d.ints[-1]
    if last - first + 1 < 7:
        raise FormatError(f"segment {seg.label}: {last - first + 1} double words, expected at "
                          "least the 7 of the segment's trailer", path=seg.file,
                          record=d.record)
    dscale, tscale, initjd, initfr, intlen, rsize_f, n_f = (
        float(x) for x in daf.array(last - 6, last))
    rsize = _whole(rsize_f, "the record size RSIZE", seg, d, 6)
    n = _whole(n_f, "the record count N", seg, d, 1)
    if rsize % 3:
        raise FormatError(
            f"segment {seg.label}: record size {rsize} does not fit type 20 (expected 3 x "
            "(number of coefficients + 1))", path=seg.file, record=d.record,
        )
    if n * rsize + 7 != last - first + 1:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {n} records of {rsize} doubles "
            f"+ 7 is {n * rsize + 7} double words, but the segment has {last - first + 1}",
            path=seg.file, record=d.record,
        )
    numbers = (dscale, tscale, initjd, initfr, intlen)
    if not (all(np.isfinite(numbers)) and dscale > 0 and tscale > 0 and intlen > 0):
        raise FormatError(
            f"segment {seg.label}: DSCALE {dscale!r}, TSCALE {tscale!r}, INITJD {initjd!r}, "
            f"INITFR {initfr!r}, INTLEN {intlen!r}; expected finite numbers, DSCALE, TSCALE "
            "and INTLEN > 0", path=seg.file, record=d.record,
        )
    init = ((initjd - _J2000_JD) + initfr) * _DAY
    step = intlen * _DAY
    _check_records_cover(seg, d, init, step * n)
    data = np.asarray(daf.array(first, last - 7), dtype=np.float64).reshape(n, 3, rsize // 3)
    if not np.all(np.isfinite(data)):
        r = int(np.flatnonzero(~np.all(np.isfinite(data), axis=(1, 2)))[0])
        raise FormatError(f"segment {seg.label}: record {r + 1} is not finite", path=seg.file,
                          record=(first - 1 + r * rsize) // 128 + 1)
    vel = data[:, :, :-1].transpose(0, 2, 1) / tscale  # (n, k, 3): distance units per second
    mid = data[:, :, -1]  # (n, 3)
    # the integral over tau (t = mid + radius tau), zero at tau = 0, plus the midpoint position
    pos = np.polynomial.chebyshev.chebint(vel, lbnd=0.0, scl=0.5 * step, axis=1)
    pos[:, 0, :] += mid
    if seg.frame != 1:
        rot = _frame_matrix(seg, d)
        pos, vel = pos @ rot.T, vel @ rot.T
    return ChebyshevTimeline(
        Transform, init, step, pos, velocity_coefficients=vel, position_scale=_KM * dscale,
        name=f"{seg.label}: {seg.center_name} -> {seg.target_name} (SPK type 20)",
    )


def _frame_matrix(seg: SpkSegment, d: Descriptor) -> FloatArray:
    rot = inertial_to_j2000(seg.frame)
    if rot is None:
        raise FormatError(
            f"segment {seg.label}: frame {seg.frame_name} ({seg.frame}) is not an inertial "
            "frame read_spk knows; supported: J2000 (1) and the built-in inertial frames "
            "1-21 (ECLIPJ2000 17, B1950 2, GALACTIC 13, ...)", path=seg.file, record=d.record,
        )
    return rot


_BUILDERS: dict[int, Callable[[DAF, SpkSegment, Descriptor], Timeline]] = {
    2: _chebyshev,
    3: _chebyshev,
    5: _type05,
    8: _discrete,
    9: _discrete,
    12: _discrete,
    13: _discrete,
    18: _type18,
    20: _type20,
}


def _build(daf: DAF, seg: SpkSegment, d: Descriptor, unsupported: str) -> Timeline | None:
    builder = _BUILDERS.get(seg.type)
    if builder is None:
        if unsupported == "skip":
            return None
        raise FormatError(
            f"segment {seg.label} ({seg.target_name} relative to {seg.center_name}) has SPK "
            f"type {seg.type}; supported types: {', '.join(str(t) for t in sorted(_BUILDERS))} "
            "(pass unsupported='skip' to leave such segments out)",
            path=seg.file, record=d.record,
        )
    return builder(daf, seg, d)


def _stack_segments(source: Any) -> list[tuple[SpkSegment, Timeline]] | None:
    """The (segment, timeline) pairs of an edge read_spk built (None for other edges)."""
    if not isinstance(source, SegmentStack):
        return None
    out = [x for x in source.segments if isinstance(x, tuple) and isinstance(x[0], SpkSegment)]
    return out if out and len(out) == len(source.segments) else None


def read_spk(
    paths: Any,
    *,
    into: BasisGSV[Transform] | None = None,
    name: str | None = None,
    unsupported: str = "raise",
    progress: Progress = None,
) -> BasisGSV[Transform]:
    """A graph of the bodies of one or more SPK kernels (see the module docstring).

    Parameters
    ----------
    paths
        One SPK file, or several in load order: where segments for one target overlap, the
        later file (and, within a file, the later segment) takes priority, as in SPICE.
    into
        An existing Transform GSV to add the bodies to (a graph from an earlier ``read_spk``
        call: its SPK edges are merged with the new kernels', the new ones loaded last, as
        ``furnsh`` would). Default: a new ``BasisGSV`` named ``name`` (default: the first
        file's name).
    unsupported
        ``"raise"`` (default): a segment of a type other than 2, 3, 8, 9, 12, 13, 18, 20 raises
        :class:`FormatError`; ``"skip"``: such segments are left out.
    progress
        ``progress(done, total)``, called once per segment read.

    Raises :class:`FormatError` for a bad file (nothing built, ``into`` unchanged);
    ``FileNotFoundError``/``OSError`` as ``open`` raises them.
    """
    files = _paths(paths)
    if unsupported not in ("raise", "skip"):
        raise InvalidArgumentError(f"read_spk: unsupported must be 'raise' or 'skip'; got "
                                   f"{unsupported!r}")
    if into is not None and (not isinstance(into, BasisGSV) or into.relation_type is not Transform):
        raise ArgumentTypeError(f"read_spk: into must be a Transform BasisGSV; got {into!r}")
    if progress is not None and not callable(progress):
        raise ArgumentTypeError("read_spk: progress must be a callable progress(done, total)")
    dafs = [open_daf(p, "SPK") for p in files]
    listed = [(daf, _segments(daf)) for daf in dafs]
    total = sum(len(s) for _, s in listed)
    built: list[tuple[SpkSegment, Timeline]] = []
    done = 0
    for daf, segs in listed:
        for seg, d in segs:
            tl = _build(daf, seg, d, unsupported)
            if tl is not None:
                built.append((seg, tl))
            done += 1
            if progress is not None and (done == total or done % max(1, total // 100) == 0):
                progress(done, total)
    g = into if into is not None else BasisGSV(
        name if name is not None else os.path.basename(files[0]), Transform)
    replaced = []
    if into is not None:
        targets = {s.target for s, _ in built}
        for e in into.edges:
            old = _stack_segments(e.source)
            if old is not None and old[0][0].target in targets:  # one target per stack
                replaced.append(e)
        # the earlier kernels' segments first: the new ones are loaded last
        earlier = {(s.file, s.index): (s, tl) for e in replaced
                   for s, tl in _stack_segments(e.source) or []}
        built = list(earlier.values()) + built
    stacks = _stacks(built)
    for e in replaced:
        g.remove_edge(e)
    for center, target, stack in stacks:
        g.add_edge(naif_name(center), naif_name(target), stack,
                   name=f"SPK {naif_name(center)} -> {naif_name(target)}")
    return g


def _stacks(built: list[tuple[SpkSegment, Timeline]]) -> list[tuple[int, int, SegmentStack]]:
    """One SegmentStack per (center, target), the priority taken over all of a target's
    segments in load order."""
    by_target: dict[int, list[tuple[SpkSegment, Timeline]]] = {}
    for s, tl in built:
        by_target.setdefault(s.target, []).append((s, tl))
    out = []
    for target, segs in by_target.items():
        centers = dict.fromkeys(s.center for s, _ in segs)
        windows = [(s.start, s.end) for s, _ in segs]
        labels = [f"{s.label} ({s.center_name} -> {s.target_name})" for s, _ in segs]
        for c in centers:
            pieces = [tl if s.center == c else None for s, tl in segs]
            stack = SegmentStack(
                Transform, pieces, windows, labels=labels, segments=segs,
                name=f"SPK {naif_name(c)} -> {naif_name(target)}",
            )
            out.append((c, target, stack))
    return out
