"""State variables: the MDS element that holds one state's value history.

Three roles, as in the Mission Data System:

- **basis** (:class:`StateVariable`): estimated here. Exactly one writer, its estimator, may
  update it. Until a writer claims it, ``update`` is open (convenient for scripts and tests);
  ``claim_writer(estimator)`` returns the one :class:`Writer` handle, and from then on every other
  write is refused with :class:`~gsv.errors.WriteAccessError`.
- **proxy** (:class:`ProxyStateVariable`): a read-only copy of a basis state variable estimated in
  another deployment. Updates arrive only through the replication API: the basis side's
  ``replication_records(since)`` produces numbered records, the proxy's ``receive(records)``
  applies them in order (a transport carries them in between).
- **derived** (:class:`DerivedStateVariable`): computed by a function of other state variables
  at the query time (a centre-of-mass offset from a dry-mass parameter and a propellant state).
  Cycles among derived state variables are rejected.

Every state variable has a ``version`` that increases on every change of what it answers.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from ..errors import InvalidRelationshipError, InvalidTimeError, TopologyError, WriteAccessError
from ..relations import Relationship
from ._sampled import Interpolation, OnDuplicate, SampledTimeline
from ._timeline import (
    BoolArray,
    Extrapolation,
    FloatArray,
    Timeline,
    as_times,
    is_relationship_type,
)

R = TypeVar("R", bound=Relationship)

Role = Literal["basis", "proxy", "derived"]

_tokens = itertools.count(1)


@dataclass(frozen=True)
class SampleRecord:
    """One replicated estimate: sequence number, time, parameters, covariance and rate."""

    seq: int
    t: float
    params: FloatArray
    covariance: FloatArray | None
    derivative: FloatArray | None


class StateVariable(Generic[R]):
    """A named relationship state with a value history (role: basis).

    ``StateVariable(name, relation_type)`` holds sampled estimates (a
    :class:`~gsv.timelines.SampledTimeline` built from the keyword options); pass ``timeline=``
    to hold an analytic or piecewise timeline instead. ``update(t, value)`` records an estimate;
    ``at(t)`` answers for one time or an array of times.
    """

    role: Role = "basis"

    def __init__(
        self,
        name: str,
        relation_type: type[R],
        *,
        timeline: Timeline | None = None,
        interpolation: Interpolation = "linear",
        on_duplicate: OnDuplicate = "error",
        window: float | None = None,
        extrapolation: Extrapolation = "raise",
        prediction: Timeline | None = None,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise TopologyError(f"a state variable name must be a non-empty string; got {name!r}")
        if not is_relationship_type(relation_type):
            raise InvalidRelationshipError(
                f"StateVariable {name!r}: relation_type must be a Relationship subclass such as "
                f"gsv.Transform; got {relation_type!r}"
            )
        self.name = name
        self.relation_type = relation_type
        if timeline is None:
            timeline = SampledTimeline(
                relation_type,
                name=f"StateVariable {name!r}",
                interpolation=interpolation,
                on_duplicate=on_duplicate,
                window=window,
                extrapolation=extrapolation,
                prediction=prediction,
            )
        elif not isinstance(timeline, Timeline):
            raise InvalidRelationshipError(
                f"StateVariable {name!r}: timeline must be a gsv timeline; got "
                f"{type(timeline).__name__}"
            )
        elif timeline.relation_type is not relation_type:
            raise InvalidRelationshipError(
                f"StateVariable {name!r} holds {relation_type.__name__}; its timeline holds "
                f"{timeline.relation_type.__name__}"
            )
        else:
            timeline.name = f"StateVariable {name!r}"
        self.timeline = timeline
        self._writer: Writer[R] | None = None
        self._seq = 0
        self._log: list[SampleRecord] = []

    # ------------------------------------------------------------------ writing
    def claim_writer(self, estimator: str) -> Writer[R]:
        """Make ``estimator`` the only writer; returns its handle. A second claim is refused."""
        if self._writer is not None:
            raise WriteAccessError(
                f"StateVariable {self.name!r} already has a writer, estimator "
                f"{self._writer.estimator!r}; a state is estimated by exactly one estimator"
            )
        w: Writer[R] = Writer(self, estimator, next(_tokens))
        self._writer = w
        return w

    @property
    def writer(self) -> str | None:
        """The estimator that owns this state variable, if one claimed it."""
        return None if self._writer is None else self._writer.estimator

    def update(self, t: float, value: R) -> None:
        """Record the estimate ``value`` at time ``t`` (open until a writer claims the variable)."""
        if self._writer is not None:
            raise WriteAccessError(
                f"StateVariable {self.name!r} is written only by estimator "
                f"{self._writer.estimator!r}; use its Writer handle (claim_writer returned it)"
            )
        self._append(t, value)

    def _append(self, t: float, value: R) -> None:
        tl = self.timeline
        if not isinstance(tl, SampledTimeline):
            raise WriteAccessError(
                f"StateVariable {self.name!r} holds an analytic {type(tl).__name__}; it takes "
                "no samples"
            )
        tl.append(t, value)
        self._seq += 1
        self._log.append(
            SampleRecord(
                self._seq,
                float(t),
                np.array(value._params),
                None if value._cov is None else np.array(value._cov),
                None if value._rate is None else np.array(value._rate),
            )
        )

    def replication_records(self, since: int = 0) -> list[SampleRecord]:
        """The updates after sequence number ``since``, for a proxy elsewhere to ``receive``."""
        if since < 0 or since > self._seq:
            raise ValueError(f"since must be in [0, {self._seq}]; got {since}")
        return self._log[since:]

    # ------------------------------------------------------------------ reading
    @property
    def version(self) -> int:
        return self.timeline.version

    @property
    def is_constant(self) -> bool:
        return False

    def __len__(self) -> int:
        tl = self.timeline
        return len(tl) if isinstance(tl, SampledTimeline) else 0

    @property
    def times(self) -> FloatArray:
        tl = self.timeline
        if not isinstance(tl, SampledTimeline):
            raise TypeError(f"StateVariable {self.name!r} holds no samples")
        return tl.times

    @property
    def coverage(self) -> tuple[float, float]:
        return self.timeline.coverage

    def latest_time(self) -> float:
        """Time of the latest estimate (the end of coverage for analytic timelines)."""
        return self.timeline.coverage[1]

    def latest(self) -> R:
        """The latest estimate ("now"), without a search of the history."""
        tl = self.timeline
        if isinstance(tl, SampledTimeline):
            v: R = tl.latest()  # type: ignore[assignment]
            return v
        return self.at(tl.coverage[1])

    def at(self, t: Any) -> R:
        """The value at ``t`` (float, or array of times: batch shape ``t.shape``)."""
        v: R = self.timeline.at(t)  # type: ignore[assignment]
        return v

    def predicted(self, t: Any) -> BoolArray:
        """True where ``at(t)`` comes from the prediction rather than from estimates."""
        return self.timeline.predicted(t)

    def covers(self, t: Any) -> BoolArray:
        return self.timeline.covers(t)

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        return self.timeline._query(tt)

    def __repr__(self) -> str:
        tl = self.timeline
        if isinstance(tl, SampledTimeline):
            span = ""
            if len(tl):
                lo, hi = tl.coverage
                span = f", t=[{lo!r}, {hi!r}]"
            content = f"{len(tl)} samples{span}"
        else:
            content = type(tl).__name__
        return (
            f"{type(self).__name__}({self.name!r}, {self.relation_type.__name__}, {content})"
        )


class Writer(Generic[R]):
    """The one handle through which an estimator updates its basis state variable."""

    def __init__(self, sv: StateVariable[R], estimator: str, token: int) -> None:
        self.state_variable = sv
        self.estimator = estimator
        self._token = token

    def update(self, t: float, value: R) -> None:
        sv = self.state_variable
        if sv._writer is not self:
            raise WriteAccessError(
                f"this writer for StateVariable {sv.name!r} was revoked"
            )  # pragma: no cover - handles are never revoked today
        sv._append(t, value)

    def __repr__(self) -> str:
        return f"Writer({self.state_variable.name!r}, estimator={self.estimator!r})"


class ProxyStateVariable(StateVariable[R]):
    """A read-only mirror of a basis state variable estimated in another deployment."""

    role: Role = "proxy"

    def __init__(
        self,
        name: str,
        relation_type: type[R],
        *,
        source: str = "remote",
        interpolation: Interpolation = "linear",
        window: float | None = None,
        extrapolation: Extrapolation = "raise",
    ) -> None:
        super().__init__(
            name,
            relation_type,
            interpolation=interpolation,
            window=window,
            extrapolation=extrapolation,
        )
        self.source = source

    def update(self, t: float, value: R) -> None:
        raise WriteAccessError(
            f"ProxyStateVariable {self.name!r} is a read-only copy of an estimate made in "
            f"{self.source!r}; updates arrive only through receive(records)"
        )

    def claim_writer(self, estimator: str) -> Writer[R]:
        raise WriteAccessError(
            f"ProxyStateVariable {self.name!r} has no local writer; its estimator runs in "
            f"{self.source!r}"
        )

    @property
    def received(self) -> int:
        """Sequence number of the last record applied."""
        return self._seq

    def receive(self, records: Iterable[SampleRecord]) -> int:
        """Apply replicated records in order; returns how many were new. Records already applied
        are skipped; a gap in the sequence is refused (nothing of the batch is applied)."""
        batch = sorted(records, key=lambda r: r.seq)
        expected = self._seq + 1
        fresh = [r for r in batch if r.seq >= expected]
        for i, r in enumerate(fresh):
            if r.seq != expected + i:
                raise InvalidTimeError(
                    f"ProxyStateVariable {self.name!r}: replication gap, expected record "
                    f"{expected + i}, got {r.seq}; ask the source for records since {self._seq}"
                )
        cls = self.relation_type
        values = []
        for r in fresh:
            v = cls.from_params(r.params, r.covariance, r.derivative)
            values.append((r.t, v))
        # validate the times as a whole before applying any
        times = np.array([t for t, _ in values])
        tl = self.timeline
        assert isinstance(tl, SampledTimeline)
        last = tl.coverage[1] if len(tl) else -np.inf
        if len(times) and (np.any(np.diff(times) <= 0) or times[0] <= last):
            raise InvalidTimeError(
                f"ProxyStateVariable {self.name!r}: replicated samples are not in increasing "
                "time order"
            )
        for t, v in values:
            super()._append(t, v)
        return len(fresh)


class DerivedStateVariable(StateVariable[R]):
    """A state computed from other state variables: ``function(t, *input_values) -> value``.

    Inputs are evaluated at the query time (one call for an array of times, so the function
    should be vectorized over a leading batch axis). The version is the sum of the inputs'
    versions plus its own, so caches keyed by it follow every input.
    """

    role: Role = "derived"

    def __init__(
        self,
        name: str,
        relation_type: type[R],
        inputs: Sequence[StateVariable[Any]],
        function: Callable[..., R],
    ) -> None:
        super().__init__(name, relation_type)
        self._inputs: tuple[StateVariable[Any], ...] = ()
        self.function = function
        self._own_version = 0
        self.set_inputs(inputs)

    @property
    def inputs(self) -> tuple[StateVariable[Any], ...]:
        return self._inputs

    def set_inputs(self, inputs: Sequence[StateVariable[Any]]) -> None:
        """Rebind the inputs; a cycle among derived state variables is refused."""
        inputs = tuple(inputs)
        for x in inputs:
            if not isinstance(x, StateVariable):
                raise InvalidRelationshipError(
                    f"DerivedStateVariable {self.name!r}: inputs must be state variables; got "
                    f"{type(x).__name__}"
                )
        path = _find_cycle(self, inputs)
        if path is not None:
            raise TopologyError(
                f"DerivedStateVariable {self.name!r}: inputs would form a cycle "
                + " → ".join(repr(p) for p in path)
            )
        self._inputs = inputs
        self._own_version += 1

    def update(self, t: float, value: R) -> None:
        raise WriteAccessError(
            f"DerivedStateVariable {self.name!r} is computed from its inputs; it takes no updates"
        )

    def claim_writer(self, estimator: str) -> Writer[R]:
        raise WriteAccessError(f"DerivedStateVariable {self.name!r} is computed; no writer")

    @property
    def version(self) -> int:
        return self._own_version + sum(x.version for x in self._inputs)

    @property
    def coverage(self) -> tuple[float, float]:
        lo, hi = -np.inf, np.inf
        for x in self._inputs:
            a, b = x.coverage
            lo, hi = max(lo, a), min(hi, b)
        return lo, hi

    def covers(self, t: Any) -> BoolArray:
        tt = as_times(t, f"{self.name}.covers")
        out = np.ones(tt.shape, dtype=bool)
        for x in self._inputs:
            out &= x.covers(tt)
        return out

    def latest(self) -> R:
        return self.at(self.coverage[1])

    def at(self, t: Any) -> R:
        return self._query(as_times(t, f"DerivedStateVariable {self.name!r}.at"))[0]  # type: ignore[return-value]

    def predicted(self, t: Any) -> BoolArray:
        return self._query(as_times(t, f"DerivedStateVariable {self.name!r}.predicted"))[1]

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        values = []
        predicted = np.zeros(tt.shape, dtype=bool)
        for x in self._inputs:
            v, p = x._query(tt)
            values.append(v)
            predicted |= p
        out = self.function(tt, *values)
        if type(out) is not self.relation_type:
            raise InvalidRelationshipError(
                f"DerivedStateVariable {self.name!r}: function returned {type(out).__name__}, "
                f"expected {self.relation_type.__name__}"
            )
        if out.shape != tt.shape:
            out = out.broadcast_to(tt.shape)
        return out, predicted

    def __repr__(self) -> str:
        names = ", ".join(repr(x.name) for x in self._inputs)
        return f"DerivedStateVariable({self.name!r}, {self.relation_type.__name__}, [{names}])"


def _find_cycle(
    target: DerivedStateVariable[Any], inputs: Sequence[StateVariable[Any]]
) -> list[str] | None:
    """A chain of names from ``target`` back to itself through ``inputs``, if one exists."""
    stack: list[tuple[StateVariable[Any], list[str]]] = [(x, [target.name, x.name]) for x in inputs]
    seen: set[int] = set()
    while stack:
        node, path = stack.pop()
        if node is target:
            return path
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, DerivedStateVariable):
            stack.extend((x, [*path, x.name]) for x in node.inputs)
    return None
