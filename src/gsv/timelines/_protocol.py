"""The internal protocol of the timelines layer: between layers, not for users.

Users call the public API (``at``, ``predicted``, ``covers``, ``update``, ``receive``...), which
validates every argument. Code inside gsv calls a few unchecked fast paths instead. These are
the only underscore members one class calls on another (from the layers above, or between the
classes of this package), and each is declared here, so that the type checker holds every
caller and every implementer to one signature:

- :class:`TimeSource`: what the graph, search and derive layers (and the timelines that contain
  other timelines: piecewise, prediction, derived state variables) call on a time-varying edge
  source. Every :class:`~gsv.timelines.Timeline` and every
  :class:`~gsv.timelines.StateVariable` (basis, proxy, derived) is one.
- :class:`SampleSink`: what a state variable calls on the sampled timeline it owns to write it.
- :class:`WriteGate`: what a :class:`~gsv.timelines.Writer` calls on its state variable.

Nothing else with a leading underscore crosses a class boundary in this package, except the
relationship values' own internals (``_params``, ``_cov``, ``_rate``, ``_known``, ``_new``,
``_has_rate``), which belong to the relations layer's protocol.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .._arrays import FloatArray, IntArray
from ..relations import Relationship
from ._buffer import SampleBuffer

BoolArray = NDArray[np.bool_]

#: One time's linear interpolation, ready for ``Relationship.core.interpolate_many`` (several edges
#: in one vectorized call): ``(a, b, data, s, dt, covariance)`` — the interval's end parameters
#: ``a`` and ``b``, its interpolation data (``Relationship.core.interval_data``, or None), the
#: fraction ``s`` of the interval and its length ``dt`` (0-d arrays), and the interpolated
#: covariance (None without one). The first five are ``interpolate_interval``'s arguments.
LinearParts = tuple[FloatArray, FloatArray, FloatArray | None, FloatArray, FloatArray,
                    FloatArray | None]


#: An analytic timeline's description for a compiled kernel: ``(kind, fields)`` with kind
#: ``"chebyshev"`` (fields ``coefficients``, ``velocity_coefficients`` (or None), ``init``,
#: ``intlen``, ``scale``, ``rotation``), ``"polynomial"`` (``coefficients``, ``epoch``,
#: ``rotation``) or ``"spin"`` (``rotation_at_epoch``, ``angular_velocity``, ``epoch``,
#: ``translation``); every kind also has ``start``, ``end`` (the coverage) and ``cov`` (the one
#: (6, 6) covariance of every answer, or None). Arrays are the timeline's own (read-only).
AnalyticSpec = tuple[str, dict[str, Any]]


class TimeSource(Protocol):
    """A relationship as a function of time, as the layers above use it (see the module
    docstring). ``name``, ``relation_type``, ``version``, ``coverage`` and ``covers`` are the
    public members of the same name; the underscore members are the fast paths."""

    @property
    def name(self) -> str: ...

    @property
    def relation_type(self) -> type[Relationship]: ...

    @property
    def version(self) -> int:
        """Changes with every change of what the source answers (cache key)."""
        ...

    @property
    def coverage(self) -> tuple[float, float]: ...

    def covers(self, t: Any) -> BoolArray: ...

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        """Value (batch shape ``tt.shape``) and predicted mask at times already validated by
        :func:`~gsv.timelines.as_times` (float64, finite; not checked again), applying the
        source's extrapolation policy: the unchecked ``at`` and ``predicted`` in one call."""
        ...

    def _linear_parts(self, tt: FloatArray) -> LinearParts | None:
        """For one validated time (0-d) inside a linearly interpolated sampled history: the
        interpolation's :data:`LinearParts`; None for every other source or time (then use
        ``_query``)."""
        ...

    def _version_holder(self) -> Any:
        """An object whose plain ``version`` attribute is always this source's ``version``
        (read without a call, e.g. by ``operator.attrgetter``), or None."""
        ...

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        """``(C,)`` when the source answers every time it covers with exactly the covariance
        ``C`` (None inside: exact), so that checks of a joint covariance hold across times;
        None when it may vary."""
        ...

    def _samples(self) -> tuple[SampleBuffer, str] | None:
        """For a sampled history: its live :class:`~gsv.timelines._buffer.SampleBuffer` (read
        its ``snapshot`` once per query) and its interpolation, so that a compiled kernel can
        read the samples in place and answer inside them as ``_query`` would; None for every
        other source."""
        ...


    def _analytic(self) -> AnalyticSpec | None:
        """For an analytic ``Transform`` timeline a compiled kernel can evaluate exactly as
        ``_query`` does inside the coverage (Chebyshev records, a polynomial translation, a
        constant-rate rotation): its kind and fields (:data:`AnalyticSpec`); None for every
        other source."""
        ...


class SampleSink(Protocol):
    """What a state variable calls on the sampled timeline it owns (its only way in once
    adopted: the timeline's public ``append``/``extend`` then refuse)."""

    @property
    def interpolation(self) -> str: ...

    def _adopt(self, owner: str) -> None:
        """Make ``owner`` the only writer; refused (WriteAccessError) if another state
        variable already owns the timeline."""
        ...

    def _append(self, t: Any, value: Relationship) -> None:
        """``update(t, value)``: one sample, validated here, then recorded."""
        ...

    def _extend(self, times: Any, values: Relationship) -> None:
        """``update_many(times, values)``: a batch, validated as a whole, then recorded."""
        ...

    def _merge(
        self, tt: FloatArray, params: FloatArray, cov: FloatArray | None, rate: FloatArray | None
    ) -> None:
        """Record already validated samples in any time order, a later one replacing an
        earlier one at the same time (a proxy applying a replication batch)."""
        ...

    def _replicate(
        self, since: int, allow_lost: bool
    ) -> tuple[int, int, FloatArray, FloatArray, FloatArray | None, FloatArray | None, IntArray]:
        """``replication_batch(since)`` with each sample's sequence number last."""
        ...

    def _restore(
        self, seqs: IntArray, tt: FloatArray, params: FloatArray, cov: FloatArray | None,
        rate: FloatArray | None, counter: int
    ) -> None:
        """Replace the whole history by validated samples recorded earlier (sequence order),
        keeping their sequence numbers; the counter continues from ``counter``."""
        ...

    def _take_policy(self, spec: Any) -> None:
        """Interpolate, keep and extrapolate from now on as the sampled timeline ``spec`` does
        (a proxy following its basis's published spec; its samples are restored after)."""
        ...


class WriteGate(Protocol):
    """What a :class:`~gsv.timelines.Writer` calls on its state variable: the one writer check
    (shared with the state variable's own ``update``/``update_many``)."""

    def _write(self, writer: object = None, token: int = 0) -> SampleSink:
        """The timeline to write, after the writer check: without a ``writer``, only while no
        estimator has claimed the state variable; with one, only for the claimed handle and
        the token issued to it. Raises WriteAccessError otherwise."""
        ...
