"""NAIF's Double precision Array File (DAF), the container of SPK and CK kernels.

A DAF is a sequence of 1024-byte records (numbered from 1). Record 1 (the *file record*) holds
the id word (``DAF/SPK``, ``DAF/CK``), the summary format (``ND`` doubles and ``NI`` integers
per segment descriptor), the first and last summary records, the binary format (``LTL-IEEE`` or
``BIG-IEEE``) and the FTP validation string, which a transfer in text mode corrupts. Summary
records form a doubly linked list (next, previous, count, then the descriptors); each is
followed by a name record. A descriptor ends with the segment's first and last double-word
addresses (1-based) in the file.

The file is memory-mapped (never read whole); :meth:`DAF.array` returns a read-only view of the
mapped doubles in the file's byte order, so opening de421.bsp (17 MB) or DE440 (114 MB) reads
only its few summary records.
"""

from __future__ import annotations

import heapq
import mmap
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._arrays import BoolArray, FloatArray
from ..relations import Relationship
from ..timelines import Timeline, as_times, merge
from ..timelines._timeline import range_error
from ._format import FormatError

__all__ = ["DAF", "FTPSTR", "Descriptor", "SegmentStack", "open_daf", "priority_table"]

IntArray = NDArray[np.int64]

RECORD = 1024
#: The FTP validation string of a DAF file record (bytes 700-727): line ends and 8-bit
#: characters that a text-mode transfer would change.
FTPSTR = b"FTPSTR:\r:\n:\r\n:\r\x00:\x81:\x10\xce:ENDFTP"
_FORMATS = {b"LTL-IEEE": "<", b"BIG-IEEE": ">"}
_SUMMARY_FORMATS = {"SPK": (2, 6), "CK": (2, 6)}


@dataclass(frozen=True)
class Descriptor:
    """One segment descriptor: its doubles and integers, name, where it was found.

    ``doubles`` (ND floats) and ``ints`` (NI integers, the last two the first and last
    double-word addresses of the segment's data); ``record`` the summary record (1-based);
    ``index`` the descriptor's position in the whole file (0-based, file order)."""

    doubles: tuple[float, ...]
    ints: tuple[int, ...]
    name: str
    record: int
    index: int


