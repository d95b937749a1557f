"""Sampled timelines: a value history of estimates ``(t, value)``.

Storage is a set of growable arrays (capacity doubling: amortized O(1) append, also under a
``window``), lookup is a binary search (O(log n)) vectorized over all query times at once.
Memory: a ``Transform`` sample takes 144 B (time, 4×4 matrix, sequence number), 432 B with a
6×6 covariance, 480 B with covariance and rate; so 10⁶ samples with covariance take about
0.43 GB (up to twice that while the arrays have room to grow).

Interpolation between samples (``interpolation=``; by default the relationship type's
``default_interpolation``: ``"linear"`` unless the type says otherwise, e.g. ``"hold"`` for
values that do not blend):

- ``"linear"``: the type's ``interpolate_params`` — for ``Transform`` linear in translation and
  slerp in rotation, exactly as ROS tf2 — and the interpolant's exact rate;
- ``"hold"``: zero-order hold, the latest sample at or before ``t`` (its rate if it has one,
  else zero);
- ``"hermite"``: cubic Hermite using the rates the samples carry (``update`` requires them).

Covariances interpolate linearly in every mode (held in ``"hold"``).

Samples must come in strictly increasing time (``on_duplicate="error"``, the default: a clear
:class:`~gsv.errors.InvalidTimeError`). With ``on_duplicate="replace"``, a sample at an existing
time replaces it and an older sample is inserted in order (O(n): the history is copied).

``window=`` keeps only the samples of the last ``window`` seconds (like tf2's cache time), for
long-running processes. ``prediction=`` is a timeline that answers times after the last sample
(for example a conic or polynomial propagation from the last estimate); those answers are flagged
in ``predicted``. ``extrapolation="hold"`` holds the end values instead of raising.

Concurrency: one writer, any number of readers. Everything a reader needs (the arrays, the first
and one-past-last live sample, the replication counter, the version) is one immutable
``_Snapshot`` published by a single attribute assignment; a reader takes it once per query.
Appends write only slots beyond the published count and publish afterwards; growth, insertion
and replacement build new arrays; a window drop only advances the snapshot's start. Data a
published snapshot can see is never written again, so a reader never sees a half-made sample.
"""

from __future__ import annotations

import math
import sys
from typing import Any, Literal, NamedTuple

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    InvalidArgumentError,
    InvalidRelationshipError,
    InvalidTimeError,
    TimelineForwardError,
    WriteAccessError,
)
from ..relations import Relationship
from ._timeline import (
    BoolArray,
    Extrapolation,
    Timeline,
    as_times,
    check_number,
    empty_value,
    merge,
)

Interpolation = Literal["linear", "hold", "hermite"]
OnDuplicate = Literal["error", "replace"]
IntArray = np.ndarray[Any, np.dtype[np.intp]]

_INTERPOLATIONS = ("linear", "hold", "hermite")

#: Readers fill a per-interval interpolation cache (``Transform``: the relative rotation vector).
#: With the GIL, a reader's writes to it are ordered; on free-threaded CPython it is bypassed
#: (each query computes what it needs) so that no reader depends on another's writes.
_CACHE_INTERVALS = bool(getattr(sys, "_is_gil_enabled", lambda: True)())
_PAGE = 1024  # intervals per cache page


def check_interpolation(interpolation: Any, relation_type: type[Relationship], name: str) -> str:
    if interpolation is None:
        interpolation = relation_type.core.default_interpolation
        if interpolation not in _INTERPOLATIONS:
            raise InvalidArgumentError(
                f"{name}: {relation_type.__name__}.default_interpolation must be 'linear', "
                f"'hold' or 'hermite'; got {interpolation!r}"
            )
    if not isinstance(interpolation, str) or interpolation not in _INTERPOLATIONS:
        raise InvalidArgumentError(
            f"{name}: interpolation must be 'linear', 'hold' or 'hermite'; got {interpolation!r}"
        )
    return interpolation


class _Store:
    """Capacity buffers shared by successive snapshots. Slots at or beyond a snapshot's ``hi``
    are invisible to its readers; the writer fills slots only there."""

    __slots__ = ("cov", "iv", "params", "rate", "seqs", "times")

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

    @property
    def capacity(self) -> int:
        return len(self.times)


