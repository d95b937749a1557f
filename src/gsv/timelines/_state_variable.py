"""State variables: a relationship's value history over time.

A :class:`StateVariable` holds sampled estimates ``(t, value)`` in time order, in growable
arrays (amortized O(1) append, O(log n) lookup), and answers ``at(t)`` for one time or an array of
times without a Python loop over the times. Between samples it interpolates with the
relationship type's ``interpolate_params`` (for ``Transform``: linear translation, slerp
rotation, as ROS tf2), and linearly in covariance. Outside its samples it raises
:class:`~gsv.errors.TimelineRangeError`.
"""

from __future__ import annotations

from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..errors import (
    InvalidRelationshipError,
    InvalidTimeError,
    TimelineBackwardError,
    TimelineForwardError,
)
from ..relations import Relationship

R = TypeVar("R", bound=Relationship)

FloatArray = NDArray[np.float64]


def as_times(t: Any, what: str) -> FloatArray:
    """Validate query or sample times: float64, finite."""
    try:
        arr = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidTimeError(
            f"{what}: a time must be a number of seconds (float) or an array of them; "
            f"got {type(t).__name__}"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise InvalidTimeError(f"{what}: times must be finite; got NaN or inf")
    return arr


class StateVariable(Generic[R]):
    """A named relationship state with a value history.

    ``update(t, value)`` records an estimate at time ``t`` (times strictly increase);
    ``at(t)`` returns the value at ``t`` (float or array of N times; batch shape ``t.shape``).
    ``version`` increases on every change, so caches keyed by it cannot go stale.
    """

    def __init__(self, name: str, relation_type: type[R]) -> None:
        if not (isinstance(relation_type, type) and issubclass(relation_type, Relationship)):
            raise InvalidRelationshipError(
                f"StateVariable {name!r}: relation_type must be a Relationship subclass such as "
                f"gsv.Transform; got {relation_type!r}"
            )
        self.name = name
        self.relation_type = relation_type
        self.version = 0
        self._n = 0
        self._times = np.empty(16)
        self._params = np.empty((16, *relation_type.param_shape))
        self._cov: FloatArray | None = None

    # ------------------------------------------------------------------ writing
    def update(self, t: float, value: R) -> None:
        """Record the estimate ``value`` at time ``t`` (later than every earlier sample)."""
        tt = as_times(t, f"StateVariable {self.name!r}.update")
        if tt.ndim != 0:
            raise InvalidTimeError(
                f"StateVariable {self.name!r}.update takes one time; got shape {tt.shape}"
            )
        if type(value) is not self.relation_type:
            raise InvalidRelationshipError(
                f"StateVariable {self.name!r} holds {self.relation_type.__name__} values; "
                f"got {type(value).__name__}"
            )
        if not value.single:
            raise InvalidRelationshipError(
                f"StateVariable {self.name!r}.update takes a single value; got batch shape "
                f"{value.shape}"
            )
        if not value.is_known:
            raise InvalidRelationshipError(
                f"StateVariable {self.name!r}.update: an estimate must be known"
            )
        tf = float(tt)
        if self._n and tf <= self._times[self._n - 1]:
            raise InvalidTimeError(
                f"StateVariable {self.name!r}: sample at t={tf!r} is not after the latest "
                f"sample t={float(self._times[self._n - 1])!r}; samples must be added in "
                "strictly increasing time"
            )
        if self._n == len(self._times):
            self._grow()
        if value.has_covariance and self._cov is None:
            d = self.relation_type.dof
            self._cov = np.zeros((len(self._times), d, d))
        self._times[self._n] = tf
        self._params[self._n] = value.params
        if self._cov is not None:
            self._cov[self._n] = value.covariance
        self._n += 1
        self.version += 1

    def _grow(self) -> None:
        cap = 2 * len(self._times)
        times = np.empty(cap)
        times[: self._n] = self._times[: self._n]
        params = np.empty((cap, *self.relation_type.param_shape))
        params[: self._n] = self._params[: self._n]
        self._times, self._params = times, params
        if self._cov is not None:
            cov = np.zeros((cap, *self._cov.shape[1:]))
            cov[: self._n] = self._cov[: self._n]
            self._cov = cov

    # ------------------------------------------------------------------ reading
    def __len__(self) -> int:
        return self._n

    @property
    def times(self) -> FloatArray:
        """Sample times (a read-only copy)."""
        out = np.array(self._times[: self._n])
        out.flags.writeable = False
        return out

    @property
    def coverage(self) -> tuple[float, float]:
        """``(first, last)`` sample times."""
        if not self._n:
            raise TimelineForwardError(f"StateVariable {self.name!r} has no samples yet")
        return float(self._times[0]), float(self._times[self._n - 1])

    def at(self, t: Any) -> R:
        """The value at ``t`` (float, or array of times: batch shape ``t.shape``)."""
        tt = as_times(t, f"StateVariable {self.name!r}.at")
        n = self._n
        if n == 0:
            raise TimelineForwardError(
                f"StateVariable {self.name!r} has no samples yet; cannot answer t={_fmt(tt)}"
            )
        times = self._times[:n]
        lo, hi = float(times[0]), float(times[n - 1])
        if np.any(tt < lo):
            raise TimelineBackwardError(
                f"StateVariable {self.name!r}: t={_fmt(tt[tt < lo])} is before its coverage "
                f"[{lo!r}, {hi!r}]"
            )
        if np.any(tt > hi):
            raise TimelineForwardError(
                f"StateVariable {self.name!r}: t={_fmt(tt[tt > hi])} is after its coverage "
                f"[{lo!r}, {hi!r}]"
            )
        cls = self.relation_type
        if n == 1:
            p = np.array(np.broadcast_to(self._params[0], tt.shape + cls.param_shape))
            c = None if self._cov is None else np.array(
                np.broadcast_to(self._cov[0], tt.shape + self._cov.shape[1:])
            )
            return cls._new(p, c)
        i = np.clip(np.searchsorted(times, tt, side="right") - 1, 0, n - 2)
        t0, t1 = times[i], times[i + 1]
        s = (tt - t0) / (t1 - t0)
        p = cls.interpolate_params(self._params[i], self._params[i + 1], s)
        c = None
        if self._cov is not None:
            w = s[..., None, None]
            c = self._cov[i] + w * (self._cov[i + 1] - self._cov[i])
        return cls._new(np.ascontiguousarray(p), c)

    def __repr__(self) -> str:
        span = ""
        if self._n:
            span = f", t=[{float(self._times[0])!r}, {float(self._times[self._n - 1])!r}]"
        return (
            f"StateVariable({self.name!r}, {self.relation_type.__name__}, "
            f"{self._n} samples{span})"
        )


def _fmt(t: FloatArray) -> str:
    flat = np.ravel(t)
    if flat.size == 1:
        return repr(float(flat[0]))
    return f"{float(flat[0])!r} (and {flat.size - 1} more)"