class DAF:
    """An open, memory-mapped DAF file (see the module docstring).

    ``kind`` is the id word's type (``"SPK"``, ``"CK"``, ...), ``byteorder`` ``"<"`` or
    ``">"``, ``nd`` and ``ni`` the summary format, ``internal_name`` the internal file name,
    ``descriptors`` every segment descriptor in file order, ``comments`` the comment area.
    """

    def __init__(self, path: Any, kind: str | None = None) -> None:
        self.path = os.fspath(path)
        with open(self.path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size < RECORD:
                raise FormatError(
                    f"truncated DAF: {size} bytes, expected at least one 1024-byte file record",
                    path=self.path, record=1,
                )
            self._map = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        self.size = size
        head = self._map[:RECORD]
        idword = head[:8].decode("latin-1")
        if not (idword.startswith("DAF/") or idword == "NAIF/DAF"):
            raise FormatError(
                f"not a DAF file: id word {idword!r}, expected 'DAF/SPK', 'DAF/CK' or another "
                "'DAF/...'", path=self.path, record=1,
            )
        self.kind = idword[4:].strip() if idword.startswith("DAF/") else ""
        fmt = head[88:96]
        if fmt in _FORMATS:
            self.byteorder = _FORMATS[fmt]
        elif fmt.strip(b"\x00 ") == b"":
            # pre-1999 files have no format word: guess from a plausible ND
            nd_le = int.from_bytes(head[8:12], "little")
            self.byteorder = "<" if 0 < nd_le < 125 else ">"
        else:
            raise FormatError(
                f"unsupported binary file format {fmt.decode('latin-1')!r}: expected "
                "'LTL-IEEE' or 'BIG-IEEE'", path=self.path, record=1,
            )
        i4 = np.dtype(self.byteorder + "i4")
        ints = np.frombuffer(head, dtype=i4, count=2, offset=8)
        self.nd, self.ni = int(ints[0]), int(ints[1])
        links = np.frombuffer(head, dtype=i4, count=3, offset=76)
        self.forward, self.backward, self.free = (int(x) for x in links)
        self.internal_name = head[16:76].decode("latin-1").strip()
        ftp = head[699:727]
        if b"FTPSTR" in head[600:RECORD] and ftp != FTPSTR:
            raise FormatError(
                "the FTP validation string is damaged (the file went through a text-mode "
                f"transfer): got {ftp!r}, expected {FTPSTR!r}", path=self.path, record=1,
            )
        ss = self.nd + (self.ni + 1) // 2
        if not (0 <= self.nd <= 124 and 2 <= self.ni <= 250 and ss <= 125):
            raise FormatError(
                f"bad summary format ND={self.nd}, NI={self.ni}: expected 0 <= ND <= 124, "
                "2 <= NI <= 250, ND + (NI + 1) / 2 <= 125", path=self.path, record=1,
            )
        if kind is not None:
            if self.kind and self.kind != kind:
                raise FormatError(
                    f"a DAF/{self.kind} file, expected a DAF/{kind} file (id word 'DAF/{kind}')",
                    path=self.path, record=1,
                )
            if (self.nd, self.ni) != _SUMMARY_FORMATS.get(kind, (self.nd, self.ni)):
                nd, ni = _SUMMARY_FORMATS[kind]
                raise FormatError(
                    f"{kind} summary format ND={self.nd}, NI={self.ni}; expected ND={nd}, NI={ni}",
                    path=self.path, record=1,
                )
        self._f8 = np.dtype(self.byteorder + "f8")
        self._i4 = i4
        self.n_records = size // RECORD
        self.descriptors = self._read_summaries()

    # ------------------------------------------------------------------ records
    def _record(self, number: int, what: str) -> bytes:
        if not 1 <= number <= self.n_records:
            raise FormatError(
                f"{what} points to record {number}, outside the file (records 1 to "
                f"{self.n_records}; the file may be truncated)", path=self.path, record=number,
            )
        out: bytes = self._map[(number - 1) * RECORD : number * RECORD]
        return out

    def _read_summaries(self) -> list[Descriptor]:
        nd, ni = self.nd, self.ni
        ss = nd + (ni + 1) // 2
        nc = 8 * ss
        per_record = (RECORD // 8 - 3) // ss
        out: list[Descriptor] = []
        seen: set[int] = set()
        number, previous, what = self.forward, 0, "the file record's first summary record"
        while number != 0:
            if number in seen:
                raise FormatError(
                    f"summary records loop back to record {number}", path=self.path, record=number,
                )
            seen.add(number)
            rec = self._record(number, what)
            head = np.frombuffer(rec, dtype=self._f8, count=3)
            nxt, nsum = head[0], head[2]
            if not (np.isfinite(nxt) and np.isfinite(nsum) and nxt == int(nxt) and nsum == int(nsum)
                    and 0 <= nsum <= per_record and nxt >= 0):
                raise FormatError(
                    f"bad summary record: next {nxt!r}, count {nsum!r}; expected whole numbers, "
                    f"a count of 0 to {per_record} summaries", path=self.path, record=number,
                )
            names = self._record(number + 1, f"summary record {number}'s name record")
            for k in range(int(nsum)):
                off = 24 + 8 * ss * k
                d = np.frombuffer(rec, dtype=self._f8, count=nd, offset=off)
                n = np.frombuffer(rec, dtype=self._i4, count=ni, offset=off + 8 * nd)
                name = names[k * nc : (k + 1) * nc].decode("latin-1").rstrip(" \x00")
                ints = tuple(int(x) for x in n)
                first, last = ints[-2], ints[-1]
                if not (1 <= first <= last + 1 and last * 8 <= self.size):
                    raise FormatError(
                        f"segment {len(out) + 1} ({name!r}) has addresses {first} to {last}, "
                        f"outside the file ({self.size // 8} double words; truncated?)",
                        path=self.path, record=number,
                    )
                out.append(Descriptor(tuple(float(x) for x in d), ints, name, number, len(out)))
            previous, number = number, int(nxt)
            what = f"summary record {previous}'s next link"
        return out

    # ------------------------------------------------------------------ data
    def array(self, first: int, last: int) -> FloatArray:
        """The doubles at 1-based addresses ``first`` to ``last`` (inclusive): a read-only
        view of the mapped file in its byte order (nothing is copied)."""
        count = last - first + 1
        if first < 1 or count < 0 or last * 8 > self.size:
            raise FormatError(
                f"addresses {first} to {last} outside the file ({self.size // 8} double words)",
                path=self.path, record=(max(first, 1) - 1) // 128 + 1,
            )
        out: FloatArray = np.frombuffer(self._map, dtype=self._f8, count=count,
                                        offset=(first - 1) * 8)
        return out

    def comments(self) -> str:
        """The comment area (records 2 to the first summary record - 1), lines joined by
        newlines (DAF ends lines with NUL and the area with EOT)."""
        if self.forward <= 2:
            return ""
        raw = self._map[RECORD : (self.forward - 1) * RECORD]
        chunks = [raw[i : i + 1000] for i in range(0, len(raw), RECORD)]
        text = b"".join(chunks)
        text = text.split(b"\x04", 1)[0]
        return text.replace(b"\x00", b"\n").decode("latin-1").rstrip("\n")


def open_daf(path: Any, kind: str) -> DAF:
    """Open ``path`` as a DAF of type ``kind`` (``"SPK"`` or ``"CK"``: its id word and summary
    format checked before any summary is read)."""
    return DAF(path, kind)


# ---------------------------------------------------------------------- SPICE's priority rule
def priority_table(
    starts: FloatArray, ends: FloatArray
) -> tuple[FloatArray, IntArray, IntArray]:
    """Which of several segments answers at each time, by SPICE's rule: the segment loaded
    last (the highest index) among those whose window ``[start, end]`` holds the time.

    Returns breakpoints ``b`` (sorted, unique window ends), ``at[j]``, the winner at time
    ``b[j]`` exactly, and ``after[j]``, the winner on the open interval ``(b[j], b[j + 1])``
    (``after[-1]`` is -1: after the last end); -1 where no segment covers. A sweep over the
    windows with a max-heap of the open ones: O(k log k) for k segments.
    """
    bp = np.unique(np.concatenate([starts, ends]))
    opening = np.searchsorted(bp, starts)
    closing = np.searchsorted(bp, ends)
    opens: list[list[int]] = [[] for _ in bp]
    closes: list[list[int]] = [[] for _ in bp]
    for i, (a, b) in enumerate(zip(opening.tolist(), closing.tolist(), strict=True)):
        opens[a].append(i)
        closes[b].append(i)
    heap: list[int] = []
    closed: set[int] = set()
    at = np.full(bp.shape, -1, dtype=np.int64)
    after = np.full(bp.shape, -1, dtype=np.int64)
    for j in range(len(bp)):
        for i in opens[j]:
            heapq.heappush(heap, -i)
        while heap and -heap[0] in closed:
            heapq.heappop(heap)
        at[j] = -heap[0] if heap else -1
        closed.update(closes[j])
        while heap and -heap[0] in closed:
            heapq.heappop(heap)
        after[j] = -heap[0] if heap and j + 1 < len(bp) else -1
    return bp, at, after


class SegmentStack(Timeline):
    """Segments of one relationship in load order; at each time the segment loaded last whose
    window holds the time answers (SPICE's priority rule for SPK and CK segments).

    ``pieces`` are the segments' timelines and ``windows`` their descriptor windows
    ``(start, end)`` (inside each piece's coverage), in load order (file order, then the order
    of the files). Segments with ``owned`` False take part in the priority but belong to
    another edge (an SPK target with segments relative to two centers): where one of them
    wins, this timeline has a gap (:class:`~gsv.errors.TimelineRangeError`), so a query with
    ``per_time=True`` takes the other edge there. ``labels`` name the segments in errors;
    ``segments`` holds what the reader knows of each (its descriptor, for merging kernels).
    """

    def __init__(
        self,
        relation_type: type[Relationship],
        pieces: Sequence[Timeline | None],
        windows: Sequence[tuple[float, float]],
        *,
        labels: Sequence[str],
        name: str,
        segments: Sequence[Any] = (),
    ) -> None:
        super().__init__(relation_type, name=name)
        self.pieces = tuple(pieces)
        self.segments = tuple(segments)
        self.labels = tuple(labels)
        self.windows = tuple((float(a), float(b)) for a, b in windows)
        w = np.array(self.windows, dtype=np.float64).reshape(-1, 2)
        self._bp, at, after = priority_table(w[:, 0], w[:, 1])
        self._at_all, self._after_all = at, after
        owned = np.array([p is not None for p in self.pieces] + [False])
        self._at = np.where(owned[at], at, -1)
        self._after = np.where(owned[after], after, -1)
        points = self._bp[self._at >= 0]
        spans = np.flatnonzero(self._after >= 0)
        lo = min([*points[:1], *self._bp[spans[:1]]], default=np.nan)
        hi = max([*points[-1:], *self._bp[spans[-1:] + 1]], default=np.nan)
        self._span = (float(lo), float(hi))
        # windows of one piece (a CK segment's interpolation intervals) are answered together
        first: dict[int, int] = {}
        self._group = np.array([first.setdefault(id(p), i) for i, p in enumerate(self.pieces)],
                               dtype=np.int64)
        self._single = self.pieces[0] if len(self.pieces) == 1 else None

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: the pieces' one covariance, when they
        all have the same (SPICE segments have none)."""
        own = [p._uniform_covariance() for p in self.pieces if p is not None]
        if own and all(u is not None and u[0] is None for u in own):
            return (None,)
        return own[0] if len(own) == 1 else None

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: one segment's kernel description,
        over its window (so the compiled core evaluates de421's hops in place)."""
        if self._single is None:
            return None
        spec = self._single._analytic()
        if spec is None:
            return None
        kind, fields = spec
        lo, hi = self._span
        return kind, {**fields, "start": max(lo, fields["start"]), "end": min(hi, fields["end"])}

    def _winners(self, tt: FloatArray) -> tuple[IntArray, IntArray]:
        j = np.clip(np.searchsorted(self._bp, tt, side="right") - 1, 0, len(self._bp) - 1)
        exact = tt == self._bp[j]
        mine = np.where(exact, self._at[j], self._after[j])
        every = np.where(exact, self._at_all[j], self._after_all[j])
        inside = (tt >= self._bp[0]) & (tt <= self._bp[-1])
        return np.where(inside, mine, -1), np.where(inside, every, -1)

    def covers(self, t: Any) -> BoolArray:
        tt = as_times(t, f"{self.name}.covers")
        out: BoolArray = self._winners(tt)[0] >= 0
        return out

    def _inside(self, tt: FloatArray) -> Relationship:
        single = self._single
        if single is not None:
            return single._query(tt)[0]
        if tt.ndim == 0:
            return self._inside(tt.reshape(1))[0]
        mine, every = self._winners(tt)
        gap = mine < 0
        if np.any(gap):
            k = int(np.ravel(every[gap])[0])
            why = (f"where segment {self.labels[k]} takes priority (another edge)" if k >= 0
                   else "in no segment's window")
            raise range_error(self.name, tt[gap], self.coverage, gap=why)
        mine = self._group[mine]
        parts: list[tuple[BoolArray, Relationship]] = []
        for k in np.unique(mine):
            mask = mine == k
            piece = self.pieces[int(k)]
            assert piece is not None
            parts.append((mask, piece._query(tt[mask])[0]))
        if len(parts) == 1:
            return parts[0][1]
        return merge(self.relation_type, tt.shape, parts)
