"""Traversability: the cost of moving from one place to another (a rover's route planning)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .._arrays import FloatArray
from ..errors import InvalidValueError
from ._base import Relationship
from ._checks import as_float_array, check_finite, plain_float
from ._scalar import AdditiveScalar, AdditiveScalarCore, scalar_std, variance_from


class TraversabilityCore(AdditiveScalarCore["Traversability"]):
    """The core of :class:`Traversability`: additive costs, no inverse, floored Hermite."""

    default_utility_doc: ClassVar[str] = "lowest cost"
    paths_agree: ClassVar[bool] = False  # each route has its own cost
    invertible: ClassVar[bool] = False  # no inverse: searches walk edges forward only

    def default_utility(self, value: Relationship) -> FloatArray:
        """Minus the cost per time; ``-inf`` where unknown (impassable)."""
        cost = value._params[..., 0]
        out: FloatArray = np.where(np.isnan(cost), -np.inf, -cost)
        return out

    def uncertainty_terms(
        self, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """``[("cost", std, "")]`` (costs carry the user's own unit)."""
        return [("cost", scalar_std(covariance), "")]

    def inverse_params(self, a: FloatArray) -> FloatArray:
        return np.full(a.shape, np.nan)

    def check_params(self, p: FloatArray) -> FloatArray:
        if np.any(p < 0):
            raise InvalidValueError(f"a traversal cost must be >= 0; got {float(np.min(p)):.6g}")
        return p

    def hermite_params(
        self,
        a: FloatArray,
        b: FloatArray,
        ra: FloatArray,
        rb: FloatArray,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Cubic Hermite, floored at zero: the cubic may overshoot below 0 between two costs,
        and a cost is never negative (its rate is 0 where the floor holds it)."""
        val, der = super().hermite_params(a, b, ra, rb, s, dt)
        low = val < 0.0
        out: FloatArray = np.where(low, 0.0, val)
        return out, np.where(low, 0.0, der)


class Traversability(AdditiveScalar):
    """A batch of traversal costs ``C_A_B``: the cost of going from A to B.

    ``@`` adds costs along a route; the identity is 0. Traversability is direction-dependent
    (downhill is not uphill), so there is no general inverse: ``.inv()`` is *unknown*, and path
    searches walk its edges forward only (``core.invertible`` is False): a query against the
    edges' direction has no path (``NoPathError``), not an unknown value. The variance is the
    cost's, given as ``variance=`` or ``std=`` (never both). A derivation's default utility is
    minus its cost: the cheapest route wins.

    Invariants: cost finite and >= 0, variance >= 0; read-only arrays.
    """

    __slots__ = ()

    core: ClassVar[TraversabilityCore] = TraversabilityCore()

    def __init__(self, cost: Any, variance: Any = None, *, std: Any = None) -> None:
        var = variance_from(variance, std, "traversal cost")
        one = plain_float(cost)
        if one is not None and one >= 0.0:  # one plain cost: nothing more to check here
            self._set_scalar(one, var, "traversal cost", "traversal cost variance")
            return
        c = as_float_array(cost, "traversal cost")
        check_finite(c, "traversal cost")
        self.core.check_params(c)
        self._set_scalar(c, var, "traversal cost", "traversal cost variance")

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
