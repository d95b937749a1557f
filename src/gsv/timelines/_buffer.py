"""The sample buffer of a sampled timeline: growable arrays, a window, sequence numbers.

A :class:`SampleBuffer` stores validated samples ``(t, params, covariance, rate)`` in strictly
increasing time, in one :class:`SampleArrays` record of parallel numpy arrays with spare
capacity (doubling: amortized O(1) append, also under a ``window``). The live samples are the
contiguous slice ``[lo, hi)`` of every array, so a reader (or a compiled kernel) reads
``times[lo:hi]`` and ``params[lo:hi]`` in place, without a copy.

Memory: a ``Transform`` sample takes 144 B (time, 4×4 matrix, sequence number), 432 B with a
6×6 covariance, 480 B with covariance and rate (up to twice that while the arrays have room to
grow).

Every recorded (or replacing) sample gets the next sequence number; ``replication_batch(since)``
gives the samples recorded after a sequence number, for a proxy elsewhere.

Concurrency: one writer, any number of readers. Everything a reader needs (the arrays, the
first and one-past-last live sample, the replication counter, the version) is one immutable
:class:`Snapshot` published by a single attribute assignment; a reader takes it once per query
(:attr:`SampleBuffer.snapshot`). Appends write only slots beyond the published ``hi`` and publish
afterwards; growth, insertion and replacement build new arrays; a window drop only advances the
snapshot's ``lo``. Data a published snapshot can see is never written again, so a reader never
sees a half-made sample.

The buffer checks nothing about its inputs: :class:`~gsv.timelines.SampledTimeline` validates
every sample (type, shape, finiteness, time order policy) before it reaches the buffer.
"""

from __future__ import annotations

import array
import functools
import itertools
from typing import Any, NamedTuple

import numpy as np

from .._arrays import BoolArray, FloatArray, IntArray
from ..errors import InvalidArgumentError
from ..relations import Relationship

#: Columns of a batch of samples: times (N,), params (N, *param_shape), covariances
#: (N, dof, dof) or None, rates (N, dof) or None.
Columns = tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]


class SampleArrays:
    """Parallel arrays with spare capacity, shared by successive snapshots.

    Slots at or beyond a snapshot's ``hi`` are invisible to its readers; the writer fills slots
    only there. ``cov`` and ``rate`` are None until a sample carries one (then zeros stand for
    "none" in the samples without). ``iv`` is the interval cache of the lookup
    (:mod:`gsv.timelines._lookup`): it lives and dies with these arrays."""

    __slots__ = ("cov", "iv", "params", "rate", "runs", "seqs", "times")

    def __init__(self, cap: int, cls: type[Relationship], cov: bool, rate: bool) -> None:
        d = cls.dof
        self.times = np.empty(cap)
        self.params = np.empty((cap, *cls.param_shape))
        self.cov: FloatArray | None = np.zeros((cap, d, d)) if cov else None
        self.rate: FloatArray | None = np.zeros((cap, d)) if rate else None
        self.seqs = np.zeros(cap, dtype=np.int64)
        # interval cache of single-time queries: page -> (data, filled), filled in lazily by
        # readers (data first, then the flag), pages made on first use
        self.iv: dict[int, tuple[FloatArray, BoolArray]] = {}
        #: (first, end): the covariances of slots [first, end) are all equal; filled in
        #: lazily by readers
        #: (:meth:`SampleBuffer.uniform_covariance`), replaced whole
        self.runs: tuple[int, int] | None = None

    @property
    def capacity(self) -> int:
        return len(self.times)

    def fill(
        self,
        at: int | slice,
        times: float | FloatArray,
        params: FloatArray,
        cov: FloatArray | None,
        rate: FloatArray | None,
        seqs: int | IntArray,
    ) -> None:
        """Write samples into slot ``at`` (one index: one sample; a slice: a batch). Slots of a
        sample without covariance or rate get zeros where the arrays track them."""
        self.times[at] = times
        self.params[at] = params
        if self.cov is not None:
            self.cov[at] = 0.0 if cov is None else cov
        if self.rate is not None:
            self.rate[at] = 0.0 if rate is None else rate
        self.seqs[at] = seqs