class _Snapshot(NamedTuple):
    """What a reader sees: live samples ``store[lo:hi]``, published as one object."""

    store: _Store
    lo: int
    hi: int
    counter: int  # replication sequence: samples recorded (or replaced) so far
    dropped: int  # highest sequence number that fell out of the window (0: none)
    ordered: bool  # sequence numbers increase along the live samples (appends only)
    version: int


class SampledTimeline(Timeline):
    """A value history of sampled estimates (see the module docstring)."""

    def __init__(
        self,
        relation_type: type[Relationship],
        *,
        name: str = "timeline",
        interpolation: Interpolation | None = None,
        on_duplicate: OnDuplicate = "error",
        window: float | None = None,
        extrapolation: Extrapolation = "raise",
        prediction: Timeline | None = None,
    ) -> None:
        super().__init__(relation_type, name=name, extrapolation=extrapolation)
        interp = check_interpolation(interpolation, relation_type, name)
        if not isinstance(on_duplicate, str) or on_duplicate not in ("error", "replace"):
            raise InvalidArgumentError(
                f"{name}: on_duplicate must be 'error' or 'replace'; got {on_duplicate!r}"
            )
        if window is not None:
            window = check_number(window, f"{name}: window (seconds of history to keep)")
            if not window > 0:
                raise InvalidArgumentError(
                    f"{name}: window must be a positive number of seconds; got {window!r}"
                )
        if prediction is not None:
            if not isinstance(prediction, Timeline):
                raise InvalidRelationshipError(
                    f"{name}: prediction must be a gsv timeline; got {type(prediction).__name__}"
                )
            if prediction.relation_type is not relation_type:
                raise InvalidRelationshipError(
                    f"{name}: prediction holds {prediction.relation_type.__name__}, this "
                    f"timeline {relation_type.__name__}"
                )
        self.interpolation: Interpolation = interp  # type: ignore[assignment]
        self.on_duplicate: OnDuplicate = on_duplicate
        self.window = window
        self.prediction = prediction
        self._has_iv = relation_type.core.has_interval_data
        self._owner: str | None = None  # the state variable that writes it, if any
        self._snap = _Snapshot(_Store(16, relation_type, False, False), 0, 0, 0, 0, True, 0)

    # ------------------------------------------------------------------ ownership
    def _adopt(self, owner: str) -> None:
        """Make ``owner`` (a state variable) the only way in: public writes are then refused."""
        if self._owner is not None:
            raise WriteAccessError(
                f"{self.name} already belongs to {self._owner}; a sampled timeline is written "
                "by exactly one state variable"
            )
        self._owner = owner

    def _refuse_if_owned(self) -> None:
        if self._owner is not None:
            raise WriteAccessError(
                f"{self.name} belongs to {self._owner}; write through its update() (or the "
                "Writer its claim_writer returned), not through the timeline"
            )

    @property
    def version(self) -> int:
        return self._snap.version

    # ------------------------------------------------------------------ writing
    def extend(self, times: Any, values: Relationship) -> None:
        """Append many samples at once: ``times`` (N,) strictly increasing and after the latest
        sample, ``values`` a batch of N values. Validated as a whole; nothing is added on error."""
        self._refuse_if_owned()
        self._extend(times, values)

    def append(self, t: Any, value: Relationship) -> None:
        """Record ``value`` at time ``t`` (validated; a rejected sample changes nothing)."""
        self._refuse_if_owned()
        self._append(t, value)

    def _extend(self, times: Any, values: Relationship) -> None:
        tt = as_times(times, f"{self.name}.update_many")
        rt = self.relation_type
        if type(values) is not rt:
            raise InvalidRelationshipError(
                f"{self.name} holds {rt.__name__} values; got {type(values).__name__}"
            )
        if tt.ndim != 1 or values.shape != tt.shape:
            raise InvalidRelationshipError(
                f"{self.name}.update_many: expected N times and a batch of N values; got times "
                f"of shape {tt.shape} and values of batch shape {values.shape}"
            )
        if not values.is_known:
            raise InvalidRelationshipError(f"{self.name}.update_many: estimates must be known")
        if self.interpolation == "hermite" and not values._has_rate:
            raise InvalidRelationshipError(
                f"{self.name} interpolates with cubic Hermite, which needs each sample's rate"
            )
        snap = self._snap
        last = snap.store.times[snap.hi - 1] if snap.hi > snap.lo else -np.inf
        if len(tt) and (np.any(np.diff(tt) <= 0) or tt[0] <= last):
            raise InvalidTimeError(
                f"{self.name}.update_many: times must increase strictly and come after the "
                f"latest sample t={float(last)!r}"
            )
        if len(tt) == 0:
            return
        self._append_arrays(snap, tt, values._params, values._cov, values._rate)

    def _append_arrays(
        self,
        snap: _Snapshot,
        tt: FloatArray,
        params: FloatArray,
        cov: FloatArray | None,
        rate: FloatArray | None,
    ) -> None:
        """Append validated samples after the latest one, then publish (vectorized)."""
        n = len(tt)
        store, lo, hi = snap.store, snap.lo, snap.hi
        need_cov = cov is not None and store.cov is None
        need_rate = rate is not None and store.rate is None
        if store.capacity - hi < n or need_cov or need_rate:
            store, lo, hi = self._regrow(snap, n, need_cov, need_rate)
        sl = slice(hi, hi + n)
        store.times[sl] = tt
        store.params[sl] = params
        if store.cov is not None:
            store.cov[sl] = 0.0 if cov is None else cov
        if store.rate is not None:
            store.rate[sl] = 0.0 if rate is None else rate
        store.seqs[sl] = np.arange(snap.counter + 1, snap.counter + n + 1)
        self._publish(snap, store, lo, hi + n, snap.counter + n, snap.ordered)

    def _append(self, t: Any, value: Relationship) -> None:
        tf = self._check_sample(t, value)
        snap = self._snap
        store, hi = snap.store, snap.hi
        last = store.times[hi - 1] if hi > snap.lo else -np.inf
        if tf > last:
            cov, rate = value._cov, value._rate
            if (hi == store.capacity or (cov is not None and store.cov is None)
                    or (rate is not None and store.rate is None)):
                self._append_arrays(snap, np.array([tf]), value._params[None],
                                    None if cov is None else cov[None],
                                    None if rate is None else rate[None])
                return
            # the hot path: fill slot hi (invisible to readers), then publish
            store.times[hi] = tf
            store.params[hi] = value._params
            if store.cov is not None:
                store.cov[hi] = 0.0 if cov is None else cov
            if store.rate is not None:
                store.rate[hi] = 0.0 if rate is None else rate
            seq = snap.counter + 1
            store.seqs[hi] = seq
            self._publish(snap, store, snap.lo, hi + 1, seq, snap.ordered)
        elif self.on_duplicate == "error":
            raise InvalidTimeError(
                f"{self.name}: sample at t={tf!r} is not after the latest sample "
                f"t={float(last)!r}; samples must be added in strictly increasing time (or "
                "create the state variable with on_duplicate='replace')"
            )
        else:
            self._merge(np.array([tf]), value._params[None],
                        None if value._cov is None else value._cov[None],
                        None if value._rate is None else value._rate[None])

    def _merge(
        self, tt: FloatArray, params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
    ) -> None:
        """Add validated samples in any time order, a later one replacing an earlier one at the
        same time (batch order, after the history): new arrays, then publish. O(n log n)."""
        snap = self._snap
        store, lo, hi = snap.store, snap.lo, snap.hi
        after = hi == lo or tt[0] > store.times[hi - 1]
        if after and (len(tt) == 1 or bool(np.all(np.diff(tt) > 0))):
            self._append_arrays(snap, tt, params, cov, rate)
            return
        m = len(tt)
        all_t = np.concatenate([store.times[lo:hi], tt])
        order = np.lexsort((np.arange(len(all_t)), all_t))  # by time, then history first
        st = all_t[order]
        keep = np.ones(len(st), dtype=bool)
        keep[:-1] = st[1:] != st[:-1]  # the last of equal times wins
        idx = order[keep]
        k = len(idx)
        with_cov = store.cov is not None or cov is not None
        with_rate = store.rate is not None or rate is not None
        new = _Store(max(16, 2 * k), self.relation_type, with_cov, with_rate)
        new.times[:k] = all_t[idx]
        new.params[:k] = np.concatenate([store.params[lo:hi], params])[idx]
        d = self.relation_type.dof
        if new.cov is not None:
            old_c = store.cov[lo:hi] if store.cov is not None else np.zeros((hi - lo, d, d))
            add_c = cov if cov is not None else np.zeros((m, d, d))
            new.cov[:k] = np.concatenate([old_c, add_c])[idx]
        if new.rate is not None:
            old_r = store.rate[lo:hi] if store.rate is not None else np.zeros((hi - lo, d))
            add_r = rate if rate is not None else np.zeros((m, d))
            new.rate[:k] = np.concatenate([old_r, add_r])[idx]
        seqs = np.concatenate([store.seqs[lo:hi],
                               np.arange(snap.counter + 1, snap.counter + m + 1)])[idx]
        new.seqs[:k] = seqs
        ordered = bool(np.all(np.diff(seqs) > 0))
        self._publish(snap, new, 0, k, snap.counter + m, ordered)

    def _publish(
        self, snap: _Snapshot, store: _Store, lo: int, hi: int, counter: int, ordered: bool
    ) -> None:
        """Drop what fell out of the window (advance ``lo``), then publish one new snapshot."""
        dropped = snap.dropped
        if self.window is not None and hi > lo:
            times = store.times
            cutoff = times[hi - 1] - self.window
            if times[lo] < cutoff:  # else nothing to drop: O(1)
                if times[lo + 1] >= cutoff:  # the steady state: one sample out, one in
                    k = 1
                else:
                    k = int(np.searchsorted(times[lo:hi], cutoff, side="left"))
                seqs = store.seqs
                last = int(seqs[lo + k - 1]) if ordered else int(np.max(seqs[lo : lo + k]))
                dropped = max(dropped, last)
                lo += k
        self._snap = _Snapshot(store, lo, hi, counter, dropped, ordered, snap.version + 1)

    def _regrow(
        self, snap: _Snapshot, extra: int, cov: bool, rate: bool
    ) -> tuple[_Store, int, int]:
        """New arrays holding the live samples, with room for ``extra`` more (doubling)."""
        old, lo, hi = snap.store, snap.lo, snap.hi
        n = hi - lo
        cap = max(16, 2 * n, n + extra)
        new = _Store(cap, self.relation_type, cov or old.cov is not None,
                     rate or old.rate is not None)
        new.times[:n] = old.times[lo:hi]
        new.params[:n] = old.params[lo:hi]
        if old.cov is not None and new.cov is not None:
            new.cov[:n] = old.cov[lo:hi]
        if old.rate is not None and new.rate is not None:
            new.rate[:n] = old.rate[lo:hi]
        new.seqs[:n] = old.seqs[lo:hi]
        return new, 0, n  # the interval cache starts afresh (readers refill what they use)

    def replication_batch(
        self, since: int, *, allow_lost: bool = False
    ) -> tuple[int, int, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """Samples changed after sequence number ``since``, in sequence order:
        ``(since, through, times, params, covariances, rates)`` (read-only copies).

        Raises :class:`~gsv.errors.InvalidArgumentError` when the window already dropped
        samples recorded after ``since`` (the batch would hide a gap), unless ``allow_lost``."""
        snap = self._snap
        if snap.dropped > since and not allow_lost:
            raise InvalidArgumentError(
                f"{self.name}: samples with sequence numbers in ({since}, {snap.dropped}] fell "
                f"out of its window ({self.window} s) before they were replicated; a batch "
                f"since {since} would leave a silent gap. Replicate more often than the window, "
                "or pass allow_lost=True to send what is left"
            )
        store, lo, hi = snap.store, snap.lo, snap.hi
        seqs = store.seqs[lo:hi]
        if snap.ordered:
            j = lo + int(np.searchsorted(seqs, since, side="right"))
            sel: IntArray | slice = slice(j, hi)
        else:
            idx = np.nonzero(seqs > since)[0]
            sel = lo + idx[np.argsort(seqs[idx], kind="stable")]
        return (
            since,
            snap.counter,
            _ro(store.times[sel]),
            _ro(store.params[sel]),
            None if store.cov is None else _ro(store.cov[sel]),
            None if store.rate is None else _ro(store.rate[sel]),
        )

    @property
    def sequence(self) -> int:
        """How many samples were recorded (or replaced) so far: the replication counter."""
        return self._snap.counter

    def _check_sample(self, t: Any, value: Relationship) -> float:
        if type(t) is float and math.isfinite(t):  # the hot path
            tf = t
        else:
            tt = as_times(t, f"{self.name}.update")
            if tt.ndim != 0:
                raise InvalidTimeError(f"{self.name}.update takes one time; got shape {tt.shape}")
            tf = float(tt)
        rt = self.relation_type
        if type(value) is not rt:
            raise InvalidRelationshipError(
                f"{self.name} holds {rt.__name__} values; got {type(value).__name__}"
            )
        if not value.single:
            raise InvalidRelationshipError(
                f"{self.name}.update takes a single value; got batch shape {value.shape}"
            )
        if not value.is_known:
            raise InvalidRelationshipError(f"{self.name}.update: an estimate must be known")
        if self.interpolation == "hermite" and not value._has_rate:
            raise InvalidRelationshipError(
                f"{self.name} interpolates with cubic Hermite, which needs each sample's rate; "
                "give the value a rate (e.g. Transform.from_components(..., velocity=..., "
                "angular_velocity=...))"
            )
        return tf

    # ------------------------------------------------------------------ reading
    def __len__(self) -> int:
        snap = self._snap
        return snap.hi - snap.lo

    @property
    def times(self) -> FloatArray:
        """Sample times (a read-only copy)."""
        snap = self._snap
        return _ro(snap.store.times[snap.lo : snap.hi])

    @property
    def coverage(self) -> tuple[float, float]:
        snap = self._snap
        if snap.hi == snap.lo:
            raise TimelineForwardError(f"{self.name} has no samples yet")
        return float(snap.store.times[snap.lo]), float(snap.store.times[snap.hi - 1])

    @property
    def latest_time(self) -> float:
        """Time of the last sample (raises when there is none)."""
        return self.coverage[1]

    def latest(self) -> Relationship:
        """The last sample, without searching the history."""
        snap = self._snap
        if snap.hi == snap.lo:
            raise TimelineForwardError(f"{self.name} has no samples yet")
        i = snap.hi - 1
        store = snap.store
        cls = self.relation_type
        cov = None if store.cov is None else np.array(store.cov[i])
        rate = None if store.rate is None else np.array(store.rate[i])
        return cls.core.new(np.array(store.params[i]), cov, True, rate)

    def covers(self, t: Any) -> BoolArray:
        tt = as_times(t, f"{self.name}.covers")
        snap = self._snap
        if snap.hi == snap.lo:
            return np.zeros(tt.shape, dtype=bool)
        lo, hi = float(snap.store.times[snap.lo]), float(snap.store.times[snap.hi - 1])
        if self.prediction is None:
            if self.extrapolation == "hold":
                return np.ones(tt.shape, dtype=bool)
            inside: BoolArray = (tt >= lo) & (tt <= hi)
            return inside
        out: BoolArray = ((tt >= lo) & (tt <= hi)) | ((tt > hi) & self.prediction.covers(tt))
        if self.extrapolation == "hold":
            out = out | (tt < lo)
        return out

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        snap = self._snap  # one snapshot for the whole query
        if tt.size == 0:
            return empty_value(self.relation_type, tt.shape), np.zeros(tt.shape, dtype=bool)
        if snap.hi == snap.lo:
            raise TimelineForwardError(
                f"{self.name} has no samples yet; cannot answer t={_first(tt)!r}"
            )
        times = snap.store.times
        span = (float(times[snap.lo]), float(times[snap.hi - 1]))

        def inside(x: FloatArray) -> Relationship:
            return self._interpolate(snap, x)

        if self.prediction is None:
            return self._policy(tt, span, inside)
        ahead = tt > span[1]
        if not np.any(ahead):
            return self._policy(tt, span, inside)
        if tt.ndim == 0:
            pv, _ = self.prediction._query(tt)
            return pv, np.ones((), dtype=bool)
        pred_value, _ = self.prediction._query(tt[ahead])
        rest = ~ahead
        parts: list[tuple[BoolArray, Relationship]] = [(ahead, pred_value)]
        if np.any(rest):
            parts.append((rest, self._policy(tt[rest], span, inside)[0]))
        return merge(self.relation_type, tt.shape, parts), ahead

    def _inside(self, tt: FloatArray) -> Relationship:
        return self._interpolate(self._snap, tt)

    def _interpolate(self, snap: _Snapshot, tt: FloatArray) -> Relationship:
        cls = self.relation_type
        store = snap.store
        sl = slice(snap.lo, snap.hi)
        times = store.times[sl]
        params = store.params[sl]
        n = len(times)
        if n == 1:
            p = np.array(np.broadcast_to(params[0], tt.shape + cls.param_shape))
            c = None
            if store.cov is not None:
                c = np.array(np.broadcast_to(store.cov[snap.lo], tt.shape + store.cov.shape[1:]))
            r = np.zeros(tt.shape + (cls.dof,))
            return cls.core.new(p, c, True, r)
        i: IntArray
        if tt.ndim == 0:
            k = min(max(int(np.searchsorted(times, tt, side="right")) - 1, 0), n - 2)
            i = np.asarray(k, dtype=np.intp)
        else:
            i = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, n - 2)
        t0 = times[i]
        dt = times[i + 1] - t0
        s = (tt - t0) / dt
        a, b = params[i], params[i + 1]
        cov = None if store.cov is None else store.cov[sl]
        rates = None if store.rate is None else store.rate[sl]
        if self.interpolation == "hold":
            j = np.where(s >= 1.0, i + 1, i)
            p = np.array(params[j])
            c = None if cov is None else np.array(cov[j])
            r = np.zeros(tt.shape + (cls.dof,)) if rates is None else np.array(rates[j])
            return cls.core.new(p, c, True, r)
        if self.interpolation == "hermite":
            assert rates is not None
            p, r = cls.core.hermite_params(a, b, rates[i], rates[i + 1], s, dt)
        else:
            p, r = cls.core.interpolate_interval(a, b, self._interval_data(snap, i), s, dt)
        c = None
        if cov is not None:
            w = s[..., None, None]
            c = cov[i] + w * (cov[i + 1] - cov[i])
        return cls.core.new(p if p.flags.c_contiguous else np.ascontiguousarray(p), c, True, r)

    def _linear_parts(self, tt: FloatArray) -> tuple[Any, ...] | None:
        """For one time inside the samples, with linear interpolation: ``(a, b, data, s, dt,
        covariance)``, what the interpolation needs, so that a derivation can interpolate several
        edges in one vectorized call (``Relationship.interpolate_many``). None otherwise."""
        snap = self._snap
        n = snap.hi - snap.lo
        if self.interpolation != "linear" or n < 2 or tt.ndim != 0:
            return None
        store = snap.store
        sl = slice(snap.lo, snap.hi)
        times = store.times[sl]
        tf = float(tt)
        if not float(times[0]) <= tf <= float(times[-1]):
            return None
        k = min(max(int(np.searchsorted(times, tt, side="right")) - 1, 0), n - 2)
        i = np.asarray(k, dtype=np.intp)
        t0 = times[i]
        dt = times[i + 1] - t0
        s = (tt - t0) / dt
        params = store.params[sl]
        c = None
        if store.cov is not None:
            cov = store.cov[sl]
            c = cov[i] + s[..., None, None] * (cov[i + 1] - cov[i])
        return params[i], params[i + 1], self._interval_data(snap, i), s, dt, c

    def _interval_data(self, snap: _Snapshot, i: IntArray) -> FloatArray | None:
        """Interpolation data of intervals ``i`` (relative to the snapshot's live samples),
        computed for the queried intervals only, and cached in pages of 1024 intervals of the
        snapshot's store (24 B per cached interval for ``Transform``). A single-time miss fills
        the page's missing intervals in one vectorized call; an array of times computes the
        distinct intervals it lacks in one call."""
        if not self._has_iv:
            return None
        cls = self.relation_type
        store = snap.store
        j = snap.lo + i
        p = store.params
        if not _CACHE_INTERVALS:
            need, pos = np.unique(j, return_inverse=True)
            fresh = cls.core.interval_data(p[need], p[need + 1])
            return None if fresh is None else fresh[pos.reshape(j.shape)]
        if j.ndim == 0:
            jj = int(j)
            page, off = divmod(jj, _PAGE)
            entry = store.iv.get(page)
            if entry is None or not entry[1][off]:
                entry = self._fill_page(snap, page, entry)
                if entry is None:
                    return None
            hit: FloatArray = entry[0][off]
            return hit
        # an array of times: compute the distinct intervals no page has yet, in one call, and
        # file them in their pages (a loop over the pages the query touches, never its times)
        need = np.unique(j)
        pages, starts = np.unique(need // _PAGE, return_index=True)
        ends = np.append(starts[1:], len(need))
        entries: list[tuple[FloatArray, BoolArray] | None] = []
        missing = []
        for page, a, b in zip(pages.tolist(), starts.tolist(), ends.tolist(), strict=True):
            entry = store.iv.get(page)
            here = need[a:b]
            entries.append(entry)
            missing.append(here if entry is None else here[~entry[1][here - page * _PAGE]])
        lacking = np.concatenate(missing)
        if len(lacking):
            fresh = cls.core.interval_data(p[lacking], p[lacking + 1])
            if fresh is None:
                return None
            c = 0
            for n_, (page, miss) in enumerate(zip(pages.tolist(), missing, strict=True)):
                if len(miss) == 0:
                    continue
                entry = entries[n_]
                if entry is None:
                    made = (np.empty((_PAGE, *fresh.shape[1:])), np.zeros(_PAGE, dtype=bool))
                    entry = store.iv.setdefault(page, made)
                    entries[n_] = entry
                entry[0][miss - page * _PAGE] = fresh[c : c + len(miss)]  # data, then flags
                entry[1][miss - page * _PAGE] = True
                c += len(miss)
        data = [e[0] for e in entries if e is not None]
        if len(data) == 1:
            one: FloatArray = data[0][j - int(pages[0]) * _PAGE]
            return one
        which = np.searchsorted(pages, j // _PAGE)
        out: FloatArray = np.stack(data)[which, j % _PAGE]
        return out

    def _fill_page(
        self, snap: _Snapshot, page: int, entry: tuple[FloatArray, BoolArray] | None
    ) -> tuple[FloatArray, BoolArray] | None:
        """Compute the intervals of cache ``page`` that this snapshot has and the page lacks."""
        store = snap.store
        first = page * _PAGE
        k = np.arange(max(first, snap.lo), min(first + _PAGE, snap.hi - 1))
        if entry is not None:
            k = k[~entry[1][k - first]]
            if len(k) == 0:  # another reader filled it meanwhile
                return entry
        fresh = self.relation_type.core.interval_data(store.params[k], store.params[k + 1])
        if fresh is None:
            return None
        if entry is None:
            made = (np.empty((_PAGE, *fresh.shape[1:])), np.zeros(_PAGE, dtype=bool))
            entry = store.iv.setdefault(page, made)  # atomic: one page wins, all use it
        entry[0][k - first] = fresh  # data first, then the flags that say it is there
        entry[1][k - first] = True
        return entry


def _ro(a: FloatArray) -> FloatArray:
    out = np.array(a)
    out.flags.writeable = False
    return out


def _first(tt: FloatArray) -> float:
    return float(np.ravel(tt)[0]) if tt.size else float("nan")
