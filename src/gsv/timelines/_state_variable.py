"""State variables: the MDS element that holds one state's value history.

Three roles, as in the Mission Data System:

- **basis** (:class:`StateVariable`): estimated here. Exactly one writer, its estimator, may
  update it. Until a writer claims it, ``update`` is open (convenient for scripts and tests);
  ``claim_writer(estimator)`` returns the one :class:`Writer` handle, and from then on every other
  write is refused with :class:`~gsv.errors.WriteAccessError`. The sampled timeline inside is
  reachable (``sv.timeline``) for reading only: its ``append``/``extend`` refuse writes, a
  ``Writer`` cannot be made except by ``claim_writer``, and each write checks the handle's token.
- **proxy** (:class:`ProxyStateVariable`): a read-only copy of a basis state variable estimated in
  another deployment. Updates arrive only through the replication API: the basis side's
  ``replication_batch(since)`` gives the samples recorded after sequence number ``since``, the
  proxy's ``receive(batch)`` validates a batch as a whole and applies all of it or nothing; a
  batch that does not follow what the proxy already holds is refused as a gap, and a basis whose
  ``window`` dropped samples the proxy never got refuses to make a batch that would hide it.
- **derived** (:class:`DerivedStateVariable`): computed by a function of other state variables
  at the query time (a centre-of-mass offset from a dry-mass parameter and a propellant state).
  Cycles among derived state variables are rejected.

Every state variable has a ``version`` that increases on every change of what it answers.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from .._arrays import FloatArray, IntArray
from ..errors import (
    ArgumentTypeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    ShapeError,
    TopologyError,
    WriteAccessError,
)
from ..relations import Relationship
from ._buffer import SampleBuffer
from ._protocol import BoolArray, LinearParts, SampleSink
from ._sampled import Interpolation, OnDuplicate, SampledTimeline
from ._timeline import (
    Extrapolation,
    Timeline,
    as_times,
    is_relationship_type,
)

R = TypeVar("R", bound=Relationship)

Role = Literal["basis", "proxy", "derived"]

_tokens = itertools.count(1)
_WRITER_KEY = object()  # only claim_writer holds it: a Writer cannot be made from outside


@dataclass(frozen=True)
class ReplicationBatch:
    """The samples a basis state variable recorded after sequence number ``since``, through
    ``through``: times (N,), parameters, and covariances and rates (None when not tracked);
    ``seqs`` (N,) the sequence number each sample was recorded with (None: not known)."""

    name: str
    relation: str
    since: int
    through: int
    times: FloatArray
    params: FloatArray
    covariances: FloatArray | None
    derivatives: FloatArray | None
    seqs: IntArray | None = None

    def __post_init__(self) -> None:
        for f in ("times", "params", "covariances", "derivatives", "seqs"):
            a = getattr(self, f)
            if isinstance(a, np.ndarray) and a.flags.writeable:
                a = np.array(a)
                a.setflags(write=False)
                object.__setattr__(self, f, a)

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
        interpolation: Interpolation | None = None,
        on_duplicate: OnDuplicate = "error",
        window: float | None = None,
        extrapolation: Extrapolation = "raise",
        prediction: Timeline | None = None,
        covariance_interpolation: str = "linear",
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
                covariance_interpolation=covariance_interpolation,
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
        owner = f"StateVariable {name!r}"
        if isinstance(timeline, SampledTimeline):
            timeline._adopt(owner)  # refused if another state variable writes it
        timeline.name = owner
        self._timeline: Timeline = timeline
        self._writer: Writer[R] | None = None
        self._token = 0  # the claimed writer's token (0: none)

    @property
    def timeline(self) -> Timeline:
        """The timeline this state variable holds, for reading (a sampled one refuses
        ``append``/``extend``: write through ``update`` or the claimed ``Writer``)."""
        return self._timeline

    @timeline.setter
    def timeline(self, value: Any) -> None:
        raise WriteAccessError(
            f"StateVariable {self.name!r}: its timeline cannot be replaced; make a new state "
            "variable instead"
        )

    # ------------------------------------------------------------------ writing
    def claim_writer(self, estimator: str) -> Writer[R]:
        """Make ``estimator`` the only writer; returns its handle. A second claim is refused."""
        if self._writer is not None:
            raise WriteAccessError(
                f"StateVariable {self.name!r} already has a writer, estimator "
                f"{self._writer.estimator!r}; a state is estimated by exactly one estimator"
            )
        if not isinstance(estimator, str):
            raise ArgumentTypeError(
                f"StateVariable {self.name!r}.claim_writer: estimator must be a non-empty "
                f"string naming it; got {type(estimator).__name__} {estimator!r}"
            )
        if not estimator:
            raise InvalidArgumentError(
                f"StateVariable {self.name!r}.claim_writer: estimator must be a non-empty "
                "string naming it; got ''"
            )
        self._sampled()
        token = next(_tokens)
        w: Writer[R] = Writer(self, estimator, token, _key=_WRITER_KEY)
        self._writer = w
        self._token = token
        return w

    @property
    def writer(self) -> str | None:
        """The estimator that owns this state variable, if one claimed it."""
        return None if self._writer is None else self._writer.estimator

    def update(self, t: float, value: R) -> None:
        """Record the estimate ``value`` at time ``t`` (open until a writer claims the variable;
        a proxy or derived state variable refuses every update)."""
        self._write()._append(t, value)

    def update_many(self, times: Any, values: R) -> None:
        """Record N estimates at once (times strictly increasing, values a batch of N; the same
        writer rule as ``update``)."""
        self._write()._extend(times, values)

    def _write(self, writer: object = None, token: int = 0) -> SampleSink:
        """The one writer check (:class:`~gsv.timelines._protocol.WriteGate`), on every write:
        without a ``writer`` (``update``), open only while no estimator has claimed the state
        variable; with one (``Writer.update``), only for the claimed handle and its token."""
        if writer is None:
            if self._writer is not None:
                raise WriteAccessError(
                    f"StateVariable {self.name!r} is written only by estimator "
                    f"{self._writer.estimator!r}; use its Writer handle (claim_writer returned "
                    "it)"
                )
        elif writer is not self._writer or token != self._token or token == 0:
            raise WriteAccessError(
                f"StateVariable {self.name!r}: this Writer is not its claimed writer"
                + (f" (estimator {self._writer.estimator!r} is)" if self._writer else "")
            )
        tl = self._timeline
        return tl if isinstance(tl, SampledTimeline) else self._sampled()  # the latter refuses

    def _sampled(self) -> SampledTimeline:
        tl = self._timeline
        if not isinstance(tl, SampledTimeline):
            raise WriteAccessError(
                f"StateVariable {self.name!r} holds an analytic {type(tl).__name__}; it takes "
                "no samples"
            )
        return tl

    def replication_batch(self, since: int = 0, *, allow_lost: bool = False) -> ReplicationBatch:
        """The samples recorded after sequence number ``since``, for a proxy to ``receive``.

        If this state variable's ``window`` already dropped samples recorded after ``since``,
        the batch would hide a gap: :class:`~gsv.errors.InvalidArgumentError` names the lost
        sequence range, unless ``allow_lost=True`` (send what is left)."""
        tl = self._sampled()
        if isinstance(since, bool) or not isinstance(since, int | np.integer):
            raise ArgumentTypeError(
                f"StateVariable {self.name!r}.replication_batch: since must be an integer "
                f"sequence number; got {type(since).__name__} {since!r}"
            )
        since = int(since)
        if since < 0 or since > tl.sequence:
            raise InvalidArgumentError(
                f"StateVariable {self.name!r}.replication_batch: since must be in "
                f"[0, {tl.sequence}] (a sequence number it has reached); got {since}"
            )
        s, through, times, params, cov, rates, seqs = tl._replicate(since, allow_lost)
        return ReplicationBatch(
            self.name, self.relation_type.__name__, s, through, times, params, cov, rates, seqs
        )

    def restore(
        self, seqs: Any, times: Any, params: Any, covariances: Any = None,
        derivatives: Any = None, *, through: int | None = None
    ) -> None:
        """Hold again samples recorded earlier with sequence numbers ``seqs`` (N,), e.g. by a
        deployment restarted from its store: times, parameters (and covariances, rates) of
        this state variable's type, in sequence order; a later sample replaces an earlier one
        at the same time. New samples get sequence numbers after ``through`` (default: the
        last of ``seqs``), so that none repeats.

        All of it is validated first (nothing changes on error). A basis state variable takes
        a history only while it holds none; a proxy's history is replaced whole."""
        tl = self._sampled()
        what = f"StateVariable {self.name!r}.restore"
        if self.role == "basis" and (len(tl) or tl.sequence):
            raise WriteAccessError(
                f"{what}: it already holds {len(tl)} samples (sequence {tl.sequence}); a "
                "history is restored only into a new state variable"
            )
        q = np.asarray(seqs)
        if q.ndim != 1 or (len(q) and not np.issubdtype(q.dtype, np.integer)):
            raise ArgumentTypeError(f"{what}: seqs must be (N,) integers; got {q.dtype} "
                                    f"{q.shape}")
        q = q.astype(np.int64)
        if len(q) and (q[0] < 1 or np.any(np.diff(q) <= 0)):
            raise InvalidArgumentError(f"{what}: seqs must increase strictly from 1 or more")
        top = int(q[-1]) if len(q) else 0
        if through is None:
            through = top
        if isinstance(through, bool) or not isinstance(through, int | np.integer) or \
                through < top:
            raise InvalidArgumentError(
                f"{what}: through must be an integer at least the last sequence number "
                f"({top}); got {through!r}"
            )
        cls = self.relation_type
        tt = as_times(times, f"{what}: times")
        if tt.shape != q.shape:
            raise ShapeError(f"{what}: times must have shape {q.shape}; got {tt.shape}")
        p = np.asarray(params, dtype=np.float64)
        if p.shape != (len(q), *cls.param_shape):
            raise ShapeError(f"{what}: params must have shape {(len(q), *cls.param_shape)}; "
                             f"got {p.shape}")
        if len(q):
            values = cls.from_params(p, covariances, derivatives)  # validates
            if tl.interpolation == "hermite" and not values._has_rate:
                raise InvalidRelationshipError(
                    f"{what}: it interpolates with cubic Hermite, which needs each sample's "
                    "rate; the history has none")
        cov = None if covariances is None else np.array(covariances, dtype=np.float64)
        rate = None if derivatives is None else np.array(derivatives, dtype=np.float64)
        tl._restore(q, tt, np.array(p), cov, rate, int(through))
        self._restored(int(through))

    def _restored(self, through: int) -> None:
        """After :meth:`restore` (a proxy also moves what it mirrors)."""

    # ------------------------------------------------------------------ reading
    @property
    def version(self) -> int:
        return self._timeline.version

    @property
    def is_constant(self) -> bool:
        return False

    def __len__(self) -> int:
        tl = self._timeline
        return len(tl) if isinstance(tl, SampledTimeline) else 0

    @property
    def times(self) -> FloatArray:
        """Sample times (read-only copy)."""
        tl = self._timeline
        if not isinstance(tl, SampledTimeline):
            raise InvalidRelationshipError(
                f"StateVariable {self.name!r} holds an analytic {type(tl).__name__}; it has no "
                "sample times"
            )
        return tl.times

    @property
    def coverage(self) -> tuple[float, float]:
        return self._timeline.coverage

    def latest_time(self) -> float:
        """Time of the latest estimate (the end of coverage for analytic timelines)."""
        return self._timeline.coverage[1]

    def latest(self) -> R:
        """The latest estimate ("now"), without a search of the history."""
        tl = self._timeline
        if isinstance(tl, SampledTimeline):
            v: R = tl.latest()  # type: ignore[assignment]
            return v
        return self.at(tl.coverage[1])

    def at(self, t: Any) -> R:
        """The value at ``t`` (float, or array of times: batch shape ``t.shape``)."""
        v: R = self._timeline.at(t)  # type: ignore[assignment]
        return v

    def predicted(self, t: Any) -> BoolArray:
        """True where ``at(t)`` comes from the prediction rather than from estimates."""
        return self._timeline.predicted(t)

    def covers(self, t: Any) -> BoolArray:
        return self._timeline.covers(t)

    # ------------------------------------------------------------------ internal protocol
    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        """:class:`~gsv.timelines._protocol.TimeSource`: its timeline's."""
        return self._timeline._query(tt)

    def _linear_parts(self, tt: FloatArray) -> LinearParts | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: its timeline's."""
        return self._timeline._linear_parts(tt)

    def _version_holder(self) -> Any:
        """:class:`~gsv.timelines._protocol.TimeSource`: its timeline's (which it never
        replaces)."""
        return self._timeline._version_holder()

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: its timeline's."""
        return self._timeline._uniform_covariance()

    def _samples(self) -> tuple[SampleBuffer, str] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: its timeline's."""
        return self._timeline._samples()

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        """:class:`~gsv.timelines._protocol.TimeSource`: its timeline's."""
        return self._timeline._analytic()

    def __repr__(self) -> str:
        tl = self._timeline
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
    """The one handle through which an estimator updates its basis state variable.

    Made only by :meth:`StateVariable.claim_writer`; every write checks that this handle's token
    is the one the state variable issued."""

    __slots__ = ("_sv", "_token", "estimator")

    def __init__(
        self, sv: StateVariable[R], estimator: str, token: int, *, _key: object = None
    ) -> None:
        if _key is not _WRITER_KEY:
            raise WriteAccessError(
                "a Writer is made only by StateVariable.claim_writer(estimator), which makes "
                "that estimator the state variable's one writer"
            )
        self._sv = sv
        self.estimator = estimator
        self._token = token

    @property
    def state_variable(self) -> StateVariable[R]:
        return self._sv

    def update(self, t: float, value: R) -> None:
        """Record the estimate ``value`` at time ``t``."""
        self._sv._write(self, self._token)._append(t, value)

    def update_many(self, times: Any, values: R) -> None:
        """Record N estimates at once (times strictly increasing, values a batch of N)."""
        self._sv._write(self, self._token)._extend(times, values)

    def __repr__(self) -> str:
        return f"Writer({self.state_variable.name!r}, estimator={self.estimator!r})"

