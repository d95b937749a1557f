"""Sampled timelines: a value history of estimates ``(t, value)``.

Storage is a set of growable arrays (capacity doubling: amortized O(1) append; 10^6 samples are
a few tens of MB for ``Transform``), lookup is a binary search (O(log n)) vectorized over all query
times at once.

Interpolation between samples (``interpolation=``):

- ``"linear"`` (default): the type's ``interpolate_params`` — for ``Transform`` linear in
  translation and slerp in rotation, exactly as ROS tf2 — and the interpolant's exact rate;
- ``"hold"``: zero-order hold, the latest sample at or before ``t`` (its rate if it has one,
  else zero);
- ``"hermite"``: cubic Hermite using the rates the samples carry (``update`` requires them).

Covariances interpolate linearly in every mode (held in ``"hold"``).

Samples must come in strictly increasing time (``on_duplicate="error"``, the default: a clear
:class:`~gsv.errors.InvalidTimeError`). With ``on_duplicate="replace"``, a sample at an existing
time replaces it and an older sample is inserted in order (O(n) for an insertion).

``window=`` keeps only the samples of the last ``window`` seconds (like tf2's cache time), for
long-running processes. ``prediction=`` is a timeline that answers times after the last sample
(for example a conic or polynomial propagation from the last estimate); those answers are flagged
in ``predicted``. ``extrapolation="hold"`` holds the end values instead of raising.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from ..errors import InvalidRelationshipError, InvalidTimeError, TimelineForwardError
from ..relations import Relationship
from ._timeline import BoolArray, Extrapolation, FloatArray, Timeline, as_times, merge

Interpolation = Literal["linear", "hold", "hermite"]
OnDuplicate = Literal["error", "replace"]


class SampledTimeline(Timeline):
    """A value history of sampled estimates (see the module docstring)."""

    def __init__(
        self,
        relation_type: type[Relationship],
        *,
        name: str = "timeline",
        interpolation: Interpolation = "linear",
        on_duplicate: OnDuplicate = "error",
        window: float | None = None,
        extrapolation: Extrapolation = "raise",
        prediction: Timeline | None = None,
    ) -> None:
        super().__init__(relation_type, name=name, extrapolation=extrapolation)
        if interpolation not in ("linear", "hold", "hermite"):
            raise ValueError(
                f"interpolation must be 'linear', 'hold' or 'hermite'; got {interpolation!r}"
            )
        if on_duplicate not in ("error", "replace"):
            raise ValueError(f"on_duplicate must be 'error' or 'replace'; got {on_duplicate!r}")
        if window is not None and not (np.isfinite(window) and window > 0):
            raise ValueError(f"window must be a positive number of seconds; got {window!r}")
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
        self.interpolation: Interpolation = interpolation
        self.on_duplicate: OnDuplicate = on_duplicate
        self.window = window
        self.prediction = prediction
        cap = 16
        self._lo = 0  # first live sample (samples before it fell out of the window)
        self._hi = 0  # one past the last sample
        self._times = np.empty(cap)
        self._params = np.empty((cap, *relation_type.param_shape))
        self._cov: FloatArray | None = None
        self._rate: FloatArray | None = None
        self._seqs = np.zeros(cap, dtype=np.int64)  # replication sequence number per sample
        self._counter = 0
        # per-interval interpolation data (Transform: the relative rotation vector), computed
        # lazily once per interval; valid for intervals starting below _iv_upto
        self._iv: FloatArray | None = None
        self._iv_upto = 0

    # ------------------------------------------------------------------ writing
    def extend(self, times: Any, values: Relationship) -> None:
        """Append many samples at once: ``times`` (N,) strictly increasing and after the latest
        sample, ``values`` a batch of N values. Validated as a whole; nothing is added on error."""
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
        last = self._times[self._hi - 1] if self._hi > self._lo else -np.inf
        if len(tt) and (np.any(np.diff(tt) <= 0) or tt[0] <= last):
            raise InvalidTimeError(
                f"{self.name}.update_many: times must increase strictly and come after the "
                f"latest sample t={float(last)!r}"
            )
        n = len(tt)
        while len(self._times) - self._hi < n:
            self._grow(extra=n)
        sl = slice(self._hi, self._hi + n)
        d = rt.dof
        if values._cov is not None and self._cov is None:
            self._cov = np.zeros((len(self._times), d, d))
        if values._rate is not None and self._rate is None:
            self._rate = np.zeros((len(self._times), d))
        self._times[sl] = tt
        self._params[sl] = values._params
        if self._cov is not None:
            self._cov[sl] = values.covariance
        if self._rate is not None:
            self._rate[sl] = 0.0 if values._rate is None else values._rate
        self._seqs[sl] = np.arange(self._counter + 1, self._counter + n + 1)
        self._counter += n
        self._hi += n
        self._trim()
        self._version += 1

    def replication_batch(self, since: int) -> tuple[int, int, FloatArray, FloatArray,
                                                     FloatArray | None, FloatArray | None]:
        """Samples changed after sequence number ``since``, in sequence order:
        ``(since, through, times, params, covariances, rates)``."""
        seqs = self._seqs[self._lo : self._hi]
        idx = np.nonzero(seqs > since)[0]
        idx = idx[np.argsort(seqs[idx], kind="stable")]
        j = self._lo + idx
        return (
            since,
            self._counter,
            np.array(self._times[j]),
            np.array(self._params[j]),
            None if self._cov is None else np.array(self._cov[j]),
            None if self._rate is None else np.array(self._rate[j]),
        )

    @property
    def sequence(self) -> int:
        """How many samples were recorded (or replaced) so far: the replication counter."""
        return self._counter

    def append(self, t: Any, value: Relationship) -> None:
        """Record ``value`` at time ``t`` (validated; a rejected sample changes nothing)."""
        tf = self._check_sample(t, value)
        n = self._hi - self._lo
        last = self._times[self._hi - 1] if n else -np.inf
        if tf > last:
            self._push(tf, value)
        elif self.on_duplicate == "error":
            raise InvalidTimeError(
                f"{self.name}: sample at t={tf!r} is not after the latest sample "
                f"t={float(last)!r}; samples must be added in strictly increasing time (or "
                "create the state variable with on_duplicate='replace')"
            )
        else:
            self._replace_or_insert(tf, value)
        self._trim()
        self._version += 1

    def _check_sample(self, t: Any, value: Relationship) -> float:
        tt = as_times(t, f"{self.name}.update")
        if tt.ndim != 0:
            raise InvalidTimeError(f"{self.name}.update takes one time; got shape {tt.shape}")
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
        return float(tt)

    def _push(self, tf: float, value: Relationship) -> None:
        if self._hi == len(self._times):
            self._grow()
        i = self._hi
        self._store(i, tf, value)
        self._hi += 1

    def _store(self, i: int, tf: float, value: Relationship) -> None:
        d = self.relation_type.dof
        if value._cov is not None and self._cov is None:
            self._cov = np.zeros((len(self._times), d, d))
        if value._rate is not None and self._rate is None:
            self._rate = np.zeros((len(self._times), d))
        self._times[i] = tf
        self._params[i] = value._params
        if self._cov is not None:
            self._cov[i] = value.covariance
        if self._rate is not None:
            self._rate[i] = 0.0 if value._rate is None else value._rate
        self._counter += 1
        self._seqs[i] = self._counter

    def _grow(self, extra: int = 0) -> None:
        n = self._hi - self._lo
        cap = max(16, 2 * n, n + 2 * extra)
        sl = slice(self._lo, self._hi)
        times = np.empty(cap)
        times[:n] = self._times[sl]
        params = np.empty((cap, *self.relation_type.param_shape))
        params[:n] = self._params[sl]
        if self._cov is not None:
            cov = np.zeros((cap, *self._cov.shape[1:]))
            cov[:n] = self._cov[sl]
            self._cov = cov
        if self._rate is not None:
            rate = np.zeros((cap, self._rate.shape[1]))
            rate[:n] = self._rate[sl]
            self._rate = rate
        seqs = np.zeros(cap, dtype=np.int64)
        seqs[:n] = self._seqs[sl]
        self._times, self._params, self._seqs = times, params, seqs
        self._lo, self._hi = 0, n
        self._iv, self._iv_upto = None, 0

    def _replace_or_insert(self, tf: float, value: Relationship) -> None:
        times = self._times[self._lo : self._hi]
        j = int(np.searchsorted(times, tf))
        self._iv, self._iv_upto = None, 0
        if j < len(times) and times[j] == tf:
            self._store(self._lo + j, tf, value)
            return
        if self._hi == len(self._times):
            self._grow()
            times = self._times[self._lo : self._hi]
        i = self._lo + j
        for arr in (self._times, self._params, self._cov, self._rate, self._seqs):
            if arr is not None:
                arr[i + 1 : self._hi + 1] = arr[i : self._hi].copy()
        self._hi += 1
        self._store(i, tf, value)

    def _trim(self) -> None:
        if self.window is None or self._hi == self._lo:
            return
        cutoff = self._times[self._hi - 1] - self.window
        k = int(np.searchsorted(self._times[self._lo : self._hi], cutoff, side="left"))
        self._lo += k

    # ------------------------------------------------------------------ reading
    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def times(self) -> FloatArray:
        """Sample times (a read-only copy)."""
        out = np.array(self._times[self._lo : self._hi])
        out.flags.writeable = False
        return out

    @property
    def coverage(self) -> tuple[float, float]:
        if self._hi == self._lo:
            raise TimelineForwardError(f"{self.name} has no samples yet")
        return float(self._times[self._lo]), float(self._times[self._hi - 1])

    @property
    def latest_time(self) -> float:
        """Time of the last sample (raises when there is none)."""
        return self.coverage[1]

    def latest(self) -> Relationship:
        """The last sample, without searching the history."""
        if self._hi == self._lo:
            raise TimelineForwardError(f"{self.name} has no samples yet")
        i = self._hi - 1
        cls = self.relation_type
        cov = None if self._cov is None else np.array(self._cov[i])
        rate = None if self._rate is None else np.array(self._rate[i])
        return cls._new(np.array(self._params[i]), cov, True, rate)

    def covers(self, t: Any) -> BoolArray:
        tt = as_times(t, f"{self.name}.covers")
        if self._hi == self._lo:
            return np.zeros(tt.shape, dtype=bool)
        if self.prediction is not None:
            lo, hi = self.coverage
            pred = self.prediction.covers(tt)
            out: BoolArray = ((tt >= lo) & (tt <= hi)) | ((tt > hi) & pred)
            if self.extrapolation == "hold":
                out = out | (tt < lo)
            return out
        return super().covers(tt)

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        if self._hi == self._lo:
            raise TimelineForwardError(
                f"{self.name} has no samples yet; cannot answer t={_first(tt)!r}"
            )
        if self.prediction is None:
            return super()._query(tt)
        hi = self.coverage[1]
        ahead = tt > hi
        if not np.any(ahead):
            return super()._query(tt)
        if tt.ndim == 0:
            v, p = self._query(tt.reshape(1))
            return v[0], p[0]
        cls = self.relation_type
        pred_value, _ = self.prediction._query(tt[ahead])
        rest = ~ahead
        parts: list[tuple[BoolArray, Relationship]] = [(ahead, pred_value)]
        if np.any(rest):
            parts.append((rest, super()._query(tt[rest])[0]))
        return merge(cls, tt.shape, parts), ahead

    def _inside(self, tt: FloatArray) -> Relationship:
        cls = self.relation_type
        sl = slice(self._lo, self._hi)
        times = self._times[sl]
        params = self._params[sl]
        n = len(times)
        if n == 1:
            p = np.array(np.broadcast_to(params[0], tt.shape + cls.param_shape))
            c = None
            if self._cov is not None:
                c = np.array(np.broadcast_to(self._cov[self._lo], tt.shape + self._cov.shape[1:]))
            r = np.zeros(tt.shape + (cls.dof,))
            return cls._new(p, c, True, r)
        i: np.ndarray[Any, np.dtype[np.intp]]
        if tt.ndim == 0:
            k = min(max(int(np.searchsorted(times, tt, side="right")) - 1, 0), n - 2)
            i = np.asarray(k, dtype=np.intp)
        else:
            i = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, n - 2)
        t0 = times[i]
        dt = times[i + 1] - t0
        s = (tt - t0) / dt
        a, b = params[i], params[i + 1]
        cov = None if self._cov is None else self._cov[sl]
        rates = None if self._rate is None else self._rate[sl]
        if self.interpolation == "hold":
            j = np.where(s >= 1.0, i + 1, i)
            p = np.array(params[j])
            c = None if cov is None else np.array(cov[j])
            r = np.zeros(tt.shape + (cls.dof,)) if rates is None else np.array(rates[j])
            return cls._new(p, c, True, r)
        if self.interpolation == "hermite":
            assert rates is not None
            p, r = cls.hermite_params(a, b, rates[i], rates[i + 1], s, dt)
        else:
            p, r = cls.interpolate_interval(a, b, self._interval_data(i), s, dt)
        c = None
        if cov is not None:
            w = s[..., None, None]
            c = cov[i] + w * (cov[i + 1] - cov[i])
        return cls._new(p if p.flags.c_contiguous else np.ascontiguousarray(p), c, True, r)


    def _linear_parts(self, tt: FloatArray) -> tuple[Any, ...] | None:
        """For one time inside the samples, with linear interpolation: ``(a, b, data, s, dt,
        covariance)``, what the interpolation needs, so that a derivation can interpolate several
        edges in one vectorized call (``Relationship.interpolate_many``). None otherwise."""
        n = self._hi - self._lo
        if self.interpolation != "linear" or n < 2 or tt.ndim != 0:
            return None
        sl = slice(self._lo, self._hi)
        times = self._times[sl]
        tf = float(tt)
        if not float(times[0]) <= tf <= float(times[-1]):
            return None
        k = min(max(int(np.searchsorted(times, tt, side="right")) - 1, 0), n - 2)
        i = np.asarray(k, dtype=np.intp)
        t0 = times[i]
        dt = times[i + 1] - t0
        s = (tt - t0) / dt
        params = self._params[sl]
        c = None
        if self._cov is not None:
            cov = self._cov[sl]
            c = cov[i] + s[..., None, None] * (cov[i + 1] - cov[i])
        return params[i], params[i + 1], self._interval_data(i), s, dt, c

    def _interval_data(self, i: np.ndarray[Any, np.dtype[np.intp]]) -> FloatArray | None:
        """Interpolation data of intervals ``i`` (relative to the live samples), cached."""
        cls = self.relation_type
        lo, hi = self._lo, self._hi
        start = max(self._iv_upto, lo)
        if start < hi - 1:
            fresh = cls.interval_data(self._params[start : hi - 1], self._params[start + 1 : hi])
            if fresh is None:
                return None
            if self._iv is None or self._iv.shape[0] != len(self._times):
                self._iv = np.zeros((len(self._times), *fresh.shape[1:]))
            self._iv[start : hi - 1] = fresh
            self._iv_upto = hi - 1
        if self._iv is None:
            return None
        out: FloatArray = self._iv[lo + i]
        return out


def _first(tt: FloatArray) -> float:
    return float(np.ravel(tt)[0]) if tt.size else float("nan")
