"""Traversability: the cost of moving from one place to another (a rover's route planning)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InvalidValueError
from ._checks import FloatArray, as_float_array, check_finite
from ._scalar import AdditiveScalar


class Traversability(AdditiveScalar):
    """A batch of traversal costs ``C_A_B``: the cost of going from A to B.

    ``@`` adds costs along a route; the identity is 0. Traversability is direction-dependent
    (downhill is not uphill), so there is no general inverse: ``.inv()`` is *unknown*. An
    impassable move is unknown too, and a route through it is unknown. The variance is the cost's.

    Invariants: cost finite and >= 0, variance >= 0; read-only arrays.
    """

    __slots__ = ()

    @classmethod
    def inverse_params(cls, a: FloatArray) -> FloatArray:
        return np.full(a.shape, np.nan)

    @classmethod
    def check_params(cls, p: FloatArray) -> FloatArray:
        if np.any(p < 0):
            raise InvalidValueError(f"a traversal cost must be >= 0; got {float(np.min(p)):.6g}")
        return p

    def __init__(self, cost: Any, variance: Any = 0.0) -> None:
        c = as_float_array(cost, "traversal cost")
        check_finite(c, "traversal cost")
        self.check_params(c)
        self._set_scalar(c, variance, "traversal cost", "traversal cost variance")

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
