"""Derived state variables: computed at the query time from other state variables.

A :class:`DerivedStateVariable` evaluates ``function(t, *input_values)`` (vectorized over the
query times); cycles among derived state variables are refused; its version follows its
inputs'.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    CallbackError,
    GSVError,
    TopologyError,
    WriteAccessError,
)
from ..relations import Relationship
from ._buffer import SampleBuffer
from ._protocol import BoolArray, LinearParts, SampleSink
from ._state_variable import R, Role, StateVariable, Writer
from ._timeline import as_times, empty_value


class DerivedStateVariable(StateVariable[R]):
    """A state computed from other state variables: ``function(t, *input_values) -> value``.

    Inputs are evaluated at the query time (one call for an array of times, so the function
    should be vectorized over a leading batch axis); it returns one value per time (batch
    shape ``t.shape``) or one value for all of them (shape ``()``). The version is the sum of
    the inputs' versions plus an offset of its own, so caches keyed by it follow every input;
    it only grows (``set_inputs`` sets the offset above every version given out before).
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
        if not callable(function):
            raise ArgumentTypeError(
                f"DerivedStateVariable {name!r}: function must be callable as "
                f"function(t, *input_values) -> {relation_type.__name__}; got "
                f"{type(function).__name__}"
            )
        self._inputs: tuple[StateVariable[Any], ...] = ()
        self.function = function
        self._own_version = 0
        self.set_inputs(inputs)

    @property
    def inputs(self) -> tuple[StateVariable[Any], ...]:
        return self._inputs

    def set_inputs(self, inputs: Sequence[StateVariable[Any]]) -> None:
        """Rebind the inputs; a cycle among derived state variables is refused."""
        if isinstance(inputs, StateVariable | str) or not isinstance(inputs, Sequence):
            raise ArgumentTypeError(
                f"DerivedStateVariable {self.name!r}: inputs must be a list of state "
                f"variables; got {type(inputs).__name__}"
            )
        inputs = tuple(inputs)
        for x in inputs:
            if not isinstance(x, StateVariable):
                raise ArgumentTypeError(
                    f"DerivedStateVariable {self.name!r}: inputs must be state variables; got "
                    f"{type(x).__name__}"
                )
        path = _find_cycle(self, inputs)
        if path is not None:
            raise TopologyError(
                f"DerivedStateVariable {self.name!r}: inputs would form a cycle "
                + " → ".join(repr(p) for p in path)
            )
        prev = self.version  # (0 before the first inputs)
        self._inputs = inputs
        # the new inputs' versions may sum lower than the old ones': offset past ``prev``, so
        # that the version never repeats (a cache keyed by it would answer stale values)
        self._own_version = prev + 1 - sum(x.version for x in inputs)

    def _write(self, writer: object = None, token: int = 0) -> SampleSink:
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

    def _linear_parts(self, tt: FloatArray) -> LinearParts | None:
        return None  # computed by its function, not interpolated

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        return None  # computed by its function

    def _version_holder(self) -> Any:
        return None  # its version is computed from its inputs'

    def _samples(self) -> tuple[SampleBuffer, str] | None:
        return None  # computed by its function, not sampled

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        return None  # computed by its function

    def _query(self, tt: FloatArray) -> tuple[Relationship, BoolArray]:
        if tt.size == 0:
            return empty_value(self.relation_type, tt.shape), np.zeros(tt.shape, dtype=bool)
        values = []
        predicted = np.zeros(tt.shape, dtype=bool)
        for x in self._inputs:
            v, p = x._query(tt)
            values.append(v)
            predicted |= p
        try:
            out = self.function(tt, *values)
        except GSVError:
            raise
        except Exception as exc:
            raise CallbackError(
                f"DerivedStateVariable {self.name!r}: its function raised "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        if type(out) is not self.relation_type:
            raise CallbackError(
                f"DerivedStateVariable {self.name!r}: function returned {type(out).__name__}, "
                f"expected {self.relation_type.__name__}"
            )
        if out.shape != tt.shape:
            if out.shape != ():  # (a (1,) result copied to every time would be wrong numbers)
                raise CallbackError(
                    f"DerivedStateVariable {self.name!r}: function returned batch shape "
                    f"{out.shape} for times of shape {tt.shape}; return one value per time "
                    "(the times' shape) or one for all (shape ())"
                )
            out = out.broadcast_to(tt.shape)
        if out._known and not (np.all(np.isfinite(out._params))
                               and (out._cov is None or np.all(np.isfinite(out._cov)))):
            raise CallbackError(
                f"DerivedStateVariable {self.name!r}: function returned a known value with NaN "
                "or inf; return finite numbers, or the type's .unknown() for no information"
            )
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
