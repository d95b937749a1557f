"""Offset: an additive scalar relationship (voltage, dB gain, clock offset, heat relationship)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._checks import FloatArray, as_float_array, check_finite, check_rate
from ._scalar import AdditiveScalar


class Offset(AdditiveScalar):
    """A batch of scalar offsets ``R_A_B = value(B) - value(A)`` with variance.

    ``@`` adds (``V_A_C = V_A_B @ V_B_C``), ``.inv()`` negates, the identity is 0. The variance is
    a scalar per value (shape ``(...)``); composing independent offsets adds variances.

    Invariants: value and variance are finite, variance >= 0; arrays are read-only.
    """

    __slots__ = ()

    def __init__(self, value: Any, variance: Any = 0.0, rate: Any = None) -> None:
        batch = self._set_scalar(value, variance, "Offset value", "Offset variance")
        if rate is not None:
            r = as_float_array(rate, "Offset rate")
            check_finite(r, "Offset rate")
            self._rate = check_rate(r[..., None], 1, batch, "Offset rate")

    @property
    def rate(self) -> FloatArray | None:
        """d value / dt, shape (...), or None when not tracked."""
        return None if self._rate is None else self._rate[..., 0]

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
