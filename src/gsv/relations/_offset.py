"""Offset: an additive scalar relationship (voltage, dB gain, clock offset, heat relationship)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import CovarianceError
from ._base import Relationship
from ._checks import FloatArray, as_float_array, broadcast_batch, check_finite, check_rate


class Offset(Relationship):
    """A batch of scalar offsets ``R_A_B = value(B) - value(A)`` with variance.

    ``@`` adds (``V_A_C = V_A_B @ V_B_C``), ``.inv()`` negates, the identity is 0. The variance is
    a scalar per value (shape ``(...)``); composing independent offsets adds variances.

    Invariants: value and variance are finite, variance >= 0; arrays are read-only.
    """

    param_shape = (1,)
    dof = 1
    __slots__ = ()

    @classmethod
    def identity_params(cls) -> FloatArray:
        return np.zeros(1)

    @classmethod
    def compose_params(cls, a: FloatArray, b: FloatArray) -> FloatArray:
        out: FloatArray = a + b
        return out

    @classmethod
    def inverse_params(cls, a: FloatArray) -> FloatArray:
        out: FloatArray = -a
        return out

    left_jacobian_is_identity = True

    @classmethod
    def transport(cls, before: FloatArray, factor: FloatArray, v: FloatArray) -> FloatArray:
        return v

    @classmethod
    def transport_inverse(cls, a: FloatArray, v: FloatArray) -> FloatArray:
        out: FloatArray = -v
        return out

    @classmethod
    def compose_jacobians(cls, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        one = np.ones(np.broadcast_shapes(a.shape[:-1], b.shape[:-1]) + (1, 1))
        return one, one

    @classmethod
    def inverse_jacobian(cls, a: FloatArray) -> FloatArray:
        return -np.ones(a.shape[:-1] + (1, 1))

    def __init__(self, value: Any, variance: Any = 0.0, rate: Any = None) -> None:
        v = as_float_array(value, "Offset value")
        check_finite(v, "Offset value")
        var = as_float_array(variance, "Offset variance")
        check_finite(var, "Offset variance")
        batch = broadcast_batch(v.shape, var.shape, "Offset value and variance")
        if var.shape != batch and var.shape != ():
            raise CovarianceError(
                f"Offset variance: batch shape {var.shape} does not match the value's {v.shape}"
            )
        if np.any(var < 0):
            raise CovarianceError(
                f"Offset variance must be >= 0; got {float(np.min(var)):.6g}"
            )
        p = np.array(np.broadcast_to(v, batch))[..., None]
        cov = None if not np.any(var) else np.array(np.broadcast_to(var, batch))[..., None, None]
        p.flags.writeable = False
        if cov is not None:
            cov.flags.writeable = False
        self._params = p
        self._cov = cov
        self._known = True
        self._rate = None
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
