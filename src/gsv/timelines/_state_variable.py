"""State variables: the MDS element that holds one state's value history.

Three roles, as in the Mission Data System:

- **basis** (:class:`StateVariable`): estimated here. Exactly one writer, its estimator, may
  update it. Until a writer claims it, ``update`` is open (convenient for scripts and tests);
  ``claim_writer(estimator)`` returns the one :class:`Writer` handle, and from then on every other
  write is refused with :class:`~gsv.errors.WriteAccessError`.
- **proxy** (:class:`ProxyStateVariable`): a read-only copy of a basis state variable estimated in
  another deployment. Updates arrive only through the replication API: the basis side's
  ``replication_batch(since)`` gives the samples recorded after sequence number ``since``, the
  proxy's ``receive(batch)`` applies them (a transport carries batches in between); a batch that
  does not follow what the proxy already holds is refused as a gap.
- **derived** (:class:`DerivedStateVariable`): computed by a function of other state variables
  at the query time (a centre-of-mass offset from a dry-mass parameter and a propellant state).
  Cycles among derived state variables are rejected.

Every state variable has a ``version`` that increases on every change of what it answers.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from ..errors import (
    InvalidRelationshipError,
    InvalidTimeError,
    TopologyError,
    WriteAccessError,
)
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
class ReplicationBatch:
    """The samples a basis state variable recorded after sequence number ``since``, through
    ``through``: times (N,), parameters, and covariances and rates (None when not tracked)."""

    name: str
    relation: str
    since: int
    through: int
    times: FloatArray
    params: FloatArray
    covariances: FloatArray | None
    derivatives: FloatArray | None

    def __len__(self) -> int:
        return len(self.times)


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
        self._sampled().append(t, value)

    def update_many(self, times: Any, values: R) -> None:
        """Record N estimates at once (times strictly increasing, values a batch of N)."""
        if self._writer is not None:
            raise WriteAccessError(
                f"StateVariable {self.name!r} is written only by estimator "
                f"{self._writer.estimator!r}; use its Writer handle (claim_writer returned it)"
            )
        self._sampled().extend(times, values)

    def _sampled(self) -> SampledTimeline:
        tl = self.timeline
        if not isinstance(tl, SampledTimeline):
            raise WriteAccessError(
                f"StateVariable {self.name!r} holds an analytic {type(tl).__name__}; it takes "
                "no samples"
            )
        return tl

    def replication_batch(self, since: int = 0) -> ReplicationBatch:
        """The samples recorded after sequence number ``since``, for a proxy to ``receive``."""
        tl = self._sampled()
        if since < 0 or since > tl.sequence:
            raise ValueError(f"since must be in [0, {tl.sequence}]; got {since}")
        s, through, times, params, cov, rates = tl.replication_batch(since)
        return ReplicationBatch(
            self.name, self.relation_type.__name__, s, through, times, params, cov, rates
        )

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

    def _linear_parts(self, tt: FloatArray) -> tuple[Any, ...] | None:
        tl = self.timeline
        return tl._linear_parts(tt) if isinstance(tl, SampledTimeline) else None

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
        self.state_variable._sampled().append(t, value)

    def update_many(self, times: Any, values: R) -> None:
        self.state_variable._sampled().extend(times, values)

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
            on_duplicate="replace",
            window=window,
            extrapolation=extrapolation,
        )
        self.source = source
        self._received = 0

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
        """Sequence number of the source's state this proxy mirrors (ask for batches since it)."""
        return self._received

    def receive(self, batch: ReplicationBatch) -> int:
        """Apply a replication batch; returns how many samples it added or replaced.

        The batch must start at or before what the proxy holds (``batch.since <=
        received``), else it is a gap and is refused whole; a batch already applied adds nothing.
        Samples are validated as a whole before any is applied.
        """
        if not isinstance(batch, ReplicationBatch):
            raise InvalidRelationshipError(
                f"ProxyStateVariable {self.name!r}.receive takes a ReplicationBatch; got "
                f"{type(batch).__name__}"
            )
        if batch.relation != self.relation_type.__name__:
            raise InvalidRelationshipError(
                f"ProxyStateVariable {self.name!r} holds {self.relation_type.__name__}; the "
                f"batch holds {batch.relation}"
            )
        if batch.since > self._received:
            raise InvalidTimeError(
                f"ProxyStateVariable {self.name!r}: replication gap, the batch starts after "
                f"sequence {batch.since} but this proxy holds only up to {self._received}; ask "
                f"the source for replication_batch(since={self._received})"
            )
        if batch.through <= self._received or len(batch) == 0:
            self._received = max(self._received, batch.through)
            return 0
        cls = self.relation_type
        values = cls.from_params(batch.params, batch.covariances, batch.derivatives)
        tl = self._sampled()
        for i, t in enumerate(batch.times):
            tl.append(float(t), values[i])
        self._received = batch.through
        return len(batch)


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

    def _linear_parts(self, tt: FloatArray) -> tuple[Any, ...] | None:
        return None  # computed by its function, not interpolated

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
