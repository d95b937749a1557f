"""Proxy state variables: read-only mirrors of basis state variables estimated elsewhere.

Updates arrive only through the replication API: the basis side's
:meth:`~gsv.timelines.StateVariable.replication_batch` gives the samples recorded after a
sequence number, the proxy's :meth:`ProxyStateVariable.receive` validates a batch as a whole and
applies all of it or nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import FloatArray, IntArray
from ..errors import (
    ArgumentTypeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    InvalidTimeError,
    ShapeError,
    WriteAccessError,
)
from ._protocol import SampleSink
from ._sampled import Interpolation, SampledTimeline
from ._state_variable import R, ReplicationBatch, Role, StateVariable, Writer
from ._timeline import Extrapolation, as_times


class ProxyStateVariable(StateVariable[R]):
    """A read-only mirror of a basis state variable estimated in another deployment."""

    role: Role = "proxy"

    def __init__(
        self,
        name: str,
        relation_type: type[R],
        *,
        source: str = "remote",
        interpolation: Interpolation | None = None,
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

    def _write(self, writer: object = None, token: int = 0) -> SampleSink:
        raise WriteAccessError(
            f"ProxyStateVariable {self.name!r} is a read-only copy of an estimate made in "
            f"{self.source!r}; updates arrive only through receive(records)"
        )

    def claim_writer(self, estimator: str) -> Writer[R]:
        raise WriteAccessError(
            f"ProxyStateVariable {self.name!r} has no local writer; its estimator runs in "
            f"{self.source!r}"
        )

    def _restored(self, through: int) -> None:
        self._received = through

    @property
    def received(self) -> int:
        """Sequence number of the source's state this proxy mirrors (ask for batches since it)."""
        return self._received

    def _follow_spec(
        self,
        interpolation: Interpolation | None,
        window: float | None,
        extrapolation: Extrapolation,
    ) -> bool:
        """Interpolate, keep (``window``) and extrapolate as the basis does, as its deployment
        publishes it (a topology's state variable specs); returns whether anything changed.

        Changed in place, so that every holder of this proxy (a proxy GSV's edge, a user's
        handle) sees the new policy; the samples are published again (the data version moves)
        under the new window. Validated first: nothing changes on error."""
        tl = self._sampled()
        spec = SampledTimeline(self.relation_type, name=tl.name, interpolation=interpolation,
                               on_duplicate="replace", window=window,
                               extrapolation=extrapolation)
        if (spec.interpolation, spec.window, spec.extrapolation) == (
                tl.interpolation, tl.window, tl.extrapolation):
            return False
        held = self.replication_batch(0, allow_lost=True)
        if spec.interpolation == "hermite" and len(held) and held.derivatives is None:
            raise InvalidRelationshipError(
                f"ProxyStateVariable {self.name!r}: its basis interpolates with cubic Hermite, "
                "which needs each sample's rate; the samples held have none"
            )
        tl._take_policy(spec)
        assert held.seqs is not None
        tl._restore(np.array(held.seqs), np.array(held.times), np.array(held.params),
                    None if held.covariances is None else np.array(held.covariances),
                    None if held.derivatives is None else np.array(held.derivatives),
                    max(self._received, tl.sequence))
        return True

    def receive(self, batch: ReplicationBatch) -> int:
        """Apply a replication batch; returns how many samples it added or replaced that this
        proxy did not hold yet (each sequence number counts once, however often it arrives).

        The batch is validated as a whole first (its state variable's name and type; sequence
        numbers ``0 <= since <= through`` with at most ``through - since`` samples, each
        sample's (``seqs``, when given) strictly increasing within ``(since, through]``; times
        finite, one per sample; parameters, covariances and rates of the type's shapes and
        valid), then applied all at once (vectorized) or not at all. It must start at or before
        what the proxy holds (``batch.since <= received``), else it is a gap and is refused
        whole; the samples it holds already (sequence numbers up to ``received``) are skipped.
        Two samples at one time (a basis that replaced one, e.g. a smoother re-estimating it)
        are applied in sequence order: the later replaces the earlier, as in the basis.
        """
        what = f"ProxyStateVariable {self.name!r}.receive"
        if not isinstance(batch, ReplicationBatch):
            raise ArgumentTypeError(f"{what} takes a ReplicationBatch; got {type(batch).__name__}")
        if batch.name != self.name:
            raise InvalidArgumentError(
                f"{what}: the batch is of state variable {batch.name!r}, this proxy mirrors "
                f"{self.name!r}"
            )
        if batch.relation != self.relation_type.__name__:
            raise InvalidRelationshipError(
                f"ProxyStateVariable {self.name!r} holds {self.relation_type.__name__}; the "
                f"batch holds {batch.relation}"
            )
        for f in ("since", "through"):
            x = getattr(batch, f)
            if isinstance(x, bool) or not isinstance(x, int | np.integer) or x < 0:
                raise InvalidArgumentError(
                    f"{what}: batch.{f} must be a sequence number (an integer >= 0); got {x!r}"
                )
        since, through = int(batch.since), int(batch.through)
        if through < since:
            raise InvalidArgumentError(
                f"{what}: batch.through ({through}) is before batch.since ({since})"
            )
        tt, params, cov, rate = self._checked_arrays(batch, what)
        if len(tt) > through - since:
            raise InvalidArgumentError(
                f"{what}: a batch from sequence {since} through {through} holds at most "
                f"{through - since} samples; got {len(tt)}"
            )
        if since > self._received:  # (first: what to ask for next, whatever else is wrong)
            raise InvalidTimeError(
                f"ProxyStateVariable {self.name!r}: replication gap, the batch starts after "
                f"sequence {since} but this proxy holds only up to {self._received}; ask "
                f"the source for replication_batch(since={self._received})"
            )
        seqs = self._checked_seqs(batch, len(tt), what)
        if through <= self._received or len(tt) == 0:
            self._received = max(self._received, through)
            return 0
        if seqs is not None and seqs[0] <= self._received:  # an overlap: only what is new
            new = seqs > self._received
            tt, params = tt[new], params[new]
            cov = None if cov is None else cov[new]
            rate = None if rate is None else rate[new]
        if len(tt):
            # in batch order, which is sequence order: of two samples at one time the later
            # (the basis's replacement) wins
            self._sampled()._merge(tt, params, cov, rate)
        self._received = through
        return len(tt)

    @staticmethod
    def _checked_seqs(batch: ReplicationBatch, n: int, what: str) -> IntArray | None:
        """The batch's sequence numbers, checked (None: not given, and not implied)."""
        since, through = int(batch.since), int(batch.through)
        if batch.seqs is None:
            if n == through - since:  # one sample per sequence number: they are implied
                out: IntArray = np.arange(since + 1, through + 1, dtype=np.int64)
                return out
            return None
        q = np.asarray(batch.seqs)
        if q.shape != (n,) or (n and not np.issubdtype(q.dtype, np.integer)):
            raise ShapeError(
                f"{what}: batch.seqs must be ({n},) integers, one sequence number per sample; "
                f"got {q.dtype} {q.shape}"
            )
        q = q.astype(np.int64)
        if n and (q[0] <= since or q[-1] > through or bool(np.any(q[1:] <= q[:-1]))):
            raise InvalidArgumentError(
                f"{what}: batch.seqs must increase strictly within ({since}, {through}]; got "
                f"{q[0]} .. {q[-1]}"
            )
        return q

    def _checked_arrays(
        self, batch: ReplicationBatch, what: str
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        cls = self.relation_type
        tt = as_times(batch.times, f"{what}: batch.times")
        if tt.ndim != 1:
            raise ShapeError(f"{what}: batch.times must have shape (N,); got {tt.shape}")
        n = len(tt)
        for f, arr, trailing in (
            ("params", batch.params, cls.param_shape),
            ("covariances", batch.covariances, (cls.dof, cls.dof)),
            ("derivatives", batch.derivatives, (cls.dof,)),
        ):
            if arr is None and f != "params":
                continue
            shape = np.shape(arr)  # type: ignore[arg-type]
            if tuple(shape) != (n, *trailing):
                raise ShapeError(
                    f"{what}: batch.{f} must have shape {(n, *trailing)} ({n} samples of "
                    f"{cls.__name__}); got {tuple(shape)}"
                )
        try:
            values = cls.from_params(batch.params, batch.covariances, batch.derivatives)
        except InvalidRelationshipError as exc:
            raise type(exc)(f"{what}: the batch holds invalid values: {exc}") from None
        if self._sampled().interpolation == "hermite" and not values._has_rate:
            raise InvalidRelationshipError(
                f"{what}: this proxy interpolates with cubic Hermite, which needs each "
                "sample's rate; the batch has none"
            )
        # the samples as the source sent them, bit for bit (they passed every check; the
        # checked values may differ in the last bits, e.g. a rotation re-orthonormalized), so
        # that a proxy holds exactly what its basis holds
        def exact(a: Any, checked: FloatArray | None) -> FloatArray | None:
            return None if a is None or checked is None else np.array(a, dtype=np.float64)

        params = exact(batch.params, values._params)
        assert params is not None
        return tt, params, exact(batch.covariances, values._cov), exact(batch.derivatives,
                                                                        values._rate)

