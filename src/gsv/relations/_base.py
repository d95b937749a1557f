"""The base class of every relationship type.

A relationship type is a group: an identity, a composition ``@`` and an inverse ``.inv()``, over
values that carry an uncertainty. A subclass supplies only the *core*, as class methods working on
plain arrays with leading batch axes::

    param_shape              shape of one value's parameters, e.g. (4, 4) for Transform
    dof                      dimension of the tangent space the covariance lives in
    identity_params()        parameters of the identity, shape param_shape
    compose_params(a, b)     parameters of a @ b (broadcast over leading axes)
    inverse_params(a)        parameters of a.inv(); NaN where the inverse is unknown

Everything else is derived here once and may be overridden for speed or exactness:

    check_params(p)          validation for public constructors (raise InvalidValueError)
    perturb(p, delta)        the chart: p "plus" a tangent perturbation delta (default p + delta)
    difference(p, q)         its inverse: the delta with perturb(p, delta) == q (default q - p)
    compose_jacobians(a, b)  d(a @ b)/da, d(a @ b)/db in the chart (default: central differences)
    inverse_jacobian(a)      d(a.inv())/da (default: central differences)
    interpolate_params(a, b, s)   value between two samples (default: linear in parameters)

Invariants of every value: parameters have shape ``batch + param_shape``; the covariance has shape
``batch + (dof, dof)`` and is symmetric positive semi-definite; arrays are read-only; an
*unknown* value (no information at all, e.g. the inverse of a one-way link) has NaN parameters and
NaN covariance and ``known == False``; anything composed with an unknown value is unknown.

Rates. A value may carry its time derivative as a tangent vector ``derivative`` (..., dof) in the
same chart as the covariance: ``R(t + dt) = perturb(R(t), rate * dt)`` to first order. Because the
chart's Jacobians are exactly the derivatives of composition and inversion, rates propagate
exactly through ``@`` and ``.inv()``: ``rate(a @ b) = Ja rate(a) + Jb rate(b)`` and
``rate(a.inv()) = Ji rate(a)``. A value whose rate is not tracked has ``derivative is None``;
``@`` gives a rate only when both operands have one. ``derivative`` is the one name of the time
derivative on every type (for ``Transform``, also read as ``velocity`` and ``angular_velocity``;
``Link.rate`` is a data rate, not a time derivative).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np

from ._checks import (
    FloatArray,
    as_float_array,
    broadcast_batch,
    check_covariance,
    check_finite,
    check_rate,
    check_trailing,
    fmt_shape,
    readonly,
)

R = TypeVar("R", bound="Relationship")

#: Step of the central differences used by the numeric Jacobian fallback.
NUMERIC_STEP = 1e-6


class Relationship:
    """A batch of relationship values R_A_B (the state of B relative to A) with covariance.

    Subclass it to add a relationship type; see the module docstring for the core to supply,
    and ``examples/pose2d.py`` for a worked type. Compose with ``@`` (``R_A_C = R_A_B @ R_B_C``),
    invert with ``.inv()``. ``@`` treats its two operands as independent; correlated
    relationships are combined by a GSV derivation, which knows their dependencies.
    """

    param_shape: ClassVar[tuple[int, ...]] = ()
    dof: ClassVar[int] = 0

    __slots__ = ("_cov", "_known", "_params", "_rate_src")

    _params: FloatArray
    _cov: FloatArray | None
    _known: bool
    _rate_src: FloatArray | Callable[[], FloatArray] | None

    @property
    def _rate(self) -> FloatArray | None:
        """The tangent rate, computed on first access when it was deferred."""
        src = self._rate_src
        if src is None or isinstance(src, np.ndarray):
            return src
        value = src()
        value.flags.writeable = False
        self._rate_src = value
        return value

    @_rate.setter
    def _rate(self, value: FloatArray | Callable[[], FloatArray] | None) -> None:
        self._rate_src = value

    @property
    def _has_rate(self) -> bool:
        return self._rate_src is not None

    # ------------------------------------------------------------------ core (subclass supplies)
    @classmethod
    def identity_params(cls) -> FloatArray:
        """Parameters of the identity relationship, shape ``param_shape``."""
        raise TypeError(f"{cls.__name__} does not define identity_params()")

    @classmethod
    def compose_params(cls, a: FloatArray, b: FloatArray) -> FloatArray:
        """Parameters of ``a @ b``; broadcast over leading batch axes."""
        raise TypeError(f"{cls.__name__} does not define compose_params()")

    @classmethod
    def inverse_params(cls, a: FloatArray) -> FloatArray:
        """Parameters of ``a.inv()``; NaN where the inverse is unknown."""
        raise TypeError(f"{cls.__name__} does not define inverse_params()")

    # ------------------------------------------------------------------ derived (may override)
    @classmethod
    def check_params(cls, p: FloatArray) -> FloatArray:
        """Validate (and possibly normalize) parameters from a public constructor."""
        return p

    @classmethod
    def perturb(cls, p: FloatArray, delta: FloatArray) -> FloatArray:
        """Apply a tangent perturbation ``delta`` (..., dof) to parameters ``p``."""
        size = int(np.prod(cls.param_shape))
        if size != cls.dof:
            raise TypeError(
                f"{cls.__name__}: the default chart adds delta to the parameters, which needs "
                f"prod(param_shape) == dof ({size} != {cls.dof}); define perturb() and difference()"
            )
        out: FloatArray = p + delta.reshape(delta.shape[:-1] + cls.param_shape)
        return out

    @classmethod
    def difference(cls, p: FloatArray, q: FloatArray) -> FloatArray:
        """The tangent ``delta`` with ``perturb(p, delta) == q``."""
        k = len(cls.param_shape)
        d = q - p
        out: FloatArray = d.reshape(d.shape[: d.ndim - k] + (cls.dof,))
        return out

    @classmethod
    def compose_jacobians(cls, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(d(a@b)/da, d(a@b)/db)``, each (..., dof, dof), in the chart of perturb()."""
        batch = np.broadcast_shapes(
            a.shape[: a.ndim - len(cls.param_shape)], b.shape[: b.ndim - len(cls.param_shape)]
        )
        ja = _numeric_jacobian(cls, lambda x, y: cls.compose_params(x, y), a, b)
        jb = _numeric_jacobian(cls, lambda x, y: cls.compose_params(y, x), b, a)
        n = cls.dof
        return np.broadcast_to(ja, batch + (n, n)), np.broadcast_to(jb, batch + (n, n))

    @classmethod
    def inverse_jacobian(cls, a: FloatArray) -> FloatArray:
        """``d(a.inv())/da``, (..., dof, dof), in the chart of perturb()."""
        return _numeric_jacobian(cls, lambda x: cls.inverse_params(x), a)

    @classmethod
    def interpolate_params(cls, a: FloatArray, b: FloatArray, s: FloatArray) -> FloatArray:
        """Parameters a fraction ``s`` (...) of the way from ``a`` to ``b``."""
        w = s.reshape(s.shape + (1,) * len(cls.param_shape))
        out: FloatArray = a + w * (b - a)
        return out

    @classmethod
    def interpolation_derivative(
        cls, a: FloatArray, b: FloatArray, s: FloatArray, dt: FloatArray
    ) -> FloatArray:
        """Tangent rate of ``interpolate_params(a, b, s)`` for samples ``dt`` seconds apart
        (default: central differences of the interpolant in the chart)."""
        h = 1e-6
        p = cls.interpolate_params(a, b, s)
        fwd = cls.difference(p, cls.interpolate_params(a, b, s + h))
        bwd = cls.difference(p, cls.interpolate_params(a, b, s - h))
        out: FloatArray = (fwd - bwd) / (2 * h * dt[..., None])
        return out

    @classmethod
    def interval_data(cls, a: FloatArray, b: FloatArray) -> FloatArray | None:
        """Data about the interval between consecutive samples that interpolation reuses (computed
        once per interval by sampled timelines); default None."""
        return None

    @classmethod
    def interpolate_interval(
        cls,
        a: FloatArray,
        b: FloatArray,
        data: FloatArray | None,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """``(params, tangent rate)`` of the linear interpolant at fraction ``s``."""
        return cls.interpolate_params(a, b, s), cls.interpolation_derivative(a, b, s, dt)

    @classmethod
    def interpolate_many(cls, parts: list[tuple[Any, ...]]) -> list[tuple[FloatArray, Any]]:
        """``interpolate_interval`` for several independent intervals (one per edge of a path, at
        one time): ``parts`` are ``(a, b, data, s, dt)``. Types override it to vectorize across
        the edges; the results must equal one ``interpolate_interval`` per part exactly."""
        return [cls.interpolate_interval(a, b, data, s, dt) for a, b, data, s, dt in parts]

    @classmethod
    def transport(cls, before: FloatArray, factor: FloatArray, v: FloatArray) -> FloatArray:
        """``Jb v``: how a tangent vector ``v`` of ``factor`` moves ``before @ factor``."""
        return _mv(cls.compose_jacobians(before, factor)[1], v)

    @classmethod
    def transport_inverse(cls, a: FloatArray, v: FloatArray) -> FloatArray:
        """``Ji v``: how a tangent vector ``v`` of ``a`` moves ``a.inv()``."""
        return _mv(cls.inverse_jacobian(a), v)

    #: True when d(a @ b)/da is the identity (left-perturbation Lie groups, additive types):
    #: derivations then transport rates with ``transport`` alone.
    left_jacobian_is_identity: ClassVar[bool] = False

    @classmethod
    def hermite_params(
        cls,
        a: FloatArray,
        b: FloatArray,
        ra: FloatArray,
        rb: FloatArray,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Cubic Hermite interpolation between samples with tangent rates ``ra``, ``rb``:
        ``(params, tangent rate)`` at fraction ``s``. The default works in the additive chart."""
        size = int(np.prod(cls.param_shape))
        if size != cls.dof:
            raise TypeError(f"{cls.__name__} does not define hermite_params()")
        k = len(cls.param_shape)
        fa = a.reshape(a.shape[: a.ndim - k] + (size,))
        fb = b.reshape(b.shape[: b.ndim - k] + (size,))
        val, der = hermite(fa, fb, ra, rb, s, dt)
        return val.reshape(val.shape[:-1] + cls.param_shape), der

    # ------------------------------------------------------------------ domain defaults
    #: How a sampled timeline interpolates values of this type unless told otherwise:
    #: ``"linear"`` (``interpolate_params``: linear, slerp for rotations) or ``"hold"`` (the
    #: latest sample until the next one; for types whose values do not blend, such as links).
    default_interpolation: ClassVar[str] = "linear"

    @classmethod
    def default_utility(cls, value: Relationship) -> FloatArray:
        """The default arbitration utility of a derived value, per time (batch shape; higher is
        better; ``-inf`` where unknown). The base: *most certain*, minus the covariance trace."""
        if value._cov is None:
            u: FloatArray = np.zeros(value.shape)
        else:
            u = -np.trace(value._cov, axis1=-2, axis2=-1)
        out: FloatArray = np.where(value.known, u, -np.inf)
        return out

    #: A line saying what ``default_utility`` prefers, for docs and ``explain()``.
    default_utility_doc: ClassVar[str] = "most certain (smallest covariance trace)"

    @classmethod
    def uncertainty_terms(
        cls, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """The uncertainty of one value (``params`` of shape ``param_shape``, ``covariance``
        (dof, dof)) as ``(quantity, standard deviation, unit)`` in the type's own units, for
        budgets, ``explain()`` and reprs. The base: one entry per tangent coordinate, unitless."""
        var = np.clip(np.diagonal(np.asarray(covariance, dtype=np.float64)), 0.0, None)
        return [(f"xi[{i}]", float(np.sqrt(v)), "") for i, v in enumerate(var)]

    # ------------------------------------------------------------------ construction
    def __init__(self, params: Any, covariance: Any = None, derivative: Any = None) -> None:
        cls = type(self)
        p = as_float_array(params, f"{cls.__name__} parameters")
        batch = check_trailing(p, cls.param_shape, f"{cls.__name__} parameters")
        check_finite(p, f"{cls.__name__} parameters")
        p = np.array(cls.check_params(p), dtype=np.float64)
        cov = check_covariance(covariance, cls.dof, batch, f"{cls.__name__} covariance")
        self._params = readonly(p)
        self._cov = None if cov is None else readonly(cov)
        self._known = True
        self._rate = check_rate(derivative, cls.dof, batch, f"{cls.__name__} derivative")

    @classmethod
    def _new(
        cls: type[R],
        params: FloatArray,
        cov: FloatArray | None,
        known: bool = True,
        rate: FloatArray | Callable[[], FloatArray] | None = None,
    ) -> R:
        """Unchecked fast constructor for internal use. ``rate`` may be a zero-argument
        function: the rate is then computed only if it is read."""
        obj = object.__new__(cls)
        params.flags.writeable = False
        if cov is not None:
            cov.flags.writeable = False
        if isinstance(rate, np.ndarray):
            rate.flags.writeable = False
        obj._params = params
        obj._cov = cov
        obj._known = known
        obj._rate_src = rate
        return obj

    @classmethod
    def from_params(
        cls: type[R], params: Any, covariance: Any = None, derivative: Any = None
    ) -> R:
        """Build from parameters (validated)."""
        obj = object.__new__(cls)
        Relationship.__init__(obj, params, covariance, derivative)
        return obj

    @classmethod
    def identity(cls: type[R], shape: tuple[int, ...] = ()) -> R:
        """The identity relationship (exactly known), broadcast to batch ``shape``."""
        p = np.array(np.broadcast_to(cls.identity_params(), tuple(shape) + cls.param_shape))
        return cls._new(p, None)

    @classmethod
    def unknown(cls: type[R], shape: tuple[int, ...] = ()) -> R:
        """A relationship about which nothing is known (NaN parameters, ``known == False``)."""
        p = np.full(tuple(shape) + cls.param_shape, np.nan)
        c = np.full(tuple(shape) + (cls.dof, cls.dof), np.nan)
        return cls._new(p, c, known=False)

    # ------------------------------------------------------------------ readers
    @property
    def params(self) -> FloatArray:
        """The parameter array, shape ``shape + param_shape`` (read-only)."""
        return self._params

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape."""
        return tuple(self._params.shape[: self._params.ndim - len(self.param_shape)])

    @property
    def single(self) -> bool:
        """True for a single value (batch shape ``()``)."""
        return self.shape == ()

    def __len__(self) -> int:
        if self.single:
            raise TypeError(f"a single {type(self).__name__} has no len()")
        return self.shape[0]

    @property
    def known(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """Boolean array (batch shape): False where the value is unknown."""
        if self._known:
            return np.ones(self.shape, dtype=bool)
        axes = tuple(range(-len(self.param_shape), 0))
        out: np.ndarray[Any, np.dtype[np.bool_]] = ~np.any(np.isnan(self._params), axis=axes)
        return out

    @property
    def is_known(self) -> bool:
        """True when every value of the batch is known."""
        return bool(self._known or np.all(self.known))

    @property
    def covariance(self) -> FloatArray:
        """Covariance over the tangent space, shape ``shape + (dof, dof)`` (NaN where unknown)."""
        if self._cov is None:
            c = np.zeros(self.shape + (self.dof, self.dof))
            if not self._known:
                c[~self.known] = np.nan
            return readonly(c)
        return self._cov

    @property
    def has_covariance(self) -> bool:
        """False when the value is exactly known (zero covariance)."""
        return self._cov is not None

    @property
    def derivative(self) -> FloatArray | None:
        """Time derivative (rate) as a tangent vector (..., dof) in the covariance's chart, or
        None when the rate is not tracked."""
        return self._rate

    @property
    def has_derivative(self) -> bool:
        return self._rate_src is not None

    def with_derivative(self: R, rate: Any) -> R:
        """The same value with a (validated) tangent rate (..., dof); None drops the rate."""
        r = check_rate(rate, self.dof, self.shape, f"{type(self).__name__} derivative")
        return type(self)._new(self._params, self._cov, self._known, r)

    def __getitem__(self: R, index: Any) -> R:
        if self.single:
            raise TypeError(f"a single {type(self).__name__} cannot be indexed")
        p = np.array(self._params[index])
        c = None if self._cov is None else np.array(self._cov[index])
        r = None if self._rate is None else np.array(self._rate[index])
        if p.ndim < len(self.param_shape):
            raise IndexError("index must select along the batch axes only")
        return type(self)._new(p, c, self._known, r)

    @classmethod
    def stack(cls: type[R], values: list[R]) -> R:
        """Stack single values (or batches of one shape) along a new leading axis."""
        if not values:
            raise ValueError("stack() needs at least one value")
        for v in values:
            if type(v) is not cls:
                raise TypeError(f"stack(): expected {cls.__name__} values, got {type(v).__name__}")
        p = np.stack([v._params for v in values])
        if all(v._cov is None for v in values):
            c = None
        else:
            c = np.stack([v.covariance for v in values])
        rates = [v._rate for v in values]
        r = None if any(x is None for x in rates) else np.stack(rates)  # type: ignore[arg-type]
        return cls._new(p, c, all(v._known for v in values), r)

    def broadcast_to(self: R, shape: tuple[int, ...]) -> R:
        """The same value repeated to batch ``shape``."""
        shape = tuple(shape)
        p = np.array(np.broadcast_to(self._params, shape + self.param_shape))
        c = (
            None
            if self._cov is None
            else np.array(np.broadcast_to(self._cov, shape + (self.dof, self.dof)))
        )
        r = (
            None
            if self._rate is None
            else np.array(np.broadcast_to(self._rate, shape + (self.dof,)))
        )
        return type(self)._new(p, c, self._known, r)

    def with_covariance(self: R, covariance: Any) -> R:
        """The same value with another (validated) covariance."""
        name = f"{type(self).__name__} covariance"
        cov = check_covariance(covariance, self.dof, self.shape, name)
        return type(self)._new(self._params.copy(), cov, self._known, self._rate)

    # ------------------------------------------------------------------ algebra
    def __matmul__(self: R, other: object) -> R:
        if type(other) is not type(self):
            return NotImplemented
        assert isinstance(other, Relationship)
        broadcast_batch(self.shape, other.shape, f"{type(self).__name__} @ {type(other).__name__}")
        cls = type(self)
        p = cls.compose_params(self._params, other._params)
        known = self._known and other._known
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        with_rate = self._rate_src is not None and other._rate_src is not None
        if self._cov is not None or other._cov is not None or with_rate:
            ja, jb = cls.compose_jacobians(self._params, other._params)
            if self._cov is not None or other._cov is not None:
                cov = np.zeros(p.shape[: p.ndim - len(cls.param_shape)] + (cls.dof, cls.dof))
                if self._cov is not None:
                    cov = cov + ja @ self._cov @ np.swapaxes(ja, -1, -2)
                if other._cov is not None:
                    cov = cov + jb @ other._cov @ np.swapaxes(jb, -1, -2)
            if with_rate:
                assert self._rate is not None and other._rate is not None
                rate = _mv(ja, self._rate) + _mv(jb, other._rate)
        out = cls._new(p, cov, known, rate)
        if not known:
            out = out._mark_unknown(~self.known | ~other.known)
        return out

    def inv(self: R) -> R:
        """The inverse relationship: ``R_A_B.inv()`` is ``R_B_A``."""
        cls = type(self)
        p = cls.inverse_params(self._params)
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        if self._cov is not None or self._rate_src is not None:
            j = cls.inverse_jacobian(self._params)
            if self._cov is not None:
                cov = j @ self._cov @ np.swapaxes(j, -1, -2)
            if self._rate is not None:
                rate = _mv(j, self._rate)
        out = cls._new(p, cov, self._known and not np.any(np.isnan(p)), rate)
        if not out._known:
            out = out._mark_unknown(~out.known)
        return out

    def _mark_unknown(self: R, mask: np.ndarray[Any, np.dtype[np.bool_]]) -> R:
        """Make parameters and covariance NaN where ``mask`` (batch shape) is True."""
        mask = np.broadcast_to(mask, self.shape)
        if not np.any(mask):
            return type(self)._new(self._params, self._cov, True, self._rate)
        p = np.array(self._params)
        p[mask] = np.nan
        c = np.array(self.covariance if self._cov is None else self._cov)
        c[mask] = np.nan
        r = None
        if self._rate is not None:
            r = np.array(self._rate)
            r[mask] = np.nan
        return type(self)._new(p, c, False, r)

    def allclose(self, other: Relationship, atol: float = 1e-9, rtol: float = 0.0) -> bool:
        """True when parameters (and covariances) agree within tolerances."""
        if type(other) is not type(self):
            return False
        if not np.allclose(self._params, other._params, atol=atol, rtol=rtol, equal_nan=True):
            return False
        return bool(
            np.allclose(self.covariance, other.covariance, atol=atol, rtol=rtol, equal_nan=True)
        )

    def __repr__(self) -> str:
        shape = "" if self.single else f", shape={fmt_shape(self.shape)}"
        return f"{type(self).__name__}({self._repr_body()}{shape})"

    def _repr_body(self) -> str:
        with np.printoptions(precision=6, suppress=True, threshold=20):
            return np.array2string(self._params, separator=", ").replace("\n", "")


def hermite(
    p0: FloatArray, p1: FloatArray, v0: FloatArray, v1: FloatArray, s: FloatArray, dt: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Cubic Hermite on vectors (..., n): value and time derivative at fraction ``s`` of an
    interval of ``dt`` seconds, with end values p0, p1 and end time-derivatives v0, v1."""
    w = s[..., None]
    h = dt[..., None]
    h00 = 2 * w**3 - 3 * w**2 + 1
    h10 = w**3 - 2 * w**2 + w
    h01 = -2 * w**3 + 3 * w**2
    h11 = w**3 - w**2
    d00 = 6 * w**2 - 6 * w
    d10 = 3 * w**2 - 4 * w + 1
    d01 = -6 * w**2 + 6 * w
    d11 = 3 * w**2 - 2 * w
    val = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    der = (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1
    return val, der


def _mv(m: FloatArray, v: FloatArray) -> FloatArray:
    """Batched matrix-vector product (..., n, n) x (..., n)."""
    out: FloatArray = (m @ v[..., None])[..., 0]
    return out


def _numeric_jacobian(
    cls: type[Relationship],
    f: Callable[..., FloatArray],
    x: FloatArray,
    *others: FloatArray,
) -> FloatArray:
    """Central-difference Jacobian of ``f(x, *others)`` with respect to ``x``, in the chart of
    ``cls``; (..., dof, dof)."""
    k = len(cls.param_shape)
    n = cls.dof
    h = NUMERIC_STEP
    y0 = f(x, *others)
    xe = np.expand_dims(x, x.ndim - k)  # (..., 1, *P)
    oe = [np.expand_dims(o, o.ndim - k) for o in others]
    eye = np.eye(n)
    xp = cls.perturb(xe, h * eye)  # (..., n, *P)
    xm = cls.perturb(xe, -h * eye)
    y0e = np.expand_dims(y0, y0.ndim - k)
    dp = cls.difference(y0e, f(xp, *oe))  # (..., n_in, n_out)
    dm = cls.difference(y0e, f(xm, *oe))
    j: FloatArray = np.swapaxes((dp - dm) / (2 * h), -1, -2)
    return j
