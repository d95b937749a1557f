"""Offset: an additive scalar relationship (voltage, dB gain, clock offset, heat relationship)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .._arrays import FloatArray
from ._checks import as_float_array, check_finite, check_rate
from ._scalar import AdditiveScalar, AdditiveScalarCore, scalar_std, variance_from


class OffsetCore(AdditiveScalarCore["Offset"]):
    """The core of :class:`Offset`: the additive scalar algebra, reported in the value class's
    ``unit``."""

    def uncertainty_terms(
        self, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """``[("value", std, unit)]``."""
        return [("value", scalar_std(covariance), self.relation_type.unit)]


class Offset(AdditiveScalar):
    """A batch of scalar offsets ``R_A_B = value(B) - value(A)`` with variance.

    ``@`` adds (``V_A_C = V_A_B @ V_B_C``), ``.inv()`` negates, the identity is 0. The variance is
    a scalar per value (shape ``(...)``); composing independent offsets adds variances.

    The uncertainty is given as ``variance=`` (unit²) or ``std=`` (unit), never both; neither
    means exactly known. ``derivative=`` (shape ``(...)``) is the time derivative d value/dt,
    read back as ``.derivative`` (``(..., 1)``, the tangent rate every type has). ``unit`` names
    the unit in budgets and ``explain()`` (volts; a subclass may say otherwise, e.g.
    ``class ClockOffset(gsv.Offset): unit = "s"``).

    Invariants: value and variance are finite, variance >= 0; arrays are read-only.
    """

    core: ClassVar[OffsetCore] = OffsetCore()
    __slots__ = ()

    #: The unit of the value, for budgets and explanations.
    unit: ClassVar[str] = "V"

    def __init__(
        self, value: Any, variance: Any = None, *, std: Any = None, derivative: Any = None
    ) -> None:
        var = variance_from(variance, std, "Offset", self.unit)
        batch = self._set_scalar(value, var, "Offset value", "Offset variance")
        if derivative is not None:
            r = as_float_array(derivative, "Offset derivative")
            check_finite(r, "Offset derivative")
            self._rate = check_rate(r[..., None], 1, batch, "Offset derivative (shape (...))")

    @property
    def value(self) -> FloatArray:
        """The offset, shape (...)."""
        return self._params[..., 0]

    @property
    def variance(self) -> FloatArray:
        """Its variance, shape (...)."""
        return self.covariance[..., 0, 0]

    @property
    def std(self) -> FloatArray:
        """Its standard deviation, shape (...)."""
        out: FloatArray = np.sqrt(self.variance)
        return out

    def _repr_body(self) -> str:
        if self.single:
            if not self.is_known:
                return "unknown"
            return f"{float(self.value):.6g}, variance={float(self.variance):.6g}"
        return super()._repr_body()
