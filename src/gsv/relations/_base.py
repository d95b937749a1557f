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

Non-finite results. A value is finite or explicitly unknown, never *known* and non-finite: where
``@`` or ``.inv()`` of finite operands gives inf or NaN (an overflow: translations near 1e308,
variances beyond float range, a Gain beyond ±3083 dB) gsv raises ``NonFiniteError``; where a user
type's ``compose_params`` returns NaN or inf for finite operands it raises ``CallbackError``. NaN
from ``inverse_params`` is the type saying "no inverse" and gives an unknown value, as does any
composition with an unknown value.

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

import contextlib
import math
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    BatchShapeError,
    CallbackError,
    IndexOutOfRangeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    NonFiniteError,
)
from ._checks import (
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
    #: not an array: numpy defers to us, so ``ndarray @ value`` raises TypeError like any
    #: foreign operand instead of numpy's own errors
    __array_ufunc__ = None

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

    #: True for a relationship type whose core (identity, compose, inverse or their Jacobians)
    #: comes from user code, outside gsv: what those hooks return is then validated on every
    #: public ``@``, ``.inv()`` and ``identity()``, and by the ``_checked_*`` class methods the
    #: graph layer calls. gsv's own types skip the checks (their hot path stays bare).
    _user_type: ClassVar[bool] = False

    #: Largest finite magnitude of a parameter (``Gain``: ln of the largest float, beyond which
    #: its linear ratio overflows); results beyond it count as non-finite.
    _param_bound: ClassVar[float] = np.inf

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        hooks = ("identity_params", "compose_params", "inverse_params", "compose_jacobians",
                 "inverse_jacobian")
        cls._user_type = any(
            not _owner(cls, h).__module__.startswith("gsv.") for h in hooks
        )

    # ------------------------------------------------------------------ checked core
    @classmethod
    def _checked_identity(cls) -> FloatArray:
        """``identity_params()``, validated for user types (shape ``param_shape``, no NaN)."""
        p = cls.identity_params()
        if not cls._user_type:
            return p
        out = _as_result(cls, "identity_params", p, cls.param_shape)
        if np.any(np.isnan(out)):
            raise CallbackError(
                f"{cls.__name__}.identity_params() returned NaN; the identity must be known"
            )
        return out

    @classmethod
    def _checked_compose(cls, a: FloatArray, b: FloatArray) -> FloatArray:
        """``compose_params(a, b)``, validated for user types: the broadcast batch shape plus
        ``param_shape``, and finite wherever both operands are (NaN only where one is unknown)."""
        p = cls.compose_params(a, b)
        if not cls._user_type:
            return p
        k = len(cls.param_shape)
        batch = np.broadcast_shapes(a.shape[: a.ndim - k], b.shape[: b.ndim - k])
        out = _as_result(cls, "compose_params", p, batch + cls.param_shape)
        bad = _nonfinite_rows(out, k) & _finite_rows(a, k) & _finite_rows(b, k)
        if np.any(bad):
            raise CallbackError(
                f"{cls.__name__}.compose_params() returned NaN or inf for finite operands"
                f"{_where(bad)}; a composition of known values must be finite"
            )
        return out

    @classmethod
    def _checked_inverse(cls, a: FloatArray) -> FloatArray:
        """``inverse_params(a)``, validated for user types: ``a``'s shape; NaN means unknown,
        inf where ``a`` is finite is refused."""
        p = cls.inverse_params(a)
        if not cls._user_type:
            return p
        k = len(cls.param_shape)
        out = _as_result(cls, "inverse_params", p, a.shape)
        bad = np.any(np.isinf(out), axis=tuple(range(out.ndim - k, out.ndim))) & _finite_rows(
            a, k
        )
        if np.any(bad):
            raise CallbackError(
                f"{cls.__name__}.inverse_params() returned inf for a finite value{_where(bad)}; "
                "return NaN where the inverse is unknown"
            )
        return out

    @classmethod
    def _checked_compose_jacobians(
        cls, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``compose_jacobians(a, b)``, validated for user types: each (batch, dof, dof)."""
        ja, jb = cls.compose_jacobians(a, b)
        if not cls._user_type:
            return ja, jb
        k = len(cls.param_shape)
        batch = np.broadcast_shapes(a.shape[: a.ndim - k], b.shape[: b.ndim - k])
        shape = batch + (cls.dof, cls.dof)
        return (_as_result(cls, "compose_jacobians", ja, shape, broadcast=True),
                _as_result(cls, "compose_jacobians", jb, shape, broadcast=True))

    @classmethod
    def _checked_inverse_jacobian(cls, a: FloatArray) -> FloatArray:
        """``inverse_jacobian(a)``, validated for user types: (batch, dof, dof)."""
        j = cls.inverse_jacobian(a)
        if not cls._user_type:
            return j
        k = len(cls.param_shape)
        shape = a.shape[: a.ndim - k] + (cls.dof, cls.dof)
        return _as_result(cls, "inverse_jacobian", j, shape, broadcast=True)

    @classmethod
    def _require_finite(
        cls, params: FloatArray, covariance: FloatArray | None, *operands: Relationship,
        op: str = "@",
    ) -> None:
        """Raise NonFiniteError (CallbackError for a user type's parameters) where a result
        computed from ``operands`` holds inf or NaN although the operands are finite there: a
        value is finite or explicitly unknown, never known and non-finite. ``op`` names the
        operation in the message ("@", ".inv()", or e.g. "derivation D→C→B"); the graph layer
        calls this on derived values. Cheap when everything is finite (one sum per array)."""
        with np.errstate(over="ignore", invalid="ignore"):
            if not _quick_finite(cls, params, covariance):
                _check_finite_result(cls, op, params, covariance, *operands)

    # ------------------------------------------------------------------ core (subclass supplies)
    @classmethod
    def identity_params(cls) -> FloatArray:
        """Parameters of the identity relationship, shape ``param_shape``."""
        raise ArgumentTypeError(
            f"{cls.__name__} does not define identity_params(), part of the core every "
            "relationship type supplies (see gsv.Relationship)"
        )

    @classmethod
    def compose_params(cls, a: FloatArray, b: FloatArray) -> FloatArray:
        """Parameters of ``a @ b``; broadcast over leading batch axes."""
        raise ArgumentTypeError(
            f"{cls.__name__} does not define compose_params(), part of the core every relationship "
            "type supplies (see gsv.Relationship)"
        )

    @classmethod
    def inverse_params(cls, a: FloatArray) -> FloatArray:
        """Parameters of ``a.inv()``; NaN where the inverse is unknown."""
        raise ArgumentTypeError(
            f"{cls.__name__} does not define inverse_params(), part of the core every relationship "
            "type supplies (see gsv.Relationship)"
        )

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
            raise ArgumentTypeError(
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
            raise InvalidArgumentError(
                f"{cls.__name__} does not support Hermite interpolation: it defines no "
                "hermite_params() and its parameters are not its tangent space "
                f"(prod(param_shape) = {size} != dof = {cls.dof}); use 'linear' or 'hold'"
            )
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
        shp = _check_shape_arg(shape, f"{cls.__name__}.identity")
        p = np.array(np.broadcast_to(cls._checked_identity(), shp + cls.param_shape))
        return cls._new(p, None)

    @classmethod
    def unknown(cls: type[R], shape: tuple[int, ...] = ()) -> R:
        """A relationship about which nothing is known (NaN parameters, ``known == False``)."""
        shp = _check_shape_arg(shape, f"{cls.__name__}.unknown")
        p = np.full(shp + cls.param_shape, np.nan)
        c = np.full(shp + (cls.dof, cls.dof), np.nan)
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
            raise ArgumentTypeError(
                f"a single {type(self).__name__} has no len(); only a batch (shape (n, ...)) has"
            )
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
        """Index along the batch axes only (integers, slices, boolean or integer arrays)."""
        name = type(self).__name__
        if self.single:
            raise ArgumentTypeError(f"a single {name} cannot be indexed; only a batch can")
        shape = self.shape
        idx = _batch_index(index, len(shape), name, shape)
        try:
            p = np.array(self._params[idx])
            c = None if self._cov is None else np.array(self._cov[idx])
            r = None if self._rate is None else np.array(self._rate[idx])
        except IndexError as exc:
            raise IndexOutOfRangeError(
                f"{name} index {index!r} does not fit the batch shape {fmt_shape(shape)}: {exc}"
            ) from None
        except (TypeError, ValueError) as exc:
            raise ArgumentTypeError(
                f"{name} index must be integers, slices or arrays along the batch axes "
                f"{fmt_shape(shape)}; got {index!r}: {exc}"
            ) from None
        return type(self)._new(p, c, self._known, r)

    @classmethod
    def stack(cls: type[R], values: Any) -> R:
        """Stack values of one type and batch shape along a new leading axis.
        ``Relationship.stack`` takes the type of the first value."""
        try:
            items = list(values)
        except TypeError:
            raise ArgumentTypeError(
                f"stack() needs a list of relationship values; got {type(values).__name__}"
            ) from None
        if not items:
            raise InvalidArgumentError("stack() needs at least one value; got an empty list")
        kind: type[R] = type(items[0]) if cls is Relationship else cls
        for i, v in enumerate(items):
            if not isinstance(v, Relationship):
                raise ArgumentTypeError(
                    f"stack(): item {i} is {_a(type(v).__name__)}, not {_a(kind.__name__)}"
                )
            if type(v) is not kind:
                raise InvalidRelationshipError(
                    f"stack(): expected {kind.__name__} values, item {i} is "
                    f"{_a(type(v).__name__)}"
                )
        shapes = {v.shape for v in items}
        if len(shapes) > 1:
            raise BatchShapeError(
                "stack(): every value must have the same batch shape; got "
                + ", ".join(sorted(fmt_shape(x) for x in shapes))
            )
        p = np.stack([v._params for v in items])
        covs = None if all(v._cov is None for v in items) else [v.covariance for v in items]
        c = None if covs is None else np.stack(covs)
        rates = [v._rate for v in items]
        r = None if any(x is None for x in rates) else np.stack(rates)
        out = kind._new(p, c, all(v._known for v in items), r)
        if not out._known:
            out = out._mark_unknown(~out.known)
        return out

    def broadcast_to(self: R, shape: Any) -> R:
        """The same value repeated to batch ``shape``."""
        shape = _check_shape_arg(shape, f"{type(self).__name__}.broadcast_to")
        try:
            np.broadcast_shapes(self.shape, shape)
            p = np.array(np.broadcast_to(self._params, shape + self.param_shape))
        except ValueError:
            raise BatchShapeError(
                f"{type(self).__name__}.broadcast_to: batch shape {fmt_shape(self.shape)} "
                f"cannot be broadcast to {fmt_shape(shape)}"
            ) from None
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
            if isinstance(other, Relationship):
                raise InvalidRelationshipError(
                    f"cannot compose {_a(type(self).__name__)} with {_a(type(other).__name__)}: "
                    "both operands of @ must be of the same relationship type"
                )
            return NotImplemented
        broadcast_batch(self.shape, other.shape, f"{type(self).__name__} @ {type(other).__name__}")
        cls = type(self)
        with np.errstate(over="ignore", invalid="ignore"):
            p, cov, rate = self._compose_with(other)
            if not _quick_finite(cls, p, cov):
                _check_finite_result(cls, "@", p, cov, self, other)
        known = self._known and other._known
        out = cls._new(p, cov, known, rate)
        if not known:
            out = out._mark_unknown(~self.known | ~other.known)
        return out

    def _compose_with(
        self, other: Relationship
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        cls = type(self)
        p = cls._checked_compose(self._params, other._params)
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        with_rate = self._rate_src is not None and other._rate_src is not None
        if self._cov is not None or other._cov is not None or with_rate:
            ja, jb = cls._checked_compose_jacobians(self._params, other._params)
            if self._cov is not None or other._cov is not None:
                cov = np.zeros(p.shape[: p.ndim - len(cls.param_shape)] + (cls.dof, cls.dof))
                if self._cov is not None:
                    cov = cov + ja @ self._cov @ np.swapaxes(ja, -1, -2)
                if other._cov is not None:
                    cov = cov + jb @ other._cov @ np.swapaxes(jb, -1, -2)
            if with_rate:
                assert self._rate is not None and other._rate is not None
                rate = _mv(ja, self._rate) + _mv(jb, other._rate)
        return p, cov, rate

    def inv(self: R) -> R:
        """The inverse relationship: ``R_A_B.inv()`` is ``R_B_A``."""
        cls = type(self)
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        with np.errstate(over="ignore", invalid="ignore"):
            p = cls._checked_inverse(self._params)
            if self._cov is not None or self._rate_src is not None:
                j = cls._checked_inverse_jacobian(self._params)
                if self._cov is not None:
                    cov = j @ self._cov @ np.swapaxes(j, -1, -2)
                if self._rate is not None:
                    rate = _mv(j, self._rate)
            if not _quick_finite(cls, p, cov):
                _check_finite_result(cls, ".inv()", p, cov, self)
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
        for tol, name in ((atol, "atol"), (rtol, "rtol")):
            if isinstance(tol, bool) or not isinstance(tol, int | float | np.integer | np.floating):
                raise ArgumentTypeError(f"allclose(): {name} must be a number; got {tol!r}")
            if not tol >= 0:
                raise InvalidArgumentError(f"allclose(): {name} must be >= 0; got {tol!r}")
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


def _a(name: str) -> str:
    return ("an " if name[:1].upper() in "AEIOU" else "a ") + name


def _owner(cls: type, name: str) -> type:
    """The class of ``cls``'s MRO that defines attribute ``name``."""
    for k in cls.__mro__:
        if name in k.__dict__:
            return k
    return cls


def _as_result(
    cls: type[Relationship], hook: str, value: Any, shape: tuple[int, ...], broadcast: bool = False
) -> FloatArray:
    """A user hook's result as a float64 array of ``shape`` (CallbackError otherwise)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CallbackError(
            f"{cls.__name__}.{hook}() must return an array of numbers; got "
            f"{type(value).__name__}"
        ) from None
    if broadcast and arr.shape != shape:
        with contextlib.suppress(ValueError):
            arr = np.broadcast_to(arr, shape)
    if arr.shape != shape:
        raise CallbackError(
            f"{cls.__name__}.{hook}() returned shape {fmt_shape(arr.shape)}; expected "
            f"{fmt_shape(shape)} (batch shape plus "
            + (f"param_shape {fmt_shape(cls.param_shape)})" if not broadcast
               else f"(dof, dof) = ({cls.dof}, {cls.dof}))")
        )
    return arr


def _finite_rows(x: FloatArray, k: int) -> np.ndarray[Any, np.dtype[np.bool_]]:
    """Per batch element: True where all of the trailing ``k`` axes are finite."""
    out: np.ndarray[Any, np.dtype[np.bool_]] = np.all(
        np.isfinite(x), axis=tuple(range(x.ndim - k, x.ndim))
    )
    return out


def _nonfinite_rows(x: FloatArray, k: int) -> np.ndarray[Any, np.dtype[np.bool_]]:
    return ~_finite_rows(x, k)


def _where(mask: np.ndarray[Any, np.dtype[np.bool_]]) -> str:
    if mask.ndim == 0:
        return ""
    return f" (first at batch index {tuple(int(i) for i in np.argwhere(mask)[0])})"


def _quick_finite(cls: type[Relationship], p: FloatArray, cov: FloatArray | None) -> bool:
    """True when the result is certainly finite (and within the type's bound): one sum per
    array (call under ``np.errstate(invalid="ignore")``: a sum of +inf and -inf is NaN). A
    false alarm (finite entries whose sum overflows) only costs the exact check."""
    total = float(p.sum()) if cov is None else float(p.sum()) + float(cov.sum())
    if not math.isfinite(total):
        return False
    bound = cls._param_bound
    return bound == math.inf or float(np.max(np.abs(p), initial=0.0)) <= bound


def _check_finite_result(
    cls: type[Relationship],
    op: str,
    p: FloatArray,
    cov: FloatArray | None,
    *operands: Relationship,
) -> None:
    """A value is finite, or explicitly unknown, never a known value holding inf or NaN.

    Raise where the result of ``op`` is not finite although every operand is finite there
    (an overflow, or a user hook returning NaN); NaN parameters from ``.inv()`` mean unknown
    (the type's own statement) and pass. Callers take :func:`_quick_finite` first."""
    bound = cls._param_bound
    k = len(cls.param_shape)
    batch = p.shape[: p.ndim - k]
    ok_in = np.ones(batch, dtype=bool)
    for o in operands:
        ok_in &= np.broadcast_to(_finite_rows(o._params, k), batch)
        if o._cov is not None:
            ok_in &= np.broadcast_to(_finite_rows(o._cov, 2), batch)
    axes = tuple(range(p.ndim - k, p.ndim))
    p_bad = _nonfinite_rows(p, k)
    if bound != np.inf:
        p_bad = p_bad | np.any(np.abs(p) > bound, axis=axes)
    if op == ".inv()":
        p_bad = np.any(np.isinf(p), axis=tuple(range(p.ndim - k, p.ndim)))
    unknown_out = np.any(np.isnan(p), axis=tuple(range(p.ndim - k, p.ndim)))
    c_bad = (np.zeros(batch, dtype=bool) if cov is None
             else _nonfinite_rows(cov, 2) & ~unknown_out)
    bad = (p_bad | c_bad) & ok_in
    if not np.any(bad):
        return
    if op == "@":
        names = " @ ".join(type(o).__name__ for o in operands)
    elif op == ".inv()":
        names = f"{cls.__name__}.inv()"
    else:
        names = op
    if cls._user_type and np.any(p_bad & ok_in):
        hook = "compose_params" if op == "@" else "inverse_params"
        raise CallbackError(
            f"{cls.__name__}.{hook}() returned a non-finite value for finite operands"
            f"{_where(bad)}"
        )
    what = "parameters are" if np.any(p_bad & ok_in) else "covariance is"
    raise NonFiniteError(
        f"{names} overflowed: the result's {what} not finite{_where(bad)} although the "
        "operands are; a known value must be finite (rescale the units, e.g. metres to "
        "kilometres, or state the relationship as unknown)"
    )


def _batch_index(index: Any, ndim: int, name: str, shape: tuple[int, ...]) -> Any:
    """``index`` as a tuple that consumes batch axes only: an Ellipsis expands over the batch
    axes (not the parameter axes); more indices than batch axes are refused."""
    idx = index if isinstance(index, tuple) else (index,)

    def consumed(i: Any) -> int:
        if i is None or i is Ellipsis or isinstance(i, bool):
            return 0
        if isinstance(i, np.ndarray | list) and np.asarray(i).dtype == bool:
            return int(np.asarray(i).ndim)
        return 1

    used = sum(consumed(i) for i in idx)
    n_ell = sum(1 for i in idx if i is Ellipsis)
    if n_ell > 1:
        raise IndexOutOfRangeError(f"{name} index {index!r} has more than one Ellipsis")
    if used > ndim:
        raise IndexOutOfRangeError(
            f"{name} index {index!r} does not fit the batch shape {fmt_shape(shape)}: too many "
            f"indices ({used} for {ndim} batch axes; parameters cannot be indexed)"
        )
    if n_ell:
        pos = next(k for k, i in enumerate(idx) if i is Ellipsis)
        idx = idx[:pos] + (slice(None),) * (ndim - used) + idx[pos + 1 :]
    return idx


def _check_shape_arg(shape: Any, what: str) -> tuple[int, ...]:
    """A batch shape argument: a tuple (or one) of non-negative integers."""
    items = (shape,) if isinstance(shape, int | np.integer) else shape
    try:
        out = tuple(items)
    except TypeError:
        raise ArgumentTypeError(
            f"{what}: shape must be a tuple of non-negative integers; got "
            f"{type(shape).__name__}"
        ) from None
    for n in out:
        if isinstance(n, bool) or not isinstance(n, int | np.integer):
            raise ArgumentTypeError(
                f"{what}: shape must be a tuple of non-negative integers; got {shape!r}"
            )
        if n < 0:
            raise InvalidArgumentError(
                f"{what}: shape must be a tuple of non-negative integers; got {shape!r}"
            )
    return tuple(int(n) for n in out)
