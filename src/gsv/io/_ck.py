"""C-kernels (DAF/CK) types 2 and 3 with their clocks and frames: :func:`read_ck`.

Type 2 holds intervals of constant angular velocity (:class:`CkType2Timeline`).

A type 3 segment holds pointing instances (SPICE quaternions, optionally angular velocities)
at encoded SCLK times, grouped in interpolation intervals: between two instances of one
interval the attitude turns at a constant rate about the fixed axis taking one to the next
(CSPICE ``cke03``), and the angular velocity, when stored, is interpolated linearly; between
intervals there is no data. Times are converted with the spacecraft's type 1 SCLK kernel
(``sce2c``: a query's ET becomes encoded ticks, and the fraction is taken in ticks as CSPICE
does).

Directions (SPICE's C-matrix ``C`` takes components in the reference frame to the
instrument frame, ``pxform(ref, inst, et) == C``): the edge ``ref -> inst`` holds
``T_ref_inst`` whose rotation takes instrument components to the reference frame, i.e.
``T_ref_inst.rotation.as_matrix() == C.T == pxform(inst, ref, et)``; its angular velocity is
the instrument's relative to the reference frame, in reference axes (the CK's own, when the
segment stores it; else the interpolation's).

Nodes are frame names: the segment's reference frame (a built-in frame such as ``J2000`` or
one the FK declares) and the instrument's CK frame (the FK frame of class 3 whose
``CLASS_ID`` is the instrument; without an FK the id as text, ``"-82000"``). Segments of one
instrument follow SPICE's priority: the later-loaded segment that has data at a time answers,
a gap between its interpolation intervals falling through to earlier segments.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..relations import Relationship, Transform
from ..timelines import Timeline
from ._daf import DAF, Descriptor, SegmentStack, open_daf
from ._fk import add_inertial_edges, fk_edges, frame_names, frame_table
from ._format import FormatError
from ._naif import frame_name, naif_name
from ._sclk import SpacecraftClock
from ._textkernel import TextKernel, read_text_kernel

__all__ = ["CkSegment", "CkType2Timeline", "CkType3Timeline", "ck_summary", "read_ck"]

Progress = Callable[[int, int], Any] | None


@dataclass(frozen=True)
class CkSegment:
    """One CK segment's descriptor: ``instrument`` and ``reference`` (frame) ids, ``type``,
    ``angular_velocity`` (stored or not), ``start`` and ``end`` in encoded SCLK ticks."""

    file: str
    index: int
    name: str
    instrument: int
    reference: int
    type: int
    angular_velocity: bool
    start: float
    end: float

    @property
    def label(self) -> str:
        return f"{os.path.basename(self.file)}#{self.index + 1} ({self.name or 'unnamed'})"

    @property
    def reference_name(self) -> str:
        """The reference frame's name for the built-in (inertial) frames (``"J2000"`` for 1),
        else its id as text."""
        return frame_name(self.reference)

    @property
    def clock(self) -> int:
        """The spacecraft clock the segment counts in when no frame kernel names one
        (``CK_<id>_SCLK``): the instrument id / 1000, truncated toward zero as SPICE divides
        (-82360 counts in -82's clock); an id above -1000 is its own clock."""
        return default_clock(self.instrument)


def default_clock(instrument: int) -> int:
    """SPICE's default clock of a CK instrument (see :attr:`CkSegment.clock`)."""
    return -(-instrument // 1000) if instrument <= -1000 else instrument


def _segments(daf: DAF) -> list[tuple[CkSegment, Descriptor]]:
    out = []
    for d in daf.descriptors:
        start, end = d.doubles
        inst, ref, kind, av, _, _ = d.ints
        seg = CkSegment(daf.path, d.index, d.name, inst, ref, kind, bool(av), start, end)
        if not (np.isfinite(start) and np.isfinite(end) and start <= end):
            raise FormatError(f"segment {seg.label}: window [{start!r}, {end!r}] goes "
                              "backwards or is not finite; expected start <= end (encoded SCLK)",
                              path=daf.path, record=d.record)
        out.append((seg, d))
    return out


def ck_summary(paths: Any) -> list[CkSegment]:
    """The segments of one CK file or several (in load order), without reading data."""
    files = [paths] if isinstance(paths, str | bytes | os.PathLike) else list(paths)
    return [s for p in files for s, _ in _segments(open_daf(os.fsdecode(p), "CK"))]


class CkType3Timeline(Timeline):
    """``T_ref_inst(t)`` of one CK type 3 segment (see the module docstring), read in place
    from the mapped file: ``quaternions`` (N, 4) SPICE (cos, axis-sine) and optionally
    ``angular_velocities`` (N, 3) at encoded ``ticks`` (N,), converted by ``clock``."""

    def __init__(
        self,
        ticks: FloatArray,
        quaternions: FloatArray,
        angular_velocities: FloatArray | None,
        clock: SpacecraftClock,
        *,
        name: str,
    ) -> None:
        super().__init__(Transform, name=name)
        self.ticks = ticks
        self.quaternions = quaternions
        self.angular_velocities = angular_velocities
        self.clock = clock
        ends = clock.to_et(np.array([ticks[0], ticks[-1]]))
        self._span = (float(ends[0]), float(ends[1]))

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span

    def _inside(self, tt: FloatArray) -> Relationship:
        tk = self.clock.from_et(tt)
        n = len(self.ticks)
        i = np.clip(np.searchsorted(self.ticks, tk, side="right") - 1, 0, n - 1)
        j = np.minimum(i + 1, n - 1)
        t0, t1 = self.ticks[i], self.ticks[j]
        step = t1 - t0
        frac = np.where(step > 0, (tk - t0) / np.where(step > 0, step, 1.0), 0.0)
        frac = np.clip(frac, 0.0, 1.0)
        q0 = np.asarray(self.quaternions[i], dtype=np.float64).reshape(-1, 4)
        q1 = np.asarray(self.quaternions[j], dtype=np.float64).reshape(-1, 4)
        # C1 C0^T = Exp(phi) (phi in instrument axes), the shortest turn, as CSPICE's raxisa
        qd = _qmul(q1, _conj(q0))
        qd[qd[:, 0] < 0] *= -1.0
        sine = np.linalg.norm(qd[:, 1:], axis=1)
        theta = 2.0 * np.arctan2(sine, qd[:, 0])
        axis = qd[:, 1:] / np.where(sine > 0, sine, 1.0)[:, None]
        phi = axis * theta[:, None]
        f = frac.reshape(-1, 1)
        half = 0.5 * f * theta[:, None]
        qi = np.concatenate([np.cos(half), np.sin(half) * axis], axis=1)
        r = np.swapaxes(_q2m(_qmul(qi, q0)), -1, -2)  # T_ref_inst's rotation: C^T
        shape = tt.shape
        if self.angular_velocities is not None:
            a0 = np.asarray(self.angular_velocities[i], dtype=np.float64).reshape(-1, 3)
            a1 = np.asarray(self.angular_velocities[j], dtype=np.float64).reshape(-1, 3)
            w = a0 + f * (a1 - a0)
        else:
            dt = (self.clock.to_et(t1) - self.clock.to_et(t0)).reshape(-1, 1)
            rate = np.where(dt > 0, 1.0 / np.where(dt > 0, dt, 1.0), 0.0)
            # dR/dt = [w]x R with R = C^T: w = -R phi / dt, in reference axes
            w = -np.einsum("nij,nj->ni", r, phi) * rate
        m = np.zeros(shape + (4, 4))
        m[..., :3, :3] = r.reshape(shape + (3, 3))
        m[..., 3, 3] = 1.0
        v = np.concatenate([np.zeros_like(w), w], axis=-1).reshape(shape + (6,))
        return Transform.core.new(m, None, True, v)


class CkType2Timeline(Timeline):
    """``T_ref_inst(t)`` of one CK type 2 segment: intervals ``[start_k, stop_k]`` (encoded
    ticks) of constant angular velocity ``w_k`` (rad/s, reference axes) from the attitude
    ``q_k`` at ``start_k``; ``C(t) = C_k Exp(-w_k dt)``, ``dt = (ticks - start_k) rate_k``
    (``rate_k`` seconds per tick), as CSPICE's ``cke02``. Read in place from the file."""

    def __init__(self, records: FloatArray, starts: FloatArray, clock: SpacecraftClock, *,
                 name: str) -> None:
        super().__init__(Transform, name=name)
        self.records = records
        self.starts = starts
        self.clock = clock
        self._span = (-np.inf, np.inf)  # the windows of the stack bound it

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span

    def _inside(self, tt: FloatArray) -> Relationship:
        tk = self.clock.from_et(tt).reshape(-1)
        k = np.clip(np.searchsorted(self.starts, tk, side="right") - 1, 0, len(self.starts) - 1)
        rec = np.asarray(self.records[k], dtype=np.float64).reshape(-1, 8)
        w = rec[:, 4:7]
        turn = w * ((tk - self.starts[k]) * rec[:, 7])[:, None]
        angle = np.linalg.norm(turn, axis=1)
        axis = turn / np.where(angle > 0, angle, 1.0)[:, None]
        half = 0.5 * angle[:, None]
        spin = np.concatenate([np.cos(half), np.sin(half) * axis], axis=1)
        r = _q2m(_qmul(spin, _conj(rec[:, :4])))  # R = C^T = Exp(w dt) C_k^T
        shape = tt.shape
        m = np.zeros(shape + (4, 4))
        m[..., :3, :3] = r.reshape(shape + (3, 3))
        m[..., 3, 3] = 1.0
        v = np.concatenate([np.zeros_like(w), w], axis=-1).reshape(shape + (6,))
        return Transform.core.new(m, None, True, v)


def _type2(daf: DAF, seg: CkSegment, d: Descriptor, clock: SpacecraftClock
           ) -> tuple[Timeline, list[tuple[float, float]]]:
    """A type 2 segment: N records (quaternion, angular velocity, seconds per tick), N
    interval starts, N stops, a directory of every 100th start."""
    first, last = d.ints[-2], d.ints[-1]
    size = last - first + 1
    n = max(1, (100 * size) // 1001)
    while n > 1 and 10 * n + (n - 1) // 100 > size:
        n -= 1
    while 10 * (n + 1) + n // 100 <= size:
        n += 1
    if 10 * n + (n - 1) // 100 != size:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {size} double words is not "
            "10 N + (N - 1) / 100 for any number of intervals N (type 2)",
            path=seg.file, record=d.record,
        )
    data = daf.array(first, last)
    records = data[: 8 * n].reshape(n, 8)
    starts = np.asarray(data[8 * n : 9 * n], dtype=np.float64)
    stops = np.asarray(data[9 * n : 10 * n], dtype=np.float64)
    ok = np.isfinite(starts) & np.isfinite(stops) & (starts <= stops)
    order = np.concatenate([[True], starts[1:] >= stops[:-1]])
    if not np.all(ok & order):
        k = int(np.flatnonzero(~(ok & order))[0])
        raise FormatError(
            f"segment {seg.label}: interval {k + 1} [{starts[k]!r}, {stops[k]!r}] goes "
            "backwards or overlaps the one before; expected increasing, disjoint intervals",
            path=seg.file, record=(first - 1 + 8 * n + k) // 128 + 1,
        )
    rec = np.asarray(records, dtype=np.float64)
    bad = ~((np.abs(np.linalg.norm(rec[:, :4], axis=1) - 1.0) < 1e-6) & (rec[:, 7] > 0))
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise FormatError(
            f"segment {seg.label}: record {k + 1} has quaternion norm "
            f"{np.linalg.norm(rec[k, :4])!r} and rate {rec[k, 7]!r}; expected unit "
            "quaternions and rates > 0 (seconds per tick)",
            path=seg.file, record=(first - 1 + 8 * k) // 128 + 1,
        )
    tl = CkType2Timeline(records, starts, clock, name=f"{seg.label}: CK type 2")
    lo = np.maximum(starts, seg.start)
    hi = np.minimum(stops, seg.end)
    keep = lo <= hi
    return tl, list(zip(clock.to_et(lo[keep]).tolist(), clock.to_et(hi[keep]).tolist(),
                        strict=True))


def _conj(q: FloatArray) -> FloatArray:
    out: FloatArray = q * np.array([1.0, -1.0, -1.0, -1.0])
    return out


def _qmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton products of SPICE quaternions (w, x, y, z), row by row."""
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=1)


def _q2m(q: FloatArray) -> FloatArray:
    """The rotation matrices (CSPICE's q2m) of SPICE quaternions, rows of (w, x, y, z),
    normalized first (SciPy's conversion)."""
    out: FloatArray = Rotation.from_quat(q, scalar_first=True).as_matrix()
    return out


def _whole(x: float, what: str, seg: CkSegment, d: Descriptor) -> int:
    if not (np.isfinite(x) and x == int(x) and x >= 1):
        raise FormatError(f"segment {seg.label}: {what} is {x!r}, expected a whole number >= 1",
                          path=seg.file, record=d.record)
    return int(x)


def _type3(daf: DAF, seg: CkSegment, d: Descriptor, clock: SpacecraftClock
           ) -> tuple[Timeline, list[tuple[float, float]]]:
    """A type 3 segment's timeline and its interpolation intervals (ET windows)."""
    first, last = d.ints[-2], d.ints[-1]
    size = last - first + 1
    if size < 2:
        raise FormatError(f"segment {seg.label}: {size} double words, expected at least 2",
                          path=seg.file, record=d.record)
    nints_f, n_f = (float(x) for x in daf.array(last - 1, last))
    n = _whole(n_f, "the number of pointing instances", seg, d)
    nints = _whole(nints_f, "the number of interpolation intervals", seg, d)
    rec = 7 if seg.angular_velocity else 4
    want = n * rec + n + (n - 1) // 100 + nints + (nints - 1) // 100 + 2
    if want != size or nints > n:
        raise FormatError(
            f"segment {seg.label}: record counts inconsistent: {n} instances of {rec} doubles "
            f"and {nints} intervals make {want} double words (with directories), but the "
            f"segment has {size}", path=seg.file, record=d.record,
        )
    data = daf.array(first, last)
    records = data[: n * rec].reshape(n, rec)
    ticks = data[n * rec : n * rec + n]
    o = n * rec + n + (n - 1) // 100
    starts = np.asarray(data[o : o + nints], dtype=np.float64)
    tk = np.asarray(ticks, dtype=np.float64)
    if not np.all(np.isfinite(tk)) or np.any(np.diff(tk) < 0):
        k = int(np.flatnonzero(~(np.diff(tk) >= 0))[0]) + 1 if n > 1 else 0
        raise FormatError(
            f"segment {seg.label}: pointing times go backwards at instance {k + 1} "
            f"({float(tk[k])!r} after {float(tk[max(k - 1, 0)])!r}); expected increasing "
            "encoded SCLK", path=seg.file, record=(first - 1 + n * rec + k) // 128 + 1,
        )
    at = np.searchsorted(tk, starts)
    if np.any(at >= n) or np.any(tk[np.minimum(at, n - 1)] != starts) or np.any(np.diff(at) <= 0):
        raise FormatError(
            f"segment {seg.label}: interpolation interval starts must be pointing instance "
            "times, increasing", path=seg.file, record=(first - 1 + o) // 128 + 1,
        )
    quats = records[:, :4]
    norms = np.linalg.norm(np.asarray(quats, dtype=np.float64), axis=1)
    if not np.all(np.abs(norms - 1.0) < 1e-6):
        k = int(np.flatnonzero(~(np.abs(norms - 1.0) < 1e-6))[0])
        raise FormatError(f"segment {seg.label}: quaternion {k + 1} has norm {float(norms[k])!r}; "
                          "expected unit quaternions", path=seg.file,
                          record=(first - 1 + k * rec) // 128 + 1)
    av = records[:, 4:7] if seg.angular_velocity else None
    tl = CkType3Timeline(tk, quats, av, clock, name=f"{seg.label}: CK type 3")
    # intervals: from a start to the last instance before the next start, inside the window
    last_idx = np.concatenate([at[1:] - 1, [n - 1]])
    lo = np.maximum(starts, seg.start)
    hi = np.minimum(tk[last_idx], seg.end)
    keep = lo <= hi
    lo_et = clock.to_et(lo[keep])
    hi_et = clock.to_et(hi[keep])
    return tl, list(zip(lo_et.tolist(), hi_et.tolist(), strict=True))


_BUILDERS = {2: _type2, 3: _type3}


def _clock_id(kernel: TextKernel | None, instrument: int) -> int:
    if kernel is not None and f"CK_{instrument}_SCLK" in kernel:
        return int(kernel.numbers(f"CK_{instrument}_SCLK", 1)[0])
    return default_clock(instrument)


def _kernel(paths: Any) -> TextKernel | None:
    if paths is None:
        return None
    if isinstance(paths, TextKernel):
        return paths
    return read_text_kernel(paths)


def read_ck(
    paths: Any,
    *,
    sclk: Any,
    fk: Any = None,
    into: BasisGSV[Transform] | None = None,
    name: str | None = None,
    centers: bool = False,
    unsupported: str = "raise",
    progress: Progress = None,
) -> BasisGSV[Transform]:
    """A graph of frames from C-kernels (types 2 and 3), their SCLK kernels and frame kernels.

    Parameters
    ----------
    paths
        One CK file or several, in load order (later segments take priority).
    sclk
        The SCLK kernel(s) (text, type 1) of the spacecraft clocks the CKs count in; the
        clock of instrument ``i`` is ``CK_<i>_SCLK`` from the FK, else ``i / 1000``
        truncated toward zero (SPICE's rule: -82360 counts in -82's clock).
    fk
        Frame kernel(s): names the CK frames (class 3, ``CLASS_ID`` = instrument id) and adds
        one constant edge per TK frame (see :func:`read_fk`).
    into
        A Transform GSV to add the edges to (default: a new one named ``name``).
    centers
        False (default): a CK edge starts at its reference frame's node (``"J2000"``). True:
        at the node of the CK frame's center body (``FRAME_<id>_CENTER`` in the FK, named as
        :func:`read_spk` names bodies), for J2000-referenced segments: SPK body nodes carry
        J2000 axes, so ``read_ck(..., into=read_spk(...), centers=True)`` makes one graph of
        bodies and frames (``g.relationship("PROBE_CAMERA", "SUN", t)`` is ``spkpos("SUN",
        t, "PROBE_CAMERA", "NONE", "PROBE")``).
    unsupported
        ``"raise"`` (default): a segment of a type other than 2, 3 raises
        :class:`FormatError`; ``"skip"``: such segments are left out (as
        :func:`read_spk`'s option; an instrument with no other segment gets no edge).
    progress
        ``progress(done, total)``, once per segment.

    Edge ``ref -> inst`` holds ``T_ref_inst`` with rotation ``pxform(inst, ref, et)`` (the
    C-matrix transposed). Each built-in inertial frame other than J2000 that a segment or a
    TK frame refers to (ECLIPJ2000, B1950, ...) gets its constant edge ``J2000 -> frame``
    (rotation ``pxform(frame, "J2000")``, as in :func:`read_fk`). Raises
    :class:`FormatError` for a bad kernel (nothing built).
    """
    files = [paths] if isinstance(paths, str | bytes | os.PathLike) else list(paths)
    if not files or not all(isinstance(p, str | bytes | os.PathLike) for p in files):
        raise ArgumentTypeError(f"read_ck: expected a path or a list of paths; got {paths!r}")
    if into is not None and (not isinstance(into, BasisGSV) or into.relation_type is not Transform):
        raise ArgumentTypeError(f"read_ck: into must be a Transform BasisGSV; got {into!r}")
    if unsupported not in ("raise", "skip"):
        raise InvalidArgumentError(f"read_ck: unsupported must be 'raise' or 'skip'; got "
                                   f"{unsupported!r}")
    if progress is not None and not callable(progress):
        raise ArgumentTypeError("read_ck: progress must be a callable progress(done, total)")
    clocks_kernel = _kernel(sclk)
    if clocks_kernel is None:
        raise ArgumentTypeError("read_ck: sclk= (the SCLK kernel path) is required")
    frames = _kernel(fk)
    names = frame_names(frames)
    ck_frames = {f.class_id: f.name for f in (frame_table(frames) if frames else {}).values()
                 if f.frame_class == 3}
    tk = fk_edges(frames) if frames is not None else []
    dafs = [open_daf(os.fsdecode(p), "CK") for p in files]
    listed = [(daf, _segments(daf)) for daf in dafs]
    total = sum(len(s) for _, s in listed)
    clocks: dict[int, SpacecraftClock] = {}
    # instrument -> [(reference, timeline, windows, label)] in load order
    by_inst: dict[int, list[tuple[int, Timeline, list[tuple[float, float]], str]]] = {}
    done = 0
    for daf, segs in listed:
        for seg, d in segs:
            builder = _BUILDERS.get(seg.type)
            if builder is None and unsupported == "raise":
                raise FormatError(
                    f"segment {seg.label} (instrument {seg.instrument}) has CK type "
                    f"{seg.type}; supported types: "
                    f"{', '.join(str(t) for t in sorted(_BUILDERS))} (pass unsupported='skip' "
                    "to leave such segments out)", path=seg.file, record=d.record,
                )
            if builder is not None:
                cid = _clock_id(frames, seg.instrument)
                if cid not in clocks:
                    clocks[cid] = SpacecraftClock(clocks_kernel, cid)
                tl, windows = builder(daf, seg, d, clocks[cid])
                by_inst.setdefault(seg.instrument, []).append(
                    (seg.reference, tl, windows, seg.label))
            done += 1
            if progress is not None and (done == total or done % max(1, total // 100) == 0):
                progress(done, total)
    edges: list[tuple[str, str, Any, str]] = []
    centre_of = {f.class_id: f.center for f in (frame_table(frames) if frames else {}).values()
                 if f.frame_class == 3}
    for inst, parts in by_inst.items():
        inst_name = ck_frames.get(inst, str(inst))
        if centers and inst not in centre_of:
            raise InvalidArgumentError(
                f"read_ck: centers=True needs an FK declaring the CK frame of instrument {inst} "
                f"(FRAME_<id>_CLASS = 3, CLASS_ID = {inst}, FRAME_<id>_CENTER)"
            )
        if centers and any(r != 1 for r, _, _, _ in parts):
            raise InvalidArgumentError(
                f"read_ck: centers=True takes J2000-referenced segments (the axes of SPK body "
                f"nodes); instrument {inst} has segments relative to frames "
                f"{sorted({names.get(r, str(r)) for r, _, _, _ in parts})}"
            )
        windows = [w for _, _, ws, _ in parts for w in ws]
        labels = [lab for _, _, ws, lab in parts for _ in ws]
        for ref in dict.fromkeys(r for r, _, _, _ in parts):
            pieces = [tl if r == ref else None for r, tl, ws, _ in parts for _ in ws]
            ref_name = naif_name(centre_of[inst]) if centers else names.get(ref, str(ref))
            stack = SegmentStack(Transform, pieces, windows, labels=labels,
                                 name=f"CK {ref_name} -> {inst_name}")
            edges.append((ref_name, inst_name, stack, f"CK {ref_name} -> {inst_name}"))
    edges.extend((rel, frame, value, f"TK {rel} -> {frame}") for rel, frame, value in tk)
    g = into if into is not None else BasisGSV(
        name if name is not None else os.path.basename(os.fsdecode(files[0])), Transform)
    for a, b, source, label in edges:
        g.add_edge(a, b, source, name=label)
    # the frames the kernels refer to (not the body nodes of centers=True)
    add_inertial_edges(g, [a for a, _, _, lab in edges if not centers or lab.startswith("TK")])
    return g
