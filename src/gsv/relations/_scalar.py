"""The additive scalar core shared by Offset, Gain (in log form) and Traversability."""

from __future__ import annotations

import math
from typing import Any, ClassVar, TypeVar

import numpy as np

from .._arrays import FloatArray
from ..errors import CovarianceError, InvalidArgumentError
from ._base import Relationship
from ._checks import as_float_array, broadcast_batch, check_finite, plain_float
from ._core import RelationshipCore

S = TypeVar("S", bound=Relationship)


def scalar_std(covariance: Any) -> float:
    """The standard deviation of a one-dof value from its (1, 1) covariance (NaN if unknown)."""
    var = np.asarray(covariance, dtype=np.float64).reshape(-1)[0]
    return float(np.sqrt(np.clip(var, 0.0, None)))


def variance_from(variance: Any, std: Any, what: str, unit: str = "") -> Any:
    """The variance stated as ``variance=`` or ``std=`` (never both; 0 when neither), validated:
    finite numbers, ``std >= 0``. The variance's own checks follow in ``_set_scalar``."""
    if std is None:
        return 0.0 if variance is None else variance
    if variance is not None:
        raise InvalidArgumentError(
            f"{what}: give variance= or std=, not both (got variance={variance!r}, std={std!r})"
        )
    one = plain_float(std)
    if one is not None and one >= 0.0 and math.isfinite(one * one):  # one plain std
        return one * one
    s = as_float_array(std, f"{what} std")
    check_finite(s, f"{what} std")
    if np.any(s < 0):
        raise CovarianceError(
            f"{what} std must be >= 0{' (' + unit + ')' if unit else ''}; "
            f"got {float(np.min(s)):.6g}"
        )
    with np.errstate(over="ignore"):
        var = s**2
    check_finite(var, f"{what} std squared (the variance)")
    return var


class AdditiveScalarCore(RelationshipCore[S]):
    """One scalar parameter per value; ``@`` adds, the identity is 0, ``.inv()`` negates
    (subclasses may refuse an inverse). Jacobians are exactly 1 (and -1 for the inverse)."""

    param_shape = (1,)
    dof = 1
    left_jacobian_is_identity = True

    def identity_params(self) -> FloatArray:
        return np.zeros(1)

    def compose_params(self, a: FloatArray, b: FloatArray) -> FloatArray:
        out: FloatArray = a + b
        return out

    def inverse_params(self, a: FloatArray) -> FloatArray:
        out: FloatArray = -a
        return out

    def compose_jacobians(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        if a.ndim == 1 and b.ndim == 1:  # one value each (every hop of a one-time query)
            return _ONE, _ONE
        one = np.ones(np.broadcast_shapes(a.shape[:-1], b.shape[:-1]) + (1, 1))
        return one, one

    def inverse_jacobian(self, a: FloatArray) -> FloatArray:
        return -np.ones(a.shape[:-1] + (1, 1))

    def transport(self, before: FloatArray, factor: FloatArray, v: FloatArray) -> FloatArray:
        return v

    def transport_inverse(self, a: FloatArray, v: FloatArray) -> FloatArray:
        out: FloatArray = -v
        return out


#: d(a@b)/da = d(a@b)/db of one additive scalar (read-only: callers only multiply by it)
_ONE = np.ones((1, 1))
_ONE.setflags(write=False)


class AdditiveScalar(Relationship):
    """A value class with one scalar parameter per value (see :class:`AdditiveScalarCore`)."""

    core: ClassVar[AdditiveScalarCore[Any]] = AdditiveScalarCore()
    __slots__ = ()

    def _set_scalar(
        self, param: Any, variance: Any, what: str, what_var: str
    ) -> tuple[int, ...]:
        """Validate and store one parameter and its variance per value; returns the batch."""
        pf, vf = plain_float(param), plain_float(variance)
        if pf is not None and vf is not None and vf >= 0.0:  # one plain number (fast lane)
            one = np.array([pf])
            one.setflags(write=False)
            var1 = None
            if vf:
                var1 = np.array([[vf]])
                var1.setflags(write=False)
            self._params = one
            self._cov = var1
            self._known = True
            self._rate = None
            return ()
        p = as_float_array(param, what)
        check_finite(p, what)
        var = as_float_array(variance, what_var)
        check_finite(var, what_var)
        # (array methods and shape tests first: one value's cost is the number of calls)
        if var.shape == p.shape or not var.shape:
            batch = p.shape
        else:
            batch = broadcast_batch(p.shape, var.shape, f"{what} and {what_var}")
            if var.shape != batch:
                raise CovarianceError(
                    f"{what_var}: batch shape {var.shape} does not match the value's {p.shape}"
                )
        if (var < 0).any():
            raise CovarianceError(f"{what_var} must be >= 0; got {float(var.min()):.6g}")
        params = p[..., None].copy() if p.shape == batch else np.array(
            np.broadcast_to(p, batch))[..., None]
        cov = None
        if var.any():
            cov = (var[..., None, None].copy() if var.shape == batch
                   else np.array(np.broadcast_to(var, batch))[..., None, None])
            cov.setflags(write=False)
        params.setflags(write=False)
        self._params = params
        self._cov = cov
        self._known = True
        self._rate = None
        return tuple(batch)
