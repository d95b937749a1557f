"""Lookup and interpolation over a sample buffer's snapshot.

A :class:`SampleLookup` answers times inside the samples of one
:class:`~gsv.timelines._buffer.Snapshot`: a binary search for each time's interval (vectorized
over all query times at once, O(log n)), then the interpolation mode:

- ``"linear"``: the type's ``interpolate_interval`` — for ``Transform`` linear in translation
  and slerp in rotation, exactly as ROS tf2 — and the interpolant's exact rate;
- ``"hold"``: zero-order hold, the latest sample at or before ``t`` (its rate if it has one,
  else zero);
- ``"hermite"``: cubic Hermite using the rates the samples carry.

Covariances interpolate linearly in every mode (held in ``"hold"``).

Interpolation data of an interval (``Relationship.interval_data``; ``Transform``: the relative
rotation vector) is computed for the intervals queried, when first queried, and cached in pages
of :data:`PAGE` intervals in the snapshot's arrays (``SampleArrays.iv``), filled data first,
flag second, so that readers on other threads only ever read complete entries. On free-threaded
CPython the cache is bypassed (:data:`_CACHE_INTERVALS`): each query computes what it needs, so
no reader depends on another's writes.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from .._arrays import FloatArray, IntArray
from ..errors import CallbackError
from ..relations import Relationship
from ._buffer import Snapshot
from ._protocol import BoolArray, LinearParts
from ._timeline import spread

#: Readers fill a per-interval interpolation cache (``Transform``: the relative rotation vector).
#: With the GIL, a reader's writes to it are ordered; on free-threaded CPython it is bypassed
#: (each query computes what it needs) so that no reader depends on another's writes.
_CACHE_INTERVALS = bool(getattr(sys, "_is_gil_enabled", lambda: True)())
PAGE = 1024  # intervals per cache page

Page = tuple[FloatArray, BoolArray]  # (data of PAGE intervals, which of them are filled)


def locate(times: FloatArray, tt: FloatArray) -> tuple[IntArray, FloatArray, FloatArray]:
    """For each time, its interval ``i`` among ``times`` (0 to n - 2; times outside go to the
    end intervals), the fraction ``s`` of the interval and its length ``dt``."""
    n = len(times)
    if tt.ndim == 0:  # one time: integer indexing (no gather), the same numbers
        k = min(max(int(times.searchsorted(tt, side="right")) - 1, 0), n - 2)
        t0k = times[k]
        dtk = times[k + 1] - t0k
        return np.asarray(k, dtype=np.intp), (tt - t0k) / dtk, dtk
    i: IntArray = np.clip(times.searchsorted(tt, side="right") - 1, 0, n - 2)
    t0 = times[i]
    dt = times[i + 1] - t0
    return i, (tt - t0) / dt, dt


def checked_interpolation(cls: type[Relationship], p: Any, batch: tuple[int, ...]) -> FloatArray:
    """A user type's interpolated parameters between known samples: of shape ``batch +
    param_shape`` and finite, else a CallbackError naming the hook (a NaN there would make a
    value reported known hold NaN)."""
    want = batch + cls.param_shape
    out = np.asarray(p, dtype=np.float64)
    if out.shape != want:
        raise CallbackError(
            f"{cls.__name__}'s interpolation (core.interpolate_params / interpolate_interval) "
            f"returned shape {out.shape} between samples; expected {want} (the times' batch "
            "plus param_shape)")
    if not np.isfinite(out).all():
        raise CallbackError(
            f"{cls.__name__}'s interpolation (core.interpolate_params / interpolate_interval) "
            "returned NaN or inf between finite samples; an interpolated value of known "
            "samples must be finite")
    return out


class SampleLookup:
    """Interval search and interpolation for one relationship type and mode (see the module
    docstring). Holds no samples: every call reads the one snapshot it is given."""

    __slots__ = ("_has_iv", "covariance", "interpolation", "relation_type")

    def __init__(self, relation_type: type[Relationship], interpolation: str,
                 covariance: str = "linear") -> None:
        self.relation_type = relation_type
        self.interpolation = interpolation
        #: "linear" in the stored covariance, or "pose": the type's interpolate_covariance
        self.covariance = covariance
        self._has_iv = relation_type.core.has_interval_data

    def _cov_between(self, c0: FloatArray, c1: FloatArray, s: FloatArray, a: FloatArray,
                     b: FloatArray, p: FloatArray | None) -> FloatArray:
        if self.covariance == "pose":
            return self.relation_type.core.interpolate_covariance(c0, c1, s, a, b, p)
        out: FloatArray = c0 + s[..., None, None] * (c1 - c0)
        return out

    def interpolate(self, snap: Snapshot, tt: FloatArray) -> Relationship:
        """The value at times ``tt`` (inside the snapshot's samples, or clipped to them)."""
        cls = self.relation_type
        a = snap.arrays
        sl = slice(snap.lo, snap.hi)
        times, params = a.times[sl], a.params[sl]
        cov = None if a.cov is None else a.cov[sl]
        rates = None if a.rate is None else a.rate[sl]
        if len(times) == 1:  # the one sample, with its rate if it has one
            c = None if cov is None else spread(cov[0], tt.shape)
            r = (np.zeros(tt.shape + (cls.dof,)) if rates is None
                 else spread(rates[0], tt.shape))
            return cls.core.new(spread(params[0], tt.shape), c, True, r)
        i, s, dt = locate(times, tt)
        if self.interpolation == "hold":
            j = np.where(s >= 1.0, i + 1, i)
            c = None if cov is None else np.array(cov[j])
            r = np.zeros(tt.shape + (cls.dof,)) if rates is None else np.array(rates[j])
            return cls.core.new(np.array(params[j]), c, True, r)
        a0, b0 = params[i], params[i + 1]
        if self.interpolation == "hermite":
            assert rates is not None
            p, r = cls.core.hermite_params(a0, b0, rates[i], rates[i + 1], s, dt)
        else:
            p, r = cls.core.interpolate_interval(a0, b0, self.interval_data(snap, i), s, dt)
        if cls.core.user_type:
            p = checked_interpolation(cls, p, tt.shape)
        c = None if cov is None else self._cov_between(
            cov[i], cov[i + 1], s, a0, b0, p if self.interpolation == "hermite" else None)
        return cls.core.new(p if p.flags.c_contiguous else np.ascontiguousarray(p), c, True, r)

    def linear_parts(self, snap: Snapshot, tt: FloatArray) -> LinearParts | None:
        """For one time inside the samples, with linear interpolation: what the interpolation
        needs (see :data:`~gsv.timelines._protocol.LinearParts`). None otherwise."""
        n = snap.hi - snap.lo
        if self.interpolation != "linear" or n < 2 or tt.ndim != 0:
            return None
        a = snap.arrays
        sl = slice(snap.lo, snap.hi)
        times = a.times[sl]
        if not float(times[0]) <= float(tt) <= float(times[-1]):
            return None
        i, s, dt = locate(times, tt)
        k = int(i)
        params = a.params[sl]
        c = None
        if a.cov is not None:  # the interpolation's arithmetic at one interval
            cov = a.cov[sl]
            c = self._cov_between(cov[k], cov[k + 1], np.asarray(s), params[k],
                                  params[k + 1], None)
        # (copies of the two samples: a value's deferred rate may hold them, and must not pin
        # the buffer's arrays)
        return params[k].copy(), params[k + 1].copy(), self.interval_data(snap, i), s, dt, c

    # ------------------------------------------------------------------ interval cache
    def interval_data(self, snap: Snapshot, i: IntArray) -> FloatArray | None:
        """Interpolation data of intervals ``i`` (relative to the snapshot's live samples),
        computed for the queried intervals only, and cached in pages of 1024 intervals of the
        snapshot's arrays (24 B per cached interval for ``Transform``). A single-time miss fills
        the page's missing intervals in one vectorized call; an array of times computes the
        distinct intervals it lacks in one call."""
        if not self._has_iv:
            return None
        j = snap.lo + i
        if not _CACHE_INTERVALS:
            p = snap.arrays.params
            need, pos = np.unique(j, return_inverse=True)
            fresh = self.relation_type.core.interval_data(p[need], p[need + 1])
            return None if fresh is None else fresh[pos.reshape(j.shape)]
        if j.ndim == 0:
            return self._cached_one(snap, int(j))
        return self._cached_many(snap, j)

    def _cached_one(self, snap: Snapshot, j: int) -> FloatArray | None:
        """Interval ``j``'s data from its page, filling the page first if it lacks it."""
        page, off = divmod(j, PAGE)
        entry = snap.arrays.iv.get(page)
        if entry is None or not entry[1][off]:
            entry = self._fill_page(snap, page, entry)
            if entry is None:
                return None
        hit: FloatArray = entry[0][off]
        return hit

    def _cached_many(self, snap: Snapshot, j: IntArray) -> FloatArray | None:
        """Intervals ``j``'s data: the distinct intervals no page has yet are computed in one
        call and filed in their pages (a loop over the pages the query touches, never over its
        times)."""
        iv = snap.arrays.iv
        need = np.unique(j)
        pages, starts = np.unique(need // PAGE, return_index=True)
        ends = np.append(starts[1:], len(need))
        entries: list[Page | None] = []
        missing = []
        for page, a, b in zip(pages.tolist(), starts.tolist(), ends.tolist(), strict=True):
            entry = iv.get(page)
            here = need[a:b]
            entries.append(entry)
            missing.append(here if entry is None else here[~entry[1][here - page * PAGE]])
        lacking = np.concatenate(missing)
        if len(lacking):
            p = snap.arrays.params
            fresh = self.relation_type.core.interval_data(p[lacking], p[lacking + 1])
            if fresh is None:
                return None
            c = 0
            for n, (page, miss) in enumerate(zip(pages.tolist(), missing, strict=True)):
                if len(miss):
                    entries[n] = _file(iv, page, entries[n], miss - page * PAGE,
                                       fresh[c : c + len(miss)])
                    c += len(miss)
        data = [e[0] for e in entries if e is not None]
        if len(data) == 1:
            one: FloatArray = data[0][j - int(pages[0]) * PAGE]
            return one
        which = np.searchsorted(pages, j // PAGE)
        out: FloatArray = np.stack(data)[which, j % PAGE]
        return out

    def _fill_page(self, snap: Snapshot, page: int, entry: Page | None) -> Page | None:
        """Compute the intervals of cache ``page`` that this snapshot has and the page lacks."""
        a = snap.arrays
        first = page * PAGE
        k = np.arange(max(first, snap.lo), min(first + PAGE, snap.hi - 1))
        if entry is not None:
            k = k[~entry[1][k - first]]
            if len(k) == 0:  # another reader filled it meanwhile
                return entry
        fresh = self.relation_type.core.interval_data(a.params[k], a.params[k + 1])
        if fresh is None:
            return None
        return _file(a.iv, page, entry, k - first, fresh)


def _file(
    iv: dict[int, Page], page: int, entry: Page | None, offsets: IntArray, fresh: Any
) -> Page:
    """Store ``fresh`` data at ``offsets`` of cache ``page`` (made on first use: one page wins
    among racing readers, all use it): data first, then the flags that say it is there."""
    if entry is None:
        made = (np.empty((PAGE, *fresh.shape[1:])), np.zeros(PAGE, dtype=bool))
        entry = iv.setdefault(page, made)  # atomic
    entry[0][offsets] = fresh
    entry[1][offsets] = True
    return entry
