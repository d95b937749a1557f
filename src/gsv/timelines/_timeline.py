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
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    InvalidTimeError,
    TimelineBackwardError,
    TimelineForwardError,
    TimelineRangeError,
)
from ..relations import Relationship
from ._buffer import SampleBuffer
from ._protocol import BoolArray, LinearParts

Extrapolation = Literal["raise", "hold"]


def is_relationship_type(x: Any) -> bool:
    return isinstance(x, type) and issubclass(x, Relationship)


_KIND = "a time must be a number of seconds (float) or an array of them"


def as_times(t: Any, what: str) -> FloatArray:
    """Validate query or sample times: float64 seconds, finite; a new read-only array.

    Refused with :class:`~gsv.errors.ArgumentTypeError`: bools (``t=True`` is not 1 s),
    ``numpy.datetime64`` / ``timedelta64`` (no epoch or scale; convert with :mod:`gsv.time`),
    complex numbers, ``None`` and arrays of other objects. A string raises
    :class:`~gsv.errors.InvalidTimeError` (convert ISO-8601 with ``gsv.time.from_iso``). A
    zero-length array is a valid batch of no times.
    """
    if type(t) is np.float64:  # a time read from an array: as a Python float (same value)
        t = float(t)
    if type(t) is float and t - t == 0.0:  # the hot path: one finite Python float
        one = np.array(t)
        one.setflags(write=False)
        return one
    if isinstance(t, str | bytes):
        raise InvalidTimeError(
            f"{what}: {_KIND}; got a string (convert ISO-8601 with gsv.time.from_iso)"
        )
    if isinstance(t, float | int) and not isinstance(t, bool):  # the common scalar case
        try:
            out = np.array(t, dtype=np.float64)
        except OverflowError:
            raise InvalidTimeError(f"{what}: times must be finite; got {t!r:.40}") from None
    else:
        src = t if isinstance(t, np.ndarray | np.generic) else None
        if src is None:
            try:
                src = np.asarray(t)
            except (TypeError, ValueError):
                raise ArgumentTypeError(f"{what}: {_KIND}; got {type(t).__name__}") from None
        kind = src.dtype.kind
        if kind == "b":
            raise ArgumentTypeError(
                f"{what}: {_KIND}; got a bool (True is not a time; pass seconds as a float)"
            )
        if kind in "mM":
            raise ArgumentTypeError(
                f"{what}: {_KIND}; got numpy {src.dtype} (a datetime has no clock or epoch "
                "here: convert it to seconds on the graph's clock, e.g. with "
                "gsv.time.from_iso or gsv.time.from_astropy)"
            )
        if kind not in "iuf":
            if kind == "c":
                got = "a complex number"
            elif kind in "OSUV":
                got = f"{type(t).__name__} of {src.dtype} (not numbers)"
            else:
                got = f"{type(t).__name__} of dtype {src.dtype}"
            raise ArgumentTypeError(f"{what}: {_KIND}; got {got}")
        out = np.array(src, dtype=np.float64)
    if out.ndim == 0:
        if not np.isfinite(float(out)):
            raise InvalidTimeError(f"{what}: times must be finite; got {float(out)!r}")
    elif not np.isfinite(out).all():
        raise InvalidTimeError(f"{what}: times must be finite; got NaN or inf")
    out.setflags(write=False)
    return out


def check_extrapolation(extrapolation: Any, name: str) -> Extrapolation:
    if not isinstance(extrapolation, str) or extrapolation not in ("raise", "hold"):
        raise InvalidArgumentError(
            f"{name}: extrapolation must be 'raise' or 'hold'; got {extrapolation!r}"
        )
    return "raise" if extrapolation == "raise" else "hold"


def check_name(name: Any, what: str) -> str:
    if not isinstance(name, str):
        raise ArgumentTypeError(f"{what}: name must be a string; got {type(name).__name__}")
    return name


def frozen(a: FloatArray) -> FloatArray:
    """A read-only copy of ``a`` (arrays taken from callers are copied at the boundary)."""
    out = np.array(a, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def as_time(t: Any, what: str) -> float:
    """One time (an epoch, a start): as :func:`as_times`, and a single number."""
    arr = as_times(t, what)
    if arr.shape != ():
        raise InvalidTimeError(f"{what}: expected one time (a number of seconds), got an array "
                               f"of shape {arr.shape}")
    return float(arr)


def check_number(x: Any, what: str) -> float:
    """A finite real number (numpy numbers welcome, bools refused)."""
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer | np.floating):
        raise ArgumentTypeError(f"{what} must be a real number; got {type(x).__name__} {x!r}")
    try:
        f = float(x)
    except OverflowError:
        f = float("inf")
    if not np.isfinite(f):
        raise InvalidArgumentError(f"{what} must be finite; got {f!r}")
    return f


