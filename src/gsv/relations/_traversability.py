"""Traversability: the cost of moving from one place to another (a rover's route planning)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import CovarianceError, InvalidValueError
from ._base import Relationship
from ._checks import FloatArray, as_float_array, broadcast_batch, check_finite


class Traversability(Relationship):
    """A batch of traversal costs ``C_A_B``: the cost of going from A to B.

    ``@`` adds costs along a route; the identity is 0. Traversability is direction-dependent
    (downhill is not uphill), so there is no general inverse: ``.inv()`` is *unknown*. An
    impassable move is unknown too, and a route through it is unknown. The variance is the cost's.

    Invariants: cost finite and >= 0, variance >= 0; read-only arrays.
    """

    param_shape = (1,)
    dof = 1
    left_jacobian_is_identity = True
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
        return np.full(a.shape, np.nan)

    @classmethod
    def compose_jacobians(cls, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        one = np.ones(np.broadcast_shapes(a.shape[:-1], b.shape[:-1]) + (1, 1))
        return one, one

    @classmethod
    def inverse_jacobian(cls, a: FloatArray) -> FloatArray:
        return np.full(a.shape[:-1] + (1, 1), np.nan)

    @classmethod
    def transport(cls, before: FloatArray, factor: FloatArray, v: FloatArray) -> FloatArray:
        return v

    @classmethod
    def check_params(cls, p: FloatArray) -> FloatArray:
        if np.any(p < 0):
            raise InvalidValueError(f"a traversal cost must be >= 0; got {float(np.min(p)):.6g}")
        return p

    def __init__(self, cost: Any, variance: Any = 0.0) -> None:
        c = as_float_array(cost, "traversal cost")
        check_finite(c, "traversal cost")
        var = as_float_array(variance, "traversal cost variance")
        check_finite(var, "traversal cost variance")
        if np.any(var < 0):
            raise CovarianceError(f"variance must be >= 0; got {float(np.min(var)):.6g}")
        batch = broadcast_batch(c.shape, var.shape, "cost and variance")
        p = self.check_params(np.array(np.broadcast_to(c, batch))[..., None])
        cov = None if not np.any(var) else np.array(np.broadcast_to(var, batch))[..., None, None]
        p.flags.writeable = False
        if cov is not None:
            cov.flags.writeable = False
        self._params = p
        self._cov = cov
        self._known = True
        self._rate = None

    @property
    def cost(self) -> FloatArray:
        return self._params[..., 0]

    @property
    def variance(self) -> FloatArray:
        return self.covariance[..., 0, 0]

    def _repr_body(self) -> str:
        if self.single:
            return "unknown" if not self.is_known else f"cost={float(self.cost):.6g}"
        return super()._repr_body()
