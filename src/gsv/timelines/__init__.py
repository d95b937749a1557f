"""Timelines and state variables: relationships as functions of time."""

from ._analytic import (
    ChebyshevTimeline,
    ConstantRateRotation,
    ConstantTimeline,
    PiecewiseTimeline,
    PolynomialTimeline,
)
from ._kepler import KeplerConic
from ._matrix import MatrixTimeline
from ._sampled import SampledTimeline
from ._state_variable import (
    DerivedStateVariable,
    ProxyStateVariable,
    ReplicationBatch,
    StateVariable,
    Writer,
)
from ._timeline import Timeline, as_times

__all__ = [
    "ChebyshevTimeline",
    "ConstantRateRotation",
    "ConstantTimeline",
    "DerivedStateVariable",
    "KeplerConic",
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
]
