"""Timelines and state variables: relationships as functions of time.

Modules, lowest first: ``_protocol`` (the internal protocol between layers: what upper layers
and sibling classes may call), ``_timeline`` (the :class:`Timeline` base, time validation, the
one range-error builder), ``_analytic`` / ``_kepler`` / ``_matrix`` (exact timelines),
``_lagrange`` (sliding Lagrange/Hermite windows over discrete states, as SPK types 9 and 13),
``_buffer`` (the sample buffer: growable arrays, window, sequence numbers, snapshots),
``_lookup`` (interval search and interpolation over a snapshot), ``_sampled``
(:class:`SampledTimeline`, composing the two), ``_state_variable`` (basis state variables,
their :class:`Writer`, replication batches), ``_proxy`` and ``_derived`` (the other roles).
"""

from typing import TYPE_CHECKING, Any

from ._analytic import (
    ChebyshevTimeline,
    ConstantRateRotation,
    ConstantTimeline,
    PiecewiseTimeline,
    PolynomialTimeline,
)
from ._buffer import sample_epoch, sample_epoch_cell
from ._derived import DerivedStateVariable
from ._kepler import KeplerConic
from ._lagrange import LagrangeTimeline
from ._lookup import checked_interpolation
from ._matrix import MatrixTimeline
from ._proxy import ProxyStateVariable
from ._sampled import SampledTimeline
from ._state_variable import ReplicationBatch, StateVariable, Writer
from ._timeline import Timeline, as_times, merge

if TYPE_CHECKING:
    from ._protocol import SampleSink, TimeSource, WriteGate

    def _conforms(
        tl: Timeline, sv: StateVariable[Any], st: SampledTimeline
    ) -> tuple[TimeSource, TimeSource, SampleSink, WriteGate]:
        """Never called: the type checker holds the classes to the internal protocol."""
        return tl, sv, st, sv

__all__ = [
    "ChebyshevTimeline",
    "ConstantRateRotation",
    "ConstantTimeline",
    "DerivedStateVariable",
    "KeplerConic",
    "LagrangeTimeline",
    "MatrixTimeline",
    "PiecewiseTimeline",
    "PolynomialTimeline",
    "ProxyStateVariable",
    "ReplicationBatch",
    "SampledTimeline",
    "StateVariable",
    "Timeline",
    "Writer",
    "as_times",
    "checked_interpolation",
    "merge",
    "sample_epoch",
    "sample_epoch_cell",
]
