"""The timeline protocol: a relationship as a function of time.

A :class:`Timeline` answers ``at(t)`` for one time or an array of times (one value whose batch
shape is ``t.shape``, computed without a Python loop over the times), knows its ``coverage`` and
carries a ``version`` that increases on every change. Outside its coverage it follows its
``extrapolation`` policy:

- ``"raise"`` (default): :class:`~gsv.errors.TimelineBackwardError` before the coverage,
  :class:`~gsv.errors.TimelineForwardError` after it, naming the timeline, the time and the
  covered interval;
- ``"hold"``: the value at the nearest end of the coverage, with zero rate.

Sampled timelines add a third: a *prediction* timeline answers times after the last estimate
(history, expectation and plan in one timeline), and the answer says so (``predicted`` mask).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import (
    InvalidRelationshipError,
    InvalidTimeError,
    TimelineBackwardError,
    TimelineForwardError,
)
from ..relations import Relationship

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Extrapolation = Literal["raise", "hold"]


def is_relationship_type(x: Any) -> bool:
    return isinstance(x, type) and issubclass(x, Relationship)


def as_times(t: Any, what: str) -> FloatArray:
    """Validate query or sample times: float64, finite."""
    if isinstance(t, str | bytes):
        raise InvalidTimeError(
            f"{what}: a time must be a number of seconds (float) or an array of them; got a "
            "string (convert ISO-8601 with gsv.time.from_iso)"
        )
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


class Timeline(ABC):
    """A relationship value as a function of time (see the module docstring)."""

    relation_type: type[Relationship]
    name: str
    extrapolation: Extrapolation

    def __init__(
        self,
        relation_type: type[Relationship],
        *,
        name: str = "timeline",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        if not is_relationship_type(relation_type):
            raise InvalidRelationshipError(
                f"{name}: relation_type must be a Relationship subclass; got {relation_type!r}"
            )
        if extrapolation not in ("raise", "hold"):
            raise ValueError(f"extrapolation must be 'raise' or 'hold'; got {extrapolation!r}")
        self.relation_type = relation_type
        self.name = name
        self.extrapolation = extrapolation
        self._version = 0

    # ------------------------------------------------------------------ to provide
    @property
    @abstractmethod
    def coverage(self) -> tuple[float, float]:
        """``(start, end)`` of the times this timeline answers from its own content."""

    @abstractmethod
    def _inside(self, tt: FloatArray) -> Relationship:
        """The value at times inside the coverage (already checked), batch shape ``tt.shape``."""

    # ------------------------------------------------------------------ derived
    @property
    def version(self) -> int:
        return self._version

    @property
    def is_constant(self) -> bool:
        return False

    def covers(self, t: Any) -> BoolArray:
        """Where ``at(t)`` answers (within coverage, or everywhere under a hold policy)."""
        tt = as_times(t, f"{self.name}.covers")
        if self.extrapolation == "hold":
            return np.ones(tt.shape, dtype=bool)
        lo, hi = self.coverage
        out: BoolArray = (tt >= lo) & (tt <= hi)
        return out

    def at(self, t: Any) -> Relationship:
        """The value at ``t`` (float, or array of times: batch shape ``t.shape``)."""
        return self._query(as_times(t, f"{self.name}.at"))[0]

    def predicted(self, t: Any) -> BoolArray:
        """True where ``at(t)`` is answered by a prediction rather than by estimates."""
        return self._query(as_times(t, f"{self.name}.predicted"))[1]

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        """Value and predicted mask at validated times, applying the extrapolation policy."""
        lo, hi = self.coverage
        if tt.ndim == 0 and lo <= float(tt) <= hi:  # the common scalar case, without reductions
            return self._inside(tt), _FALSE
        before = tt < lo
        after = tt > hi
        none = np.zeros(tt.shape, dtype=bool)
        if not (np.any(before) or np.any(after)):
            return self._inside(tt), none
        if self.extrapolation == "raise":
            self._raise_range(tt, before, after)
        clipped = np.clip(tt, lo, hi)
        value = self._inside(clipped)
        if value._rate is not None:
            rate = np.array(value._rate)
            rate[before | after] = 0.0
            value = type(value)._new(value._params, value._cov, value._known, rate)
        return value, none

    def _raise_range(self, tt: FloatArray, before: BoolArray, after: BoolArray) -> None:
        lo, hi = self.coverage
        if np.any(before):
            out = np.array(tt[before])
            out.flags.writeable = False
            raise TimelineBackwardError(
                f"{self.name}: t={_fmt(tt[before])} is before its coverage [{lo!r}, {hi!r}] "
                f"(by {lo - float(np.min(tt[before])):.6g} s)",
                timeline=self.name, coverage=(float(lo), float(hi)), times=out,
            )
        out = np.array(tt[after])
        out.flags.writeable = False
        raise TimelineForwardError(
            f"{self.name}: t={_fmt(tt[after])} is after its coverage [{lo!r}, {hi!r}] "
            f"(by {float(np.max(tt[after])) - hi:.6g} s)",
            timeline=self.name, coverage=(float(lo), float(hi)), times=out,
        )

    def __repr__(self) -> str:
        lo, hi = self.coverage
        return f"{type(self).__name__}({self.name!r}, {self.relation_type.__name__}, [{lo}, {hi}])"


_FALSE: BoolArray = np.zeros((), dtype=bool)
_FALSE.flags.writeable = False


class WindowedTimeline(Timeline):
    """A timeline whose content covers a fixed window ``[start, end]`` (default: all time)."""

    _span: tuple[float, float]

    def _set_window(self, start: float, end: float) -> None:
        s, e = float(start), float(end)
        if np.isnan(s) or np.isnan(e) or not s <= e:
            raise ValueError(f"{self.name}: coverage window must have start <= end; got [{s}, {e}]")
        self._span = (s, e)

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span


def _fmt(t: FloatArray) -> str:
    flat = np.ravel(t)
    if flat.size == 1:
        return repr(float(flat[0]))
    return f"{float(flat[0])!r} (and {flat.size - 1} more)"


def merge(
    cls: type[Relationship],
    shape: tuple[int, ...],
    parts: list[tuple[BoolArray, Relationship]],
) -> Relationship:
    """Scatter values computed on disjoint masks into one value of batch ``shape``."""
    params = np.zeros(shape + cls.param_shape)
    any_cov = any(v._cov is not None for _, v in parts)
    all_rate = all(v._has_rate for _, v in parts)
    cov = np.zeros(shape + (cls.dof, cls.dof)) if any_cov else None
    rate = np.zeros(shape + (cls.dof,)) if all_rate else None
    known = True
    for mask, v in parts:
        params[mask] = v._params
        if cov is not None and v._cov is not None:
            cov[mask] = v._cov
        if rate is not None and v._rate is not None:
            rate[mask] = v._rate
        known = known and v._known
    return cls._new(params, cov, known, rate)
