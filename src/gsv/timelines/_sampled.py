"""Sampled timelines: a value history of estimates ``(t, value)``.

A :class:`SampledTimeline` is a small class composing two parts:

- its :class:`~gsv.timelines._buffer.SampleBuffer` stores the samples: growable arrays
  (capacity doubling: amortized O(1) append, also under a ``window``), sequence numbers for
  replication, and one immutable snapshot per change for lock-free readers;
- its :class:`~gsv.timelines._lookup.SampleLookup` answers times inside the samples: a binary
  search (O(log n)) vectorized over all query times at once, and the interpolation.

The timeline itself validates what comes in (samples, options) and applies the policies at the
edges of the history (extrapolation, prediction).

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

Concurrency: one writer, any number of readers (see :mod:`gsv.timelines._buffer`): a query takes
the buffer's snapshot once and answers from it alone.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from .._arrays import FloatArray, IntArray
from ..errors import (
    InvalidArgumentError,
    InvalidRelationshipError,
    InvalidTimeError,
    TimelineRangeError,
    WriteAccessError,
)
from ..relations import Relationship
from ._buffer import SampleBuffer, one_sample
from ._lookup import SampleLookup
from ._protocol import BoolArray, LinearParts
from ._timeline import (
    Extrapolation,
    Timeline,
    as_times,
    check_number,
    empty_value,
    merge,
    range_error,
)

Interpolation = Literal["linear", "hold", "hermite"]
OnDuplicate = Literal["error", "replace"]

_INTERPOLATIONS = ("linear", "hold", "hermite")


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


def _check_options(
    name: str,
    relation_type: type[Relationship],
    on_duplicate: Any,
    window: Any,
    prediction: Any,
) -> float | None:
    """Validate ``on_duplicate``, ``window`` and ``prediction``; the window in seconds."""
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
    return None if window is None else float(window)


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
        covariance_interpolation: str = "linear",
    ) -> None:
        super().__init__(relation_type, name=name, extrapolation=extrapolation)
        interp = check_interpolation(interpolation, relation_type, name)
        if covariance_interpolation not in ("linear", "pose"):
            raise InvalidArgumentError(
                f"{name}: covariance_interpolation must be 'linear' (in the stored covariance, "
                "the convention) or 'pose' (the type's interpolate_covariance: a Transform's "
                "linear in its position and attitude errors); got "
                f"{covariance_interpolation!r}")
        seconds = _check_options(name, relation_type, on_duplicate, window, prediction)
        self.on_duplicate: OnDuplicate = on_duplicate
        self.prediction = prediction
        self._owner: str | None = None  # the state variable that writes it, if any
        self._buffer = SampleBuffer(relation_type, seconds)
        self._lookup = SampleLookup(relation_type, interp, covariance_interpolation)
        #: what update's hot path compares: a single value's parameter rank; Hermite or not
        self._single_ndim = len(relation_type.param_shape)
        self._hermite = interp == "hermite"

    @property
    def interpolation(self) -> Interpolation:
        """``"linear"``, ``"hold"`` or ``"hermite"`` (fixed at construction)."""
        out: Interpolation = self._lookup.interpolation  # type: ignore[assignment]
        return out

    @property
    def window(self) -> float | None:
        """Seconds of history kept (None: all of it)."""
        return self._buffer.window

    @property
    def version(self) -> int:
        return self._buffer.version

    @property
    def sequence(self) -> int:
        """How many samples were recorded (or replaced) so far: the replication counter."""
        return self._buffer.sequence

    # ------------------------------------------------------------------ ownership
    def _adopt(self, owner: str) -> None:
        """Make ``owner`` (a state variable) the only way in: public writes are then refused
        (:class:`~gsv.timelines._protocol.SampleSink`)."""
        if self._owner is not None:
            raise WriteAccessError(
                f"{owner}: its timeline already belongs to {self._owner}; a sampled timeline "
                "is written by exactly one state variable"
            )
        self._owner = owner

    def _refuse_if_owned(self) -> None:
        if self._owner is not None:
            raise WriteAccessError(
                f"{self.name} belongs to {self._owner}; write through its update() (or the "
                "Writer its claim_writer returned), not through the timeline"
            )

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
        """:class:`~gsv.timelines._protocol.SampleSink`: ``update_many``."""
        tt = as_times(times, f"{self.name}.update_many")
        self._check_values(values, f"{self.name}.update_many", tt.shape)
        if not len(tt):
            return
        if self.on_duplicate == "replace":  # as one update per sample, in batch order
            self._buffer.merge(tt, values._params, values._cov, values._rate)
            return
        last = self._buffer.last_time
        if (tt[1:] <= tt[:-1]).any() or tt[0] <= last:
            after = f" and come after the latest sample t={last!r}" if len(self._buffer) else ""
            raise InvalidTimeError(
                f"{self.name}.update_many: times must increase strictly{after} (or create the "
                "state variable with on_duplicate='replace')"
            )
        self._buffer.extend(tt, values._params, values._cov, values._rate)

    def _append(self, t: Any, value: Relationship) -> None:
        """:class:`~gsv.timelines._protocol.SampleSink`: ``update``."""
        if type(t) is np.float64:  # a time read from an array: as a Python float (same value)
            t = float(t)
        if type(t) is float and math.isfinite(t):  # the hot path
            tf = t
        else:
            tt = as_times(t, f"{self.name}.update")
            if tt.ndim != 0:
                raise InvalidTimeError(f"{self.name}.update takes one time; got shape {tt.shape}")
            tf = float(tt)
        if not (type(value) is self.relation_type and value._known
                and value._params.ndim == self._single_ndim
                and (value._has_rate or not self._hermite)):  # else the checks say what is wrong
            self._check_values(value, f"{self.name}.update", None)
        buf = self._buffer
        if buf.append(tf, value._params, value._cov, value._rate):
            return
        if self.on_duplicate == "error":
            raise InvalidTimeError(
                f"{self.name}: sample at t={tf!r} is not after the latest sample "
                f"t={buf.last_time!r}; samples must be added in strictly increasing time (or "
                "create the state variable with on_duplicate='replace')"
            )
        buf.merge(np.array([tf]), *one_sample(value._params, value._cov, value._rate))

    def _merge(
        self, tt: FloatArray, params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
    ) -> None:
        """:class:`~gsv.timelines._protocol.SampleSink`: validated samples in any order."""
        self._buffer.merge(tt, params, cov, rate)

    def _check_values(self, values: Any, what: str, shape: tuple[int, ...] | None) -> None:
        """``values`` must be of this timeline's type, one value (``shape`` None) or a batch
        of ``shape`` (N,), known, and carry rates under Hermite interpolation."""
        rt = self.relation_type
        if type(values) is not rt:
            raise InvalidRelationshipError(
                f"{self.name} holds {rt.__name__} values; got {type(values).__name__}"
            )
        if shape is None:
            if not values.single:
                raise InvalidRelationshipError(
                    f"{what} takes a single value; got batch shape {values.shape}"
                )
        elif len(shape) != 1 or values.shape != shape:
            raise InvalidRelationshipError(
                f"{what}: expected N times and a batch of N values; got times of shape "
                f"{shape} and values of batch shape {values.shape}"
            )
        if not values.is_known:
            raise InvalidRelationshipError(f"{what}: estimates must be known")
        if self._lookup.interpolation == "hermite" and not values._has_rate:
            raise InvalidRelationshipError(
                f"{self.name} interpolates with cubic Hermite, which needs each sample's rate; "
                "give the value a rate (e.g. Transform.from_components(..., velocity=..., "
                "angular_velocity=...))"
            )

    def replication_batch(
        self, since: int, *, allow_lost: bool = False
    ) -> tuple[int, int, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """Samples changed after sequence number ``since``, in sequence order:
        ``(since, through, times, params, covariances, rates)`` (read-only copies).

        Raises :class:`~gsv.errors.InvalidArgumentError` when the window already dropped
        samples recorded after ``since`` (the batch would hide a gap), unless ``allow_lost``."""
        return self._replicate(since, allow_lost)[:6]

    def _replicate(
        self, since: int, allow_lost: bool
    ) -> tuple[int, int, FloatArray, FloatArray, FloatArray | None, FloatArray | None, IntArray]:
        """:class:`~gsv.timelines._protocol.SampleSink`: ``replication_batch`` with each
        sample's sequence number last."""
        return self._buffer.replication_batch(since, allow_lost=allow_lost, name=self.name)

    def _take_policy(self, spec: SampledTimeline) -> None:
        """:class:`~gsv.timelines._protocol.SampleSink`: ``spec``'s interpolation, window and
        extrapolation from now on (the caller restores the samples under them)."""
        self._lookup = SampleLookup(self.relation_type, spec.interpolation,
                                    self._lookup.covariance)
        self._hermite = spec.interpolation == "hermite"
        self.extrapolation = spec.extrapolation
        self._buffer.window = spec.window

    def _restore(
        self, seqs: IntArray, tt: FloatArray, params: FloatArray, cov: FloatArray | None,
        rate: FloatArray | None, counter: int
    ) -> None:
        """:class:`~gsv.timelines._protocol.SampleSink`: the whole history replaced by
        validated samples recorded earlier, keeping their sequence numbers."""
        self._buffer.restore(seqs, tt, params, cov, rate, counter)

    # ------------------------------------------------------------------ reading
    def __len__(self) -> int:
        return len(self._buffer)

    @property
    def times(self) -> FloatArray:
        """Sample times (a read-only copy)."""
        return self._buffer.times()

    @property
    def coverage(self) -> tuple[float, float]:
        span = self._buffer.snapshot.span
        if span is None:
            raise range_error(self.name)
        return span

    @property
    def latest_time(self) -> float:
        """Time of the last sample (raises when there is none)."""
        return self.coverage[1]

    def latest(self) -> Relationship:
        """The last sample, without searching the history."""
        last = self._buffer.latest()
        if last is None:
            raise range_error(self.name)
        return self.relation_type.core.new(last[0], last[1], True, last[2])

    def covers(self, t: Any) -> BoolArray:
        tt = as_times(t, f"{self.name}.covers")
        span = self._buffer.snapshot.span
        if span is None:
            return np.zeros(tt.shape, dtype=bool)
        lo, hi = span
        if self.prediction is None:
            if self.extrapolation == "hold":
                return np.ones(tt.shape, dtype=bool)
            inside: BoolArray = (tt >= lo) & (tt <= hi)
            return inside
        out: BoolArray = ((tt >= lo) & (tt <= hi)) | ((tt > hi) & self.prediction.covers(tt))
        if self.extrapolation == "hold":
            out = out | (tt < lo)
        return out

    # ------------------------------------------------------------------ internal protocol
    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        """:class:`~gsv.timelines._protocol.TimeSource`: history, policy and prediction."""
        snap = self._buffer.snapshot  # one snapshot for the whole query
        if tt.size == 0:
            return empty_value(self.relation_type, tt.shape), np.zeros(tt.shape, dtype=bool)
        span = snap.span
        if span is None:
            raise range_error(self.name, tt)

        def inside(x: FloatArray) -> Relationship:
            return self._lookup.interpolate(snap, x)

        if self.prediction is None:
            return self._policy(tt, span, inside)
        ahead = tt > span[1]
        if not np.any(ahead):
            return self._policy(tt, span, inside)
        self._check_prediction_covers(tt[ahead], span)
        if tt.ndim == 0:
            pv, _ = self.prediction._query(tt)
            return pv, np.ones((), dtype=bool)
        pred_value, _ = self.prediction._query(tt[ahead])
        rest = ~ahead
        parts: list[tuple[BoolArray, Relationship]] = [(ahead, pred_value)]
        if np.any(rest):
            parts.append((rest, self._policy(tt[rest], span, inside)[0]))
        return merge(self.relation_type, tt.shape, parts), ahead

    def _check_prediction_covers(self, ahead: FloatArray, span: tuple[float, float]) -> None:
        """Times after the last sample that the prediction does not cover: the range error of
        this state variable (a gap before the prediction starts, or past its end), not the
        prediction's own "before its coverage"."""
        assert self.prediction is not None
        covered = self.prediction.covers(ahead)
        if covered.all():
            return
        bad = ahead[~covered]
        try:
            plo, phi = self.prediction.coverage
        except TimelineRangeError:  # a prediction with no data yet
            raise range_error(self.name, bad, span) from None
        early = bad < plo
        if early.any():
            raise range_error(
                self.name, bad[early], (span[0], float(phi)),
                gap=f"between its last sample (t={span[1]!r}) and its prediction "
                f"{self.prediction.name!r} (from t={float(plo)!r})")
        raise range_error(self.name, bad, (span[0], float(phi)))

    def _inside(self, tt: FloatArray) -> Relationship:
        return self._lookup.interpolate(self._buffer.snapshot, tt)

    def _linear_parts(self, tt: FloatArray) -> LinearParts | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: one time's linear interpolation, so
        that a derivation can interpolate several edges in one vectorized call."""
        return self._lookup.linear_parts(self._buffer.snapshot, tt)


    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: ``(C,)`` when it answers every time
        it covers with exactly the covariance ``C`` (its samples' covariances are all equal, no
        prediction), None otherwise."""
        if self.prediction is not None:
            return None
        return self._buffer.uniform_covariance()

    def _version_holder(self) -> Any:
        """:class:`~gsv.timelines._protocol.TimeSource`: its sample buffer (``version`` is a
        plain attribute there)."""
        return self._buffer

    def _samples(self) -> tuple[SampleBuffer, str] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: the live buffer and the
        interpolation (inside its samples, ``_query`` interpolates them whatever the policy
        and prediction outside)."""
        if self._lookup.covariance != "linear":  # "linear, pose": the kernel's code for it
            return self._buffer, f"{self._lookup.interpolation}, {self._lookup.covariance}"
        return self._buffer, self._lookup.interpolation