def empty_value(cls: type[Relationship], shape: tuple[int, ...]) -> Relationship:
    """The answer to a query at no times: a value of batch shape ``shape`` (size 0)."""
    return cls.core.new(
        np.zeros(shape + cls.param_shape), np.zeros(shape + (cls.dof, cls.dof)), True,
        np.zeros(shape + (cls.dof,)),
    )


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
        self.relation_type = relation_type
        self.name = check_name(name, "timeline")
        self.extrapolation = check_extrapolation(extrapolation, name)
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

    # ------------------------------------------------------------------ internal protocol
    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        """Value and predicted mask at validated times, applying the extrapolation policy
        (:class:`~gsv.timelines._protocol.TimeSource`)."""
        if tt.size == 0:
            return empty_value(self.relation_type, tt.shape), np.zeros(tt.shape, dtype=bool)
        return self._policy(tt, self.coverage, self._inside)

    def _linear_parts(self, tt: FloatArray) -> LinearParts | None:
        """What a linear interpolation at one time needs, for a derivation to interpolate many
        edges in one call (:class:`~gsv.timelines._protocol.TimeSource`); None: not
        interpolated linearly between samples (only sampled timelines are)."""
        return None

    def _version_holder(self) -> Any:
        """:class:`~gsv.timelines._protocol.TimeSource`: None (its ``version`` is computed)."""
        return None

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: ``(C,)`` when every answer has exactly
        the covariance ``C``; None when it may vary (or is not known not to)."""
        return None

    def _samples(self) -> tuple[SampleBuffer, str] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: None (not a sampled history)."""
        return None

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: None (no kernel description)."""
        return None

    def _policy(
        self,
        tt: FloatArray,
        span: tuple[float, float],
        inside: Callable[[FloatArray], Relationship],
    ) -> tuple[Relationship, BoolArray]:
        """Answer ``tt`` from ``inside`` over ``span``, applying the extrapolation policy."""
        lo, hi = span
        if tt.ndim == 0 and lo <= float(tt) <= hi:  # the common scalar case, without reductions
            return inside(tt), _FALSE
        before = tt < lo
        after = tt > hi
        none = np.zeros(tt.shape, dtype=bool)
        if not (np.any(before) or np.any(after)):
            return inside(tt), none
        if self.extrapolation == "raise":
            raise range_error(self.name, tt, span)
        clipped = np.clip(tt, lo, hi)
        value = inside(clipped)
        if value._rate is not None:
            rate = np.array(value._rate)
            rate[before | after] = 0.0
            value = type(value).core.new(value._params, value._cov, value._known, rate)
        return value, none

    def __repr__(self) -> str:
        lo, hi = self.coverage
        return f"{type(self).__name__}({self.name!r}, {self.relation_type.__name__}, [{lo}, {hi}])"


_FALSE: BoolArray = np.zeros((), dtype=bool)
_FALSE.flags.writeable = False


class WindowedTimeline(Timeline):
    """A timeline whose content covers a fixed window ``[start, end]`` (default: all time)."""

    _span: tuple[float, float]

    def _set_window(self, start: float, end: float) -> None:
        s = _bound(start, f"{self.name}: start")
        e = _bound(end, f"{self.name}: end")
        if not s <= e:
            raise InvalidArgumentError(
                f"{self.name}: coverage window must have start <= end; got [{s}, {e}]"
            )
        self._span = (s, e)

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span


def _bound(x: Any, what: str) -> float:
    """A window bound: a real number, possibly infinite (not NaN, not a bool)."""
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer | np.floating):
        raise ArgumentTypeError(f"{what} must be a number of seconds; got {type(x).__name__}")
    f = float(x)
    if np.isnan(f):
        raise InvalidArgumentError(f"{what} must be a number of seconds; got NaN")
    return f


def range_error(
    name: str,
    tt: FloatArray | None = None,
    coverage: tuple[float, float] | None = None,
    *,
    gap: str | None = None,
) -> TimelineRangeError:
    """The one builder of coverage errors: the error for query times ``tt`` of timeline
    ``name`` that fall outside ``coverage`` (the caller raises it).

    - ``coverage`` None: nothing to answer from yet, :class:`~gsv.errors.TimelineForwardError`
      ("has no samples yet");
    - ``gap`` (a description of the gap): :class:`~gsv.errors.TimelineRangeError`, times in a
      gap inside the coverage;
    - else :class:`~gsv.errors.TimelineBackwardError` for times before the coverage (checked
      first), :class:`~gsv.errors.TimelineForwardError` for times after it, saying by how far.

    The error carries ``timeline=name``, ``coverage`` and ``times`` (the offending times,
    read-only)."""
    if coverage is None:
        at = "" if tt is None or tt.size == 0 else f"; cannot answer t={_fmt(tt)}"
        return TimelineForwardError(f"{name} has no samples yet{at}", timeline=name,
                                    times=None if tt is None else _readonly(tt))
    assert tt is not None
    lo, hi = float(coverage[0]), float(coverage[1])
    where = f"[{lo!r}, {hi!r}]"
    if gap is not None:
        return TimelineRangeError(f"{name}: t={_fmt(tt)} falls in a gap {gap}", timeline=name,
                                  coverage=(lo, hi), times=_readonly(tt))
    before = tt < lo
    if np.any(before):
        out = _readonly(tt[before])
        return TimelineBackwardError(
            f"{name}: t={_fmt(out)} is before its coverage {where} "
            f"(by {lo - float(np.min(out)):.6g} s)",
            timeline=name, coverage=(lo, hi), times=out,
        )
    out = _readonly(tt[tt > hi])
    return TimelineForwardError(
        f"{name}: t={_fmt(out)} is after its coverage {where} "
        f"(by {float(np.max(out, initial=hi)) - hi:.6g} s)",
        timeline=name, coverage=(lo, hi), times=out,
    )


def _readonly(t: FloatArray) -> FloatArray:
    out = np.array(t)
    out.flags.writeable = False
    return out


def spread(a: FloatArray, shape: tuple[int, ...]) -> FloatArray:
    """One sample's array ``a`` repeated for every time of batch ``shape`` (a new array)."""
    out: FloatArray = np.array(np.broadcast_to(a, shape + a.shape))
    return out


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
    return cls.core.new(params, cov, known, rate)