class Snapshot(NamedTuple):
    """What a reader sees: live samples ``arrays[lo:hi]``, published as one object."""

    arrays: SampleArrays
    lo: int
    hi: int
    counter: int  # replication sequence: samples recorded (or replaced) so far
    dropped: int  # highest sequence number that fell out of the window (0: none)
    ordered: bool  # sequence numbers increase along the live samples (appends only)
    version: int

    @property
    def span(self) -> tuple[float, float] | None:
        """``(first, last)`` sample time, or None when there is no sample."""
        if self.hi == self.lo:
            return None
        times = self.arrays.times
        return float(times[self.lo]), float(times[self.hi - 1])


def one_sample(
    params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """One sample's arrays as a batch of one (a leading axis of length 1)."""
    return params[None], None if cov is None else cov[None], None if rate is None else rate[None]


#: ``Snapshot(*fields)`` without the keyword handling of a named tuple's ``__new__`` (the
#: publication hot path)
_snapshot = functools.partial(tuple.__new__, Snapshot)

#: Every publication of any buffer's snapshot stores a new number here (after the snapshot):
#: a reader that read the epoch, then every snapshot it needs, has seen them all if the epoch
#: still reads the same later. The numbers come from one counter (``next`` is atomic) and each
#: is stored once, so a later store never writes an earlier reader's value back.
#: (An int64 array of one element, not a list: a compiled kernel reads it in place, see
#: :func:`sample_epoch_cell`.)
_PUBLISHED = itertools.count(1)
_EPOCH = array.array("q", [0])


def sample_epoch() -> int:
    """The epoch of sample publications (see :data:`_EPOCH`): unchanged since a reader read it
    means no buffer published a snapshot since, in any thread."""
    return _EPOCH[0]


def sample_epoch_cell() -> array.array[int]:
    """The epoch's storage itself, an ``array('q')`` of one element that is never resized: a
    compiled kernel keeps a pointer to it and compares the epoch without calling Python (it
    reads it holding the GIL, as every store happens)."""
    return _EPOCH


class SampleBuffer:
    """Samples in increasing time, with a window, sequence numbers and lock-free snapshots
    (see the module docstring)."""

    __slots__ = ("relation_type", "snapshot", "version", "window")

    def __init__(self, relation_type: type[Relationship], window: float | None) -> None:
        self.relation_type = relation_type
        self.window = window
        #: the current snapshot, published by one assignment (a plain attribute, read without
        #: a call): take it once per query and read only it
        self.snapshot = Snapshot(SampleArrays(16, relation_type, False, False), 0, 0, 0, 0, True,
                                 0)
        #: the published snapshot's version, as a plain attribute (read without a call), set
        #: after the snapshot: a reader that reads it first sees at least that snapshot
        self.version = 0

    # ------------------------------------------------------------------ reading
    def uniform_covariance(self) -> tuple[FloatArray | None] | None:
        """``(C,)`` when every live sample has exactly the covariance ``C`` (None: no sample
        carries one), so every interpolation between them is exactly ``C`` too; None when they
        differ or there is no sample. Amortized O(new samples): the run of equal covariances
        ending at the newest sample is kept on the arrays (their filled slots never change)."""
        snap = self.snapshot
        a, lo, hi = snap.arrays, snap.lo, snap.hi
        if hi == lo:
            return None
        cov = a.cov
        if cov is None:
            return (None,)
        runs = a.runs
        last = cov[hi - 1]
        if runs is None or runs[1] > hi:
            # from the live samples (an older snapshot than the run's is answered, not stored)
            differ = np.any(cov[lo:hi] != last, axis=(-2, -1))
            if runs is None:
                first = lo + int(np.flatnonzero(differ)[-1]) + 1 if np.any(differ) else lo
                a.runs = (first, hi)
            return None if np.any(differ) else (last,)
        first, end = runs
        if end < hi:  # only the samples appended since the run was stored are compared
            differ = np.any(cov[end:hi] != last, axis=(-2, -1))
            if np.any(differ):
                first = end + int(np.flatnonzero(differ)[-1]) + 1
            elif np.any(cov[end - 1] != last):
                first = end
            a.runs = (first, hi)  # one assignment: readers racing here store true runs alike
        return (last,) if first <= lo else None

    @property
    def sequence(self) -> int:
        """How many samples were recorded (or replaced) so far: the replication counter."""
        return self.snapshot.counter

    def __len__(self) -> int:
        snap = self.snapshot
        return snap.hi - snap.lo

    @property
    def last_time(self) -> float:
        """Time of the latest sample (``-inf`` when there is none)."""
        snap = self.snapshot
        return float(snap.arrays.times[snap.hi - 1]) if snap.hi > snap.lo else -np.inf

    def times(self) -> FloatArray:
        """Sample times (a read-only copy)."""
        snap = self.snapshot
        out: FloatArray = _ro(snap.arrays.times[snap.lo : snap.hi])
        return out

    def latest(self) -> tuple[FloatArray, FloatArray | None, FloatArray | None] | None:
        """Copies of the last sample's params, covariance and rate (None: no sample)."""
        snap = self.snapshot
        if snap.hi == snap.lo:
            return None
        i, a = snap.hi - 1, snap.arrays
        cov = None if a.cov is None else np.array(a.cov[i])
        rate = None if a.rate is None else np.array(a.rate[i])
        return np.array(a.params[i]), cov, rate

    def replication_batch(
        self, since: int, *, allow_lost: bool, name: str
    ) -> tuple[int, int, FloatArray, FloatArray, FloatArray | None, FloatArray | None, IntArray]:
        """Samples changed after sequence number ``since``, in sequence order:
        ``(since, through, times, params, covariances, rates, seqs)`` (read-only copies).

        Raises :class:`~gsv.errors.InvalidArgumentError` when the window already dropped
        samples recorded after ``since`` (the batch would hide a gap), unless ``allow_lost``;
        ``name`` names the timeline in that message."""
        snap = self.snapshot
        if snap.dropped > since and not allow_lost:
            raise InvalidArgumentError(
                f"{name}: samples recorded after sequence number {since} (the latest of them "
                f"sequence {snap.dropped}) fell out of its window ({self.window} s) before they "
                f"were replicated; a batch "
                f"since {since} would leave a silent gap. Replicate more often than the window, "
                "or pass allow_lost=True to send what is left"
            )
        a, lo, hi = snap.arrays, snap.lo, snap.hi
        seqs = a.seqs[lo:hi]
        if snap.ordered:
            j = lo + int(np.searchsorted(seqs, since, side="right"))
            sel: IntArray | slice = slice(j, hi)
        else:
            idx = np.nonzero(seqs > since)[0]
            sel = lo + idx[np.argsort(seqs[idx], kind="stable")]
        return (
            since,
            snap.counter,
            _ro(a.times[sel]),
            _ro(a.params[sel]),
            None if a.cov is None else _ro(a.cov[sel]),
            None if a.rate is None else _ro(a.rate[sel]),
            _ro(a.seqs[sel]),
        )

    # ------------------------------------------------------------------ writing
    def append(
        self, t: float, params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
    ) -> bool:
        """Record one sample if ``t`` is after the latest one (returns False, changing nothing,
        otherwise). The hot path: fill slot ``hi`` (invisible to readers), then publish."""
        snap = self.snapshot
        a, hi = snap.arrays, snap.hi
        if hi > snap.lo and not t > a.times[hi - 1]:
            return False
        if (hi == len(a.times) or (cov is not None and a.cov is None)
                or (rate is not None and a.rate is None)):
            self.extend(np.array([t]), *one_sample(params, cov, rate))
            return True
        seq = snap.counter + 1
        a.fill(hi, t, params, cov, rate, seq)
        self._publish(snap, a, snap.lo, hi + 1, seq, snap.ordered)
        return True

    def extend(
        self, tt: FloatArray, params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
    ) -> None:
        """Record samples whose times increase strictly after the latest one (vectorized)."""
        snap = self.snapshot
        n = len(tt)
        a, lo, hi = snap.arrays, snap.lo, snap.hi
        need_cov = cov is not None and a.cov is None
        need_rate = rate is not None and a.rate is None
        if a.capacity - hi < n or need_cov or need_rate:
            a, lo, hi = self._regrow(snap, n, need_cov, need_rate)
        a.fill(slice(hi, hi + n), tt, params, cov, rate,
               np.arange(snap.counter + 1, snap.counter + n + 1))
        self._publish(snap, a, lo, hi + n, snap.counter + n, snap.ordered)

    def merge(
        self, tt: FloatArray, params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
    ) -> None:
        """Record samples in any time order, a later one replacing an earlier one at the same
        time (batch order, after the history): new arrays, then publish. O(n log n)."""
        snap = self.snapshot
        a, lo, hi = snap.arrays, snap.lo, snap.hi
        after = hi == lo or tt[0] > a.times[hi - 1]
        if after and (len(tt) == 1 or bool(np.all(np.diff(tt) > 0))):
            self.extend(tt, params, cov, rate)
            return
        m = len(tt)
        all_t = np.concatenate([a.times[lo:hi], tt])
        if m == 1 or bool(np.all(np.diff(tt) > 0)):
            idx = _merged_order(a.times[lo:hi], tt)
        else:
            order = np.lexsort((np.arange(len(all_t)), all_t))  # by time, then history first
            st = all_t[order]
            keep = np.ones(len(st), dtype=bool)
            keep[:-1] = st[1:] != st[:-1]  # the last of equal times wins
            idx = order[keep]
        k = len(idx)
        with_cov = a.cov is not None or cov is not None
        with_rate = a.rate is not None or rate is not None
        new = SampleArrays(max(16, 2 * k), self.relation_type, with_cov, with_rate)
        seqs = np.concatenate([a.seqs[lo:hi],
                               np.arange(snap.counter + 1, snap.counter + m + 1)])[idx]
        new.fill(slice(0, k), all_t[idx], np.concatenate([a.params[lo:hi], params])[idx],
                 _joined(a.cov, lo, hi, cov, m, new.cov, idx),
                 _joined(a.rate, lo, hi, rate, m, new.rate, idx), seqs)
        self._publish(snap, new, 0, k, snap.counter + m, bool(np.all(np.diff(seqs) > 0)))

    def restore(
        self, seqs: IntArray, tt: FloatArray, params: FloatArray, cov: FloatArray | None,
        rate: FloatArray | None, counter: int
    ) -> None:
        """Replace the whole history by samples recorded earlier with sequence numbers
        ``seqs`` (in sequence order; a later one replaces an earlier one at the same time),
        the counter continuing from ``counter`` (at least the last of ``seqs``): what a
        deployment restarted from its store holds again."""
        snap = self.snapshot
        order = np.lexsort((seqs, tt))  # by time, then sequence
        st = tt[order]
        keep = np.ones(len(st), dtype=bool)
        keep[:-1] = st[1:] != st[:-1]  # the last sequence number of equal times wins
        idx = order[keep]
        k = len(idx)
        new = SampleArrays(max(16, 2 * k), self.relation_type, cov is not None,
                           rate is not None)
        new.fill(slice(0, k), tt[idx], params[idx], None if cov is None else cov[idx],
                 None if rate is None else rate[idx], seqs[idx])
        top = max(int(counter), int(seqs.max()) if len(seqs) else 0)
        ordered = bool(np.all(np.diff(seqs[idx]) > 0))
        self._publish(_snapshot((new, 0, 0, top, 0, ordered, snap.version)), new, 0, k, top,
                      ordered)

    def _publish(
        self, snap: Snapshot, arrays: SampleArrays, lo: int, hi: int, counter: int, ordered: bool
    ) -> None:
        """Drop what fell out of the window (advance ``lo``), then publish one new snapshot."""
        dropped = snap.dropped
        if self.window is not None and hi > lo:
            times = arrays.times
            cutoff = times[hi - 1] - self.window
            if times[lo] < cutoff:  # else nothing to drop: O(1)
                if times[lo + 1] >= cutoff:  # the steady state: one sample out, one in
                    k = 1
                else:
                    k = int(np.searchsorted(times[lo:hi], cutoff, side="left"))
                seqs = arrays.seqs
                last = int(seqs[lo + k - 1]) if ordered else int(np.max(seqs[lo : lo + k]))
                dropped = max(dropped, last)
                lo += k
        self.snapshot = _snapshot((arrays, lo, hi, counter, dropped, ordered, snap.version + 1))
        self.version = snap.version + 1
        _EPOCH[0] = next(_PUBLISHED)  # after the snapshot (see sample_epoch)

    def _regrow(
        self, snap: Snapshot, extra: int, cov: bool, rate: bool
    ) -> tuple[SampleArrays, int, int]:
        """New arrays holding the live samples, with room for ``extra`` more (doubling)."""
        old, lo, hi = snap.arrays, snap.lo, snap.hi
        n = hi - lo
        new = SampleArrays(max(16, 2 * n, n + extra), self.relation_type,
                           cov or old.cov is not None, rate or old.rate is not None)
        new.fill(slice(0, n), old.times[lo:hi], old.params[lo:hi],
                 None if old.cov is None else old.cov[lo:hi],
                 None if old.rate is None else old.rate[lo:hi], old.seqs[lo:hi])
        return new, 0, n  # the interval cache starts afresh (readers refill what they use)


def _merged_order(history: FloatArray, tt: FloatArray) -> IntArray:
    """Indices into ``history ++ tt`` of the merged samples in time order, each new sample
    replacing a history sample at its time: ``history`` and ``tt`` strictly increasing. The
    same order as sorting (by time, the history first, the last of equal times kept), by
    binary search and one insertion, O(n + m log n) instead of O((n + m) log(n + m))."""
    n, m = len(history), len(tt)
    pos = np.searchsorted(history, tt, side="left")
    hit = pos < n
    hit[hit] = history[pos[hit]] == tt[hit]  # a new sample at a history sample's time
    keep = np.ones(n, dtype=bool)
    keep[pos[hit]] = False
    before: IntArray = np.cumsum(hit) - hit  # replaced history samples before each new one
    out: IntArray = np.insert(np.flatnonzero(keep), pos - before, n + np.arange(m))
    return out


def _joined(
    old: FloatArray | None,
    lo: int,
    hi: int,
    add: FloatArray | None,
    m: int,
    target: FloatArray | None,
    idx: IntArray,
) -> FloatArray | None:
    """History ``old[lo:hi]`` then ``m`` new rows ``add`` (zeros where either has none),
    picked by ``idx``; None when the merged arrays do not track this column."""
    if target is None:
        return None
    trailing = target.shape[1:]
    a = old[lo:hi] if old is not None else np.zeros((hi - lo, *trailing))
    b = add if add is not None else np.zeros((m, *trailing))
    out: FloatArray = np.concatenate([a, b])[idx]
    return out


def _ro(a: Any) -> Any:
    out = np.array(a)
    out.flags.writeable = False
    return out
