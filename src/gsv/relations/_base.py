"""The base class of every relationship type.

A relationship type is a group: an identity, a composition ``@`` and an inverse ``.inv()``, over
values that carry an uncertainty. It is two classes: this value class (constructors, readers,
``@``, ``.inv()``, indexing) and its *core*, a :class:`~gsv.RelationshipCore` kept as the class
attribute ``core``, which holds the algebra on plain parameter arrays (identity, compose,
inverse, the chart, Jacobians, interpolation, the domain defaults; see ``_core.py``). A new type
subclasses both and declares ``core = MyCore()``. ``param_shape`` and ``dof`` are read on the
value class too (copied from its core when the class is created).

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

import copy
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np

from .._arrays import BoolArray, FloatArray, mv
from ..errors import (
    ArgumentTypeError,
    BatchShapeError,
    IndexOutOfRangeError,
    InvalidArgumentError,
    InvalidRelationshipError,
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
from ._core import (
    AUTHOR_MEMBERS,
    NUMERIC_STEP,
    RelationshipCore,
    check_declaration,
    check_finite_result,
    numeric_jacobian,
    quick_finite,
)

R = TypeVar("R", bound="Relationship")

__all__ = ["NUMERIC_STEP", "Relationship"]


class Relationship:
    """A batch of relationship values R_A_B (the state of B relative to A) with covariance.

    Subclass it, with a :class:`~gsv.RelationshipCore` as ``core``, to add a relationship type;
    see ``examples/pose2d.py`` for a worked type. Compose with ``@`` (``R_A_C = R_A_B @ R_B_C``),
    invert with ``.inv()``. ``@`` treats its two operands as independent; correlated
    relationships are combined by a GSV derivation, which knows their dependencies.
    """

    #: The type's algebra (type-author hooks and gsv's internal protocol); see RelationshipCore.
    core: ClassVar[RelationshipCore[Relationship]] = RelationshipCore()
    #: Shape of one value's parameters and dimension of the tangent space (from the core).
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

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        own = [n for n in AUTHOR_MEMBERS if n in cls.__dict__]
        if own:
            parent = _parent_name(cls)
            base = ("gsv.RelationshipCore" if parent == "gsv.Relationship"
                    else f"type({parent}.core)")
            raise ArgumentTypeError(
                f"{cls.__name__} defines {', '.join(sorted(own))} on the value class; the "
                f"type-author hooks live in the type's core object: define them in a subclass "
                f"of {base} and declare core = {cls.__name__}Core() on {cls.__name__} (see "
                "gsv.RelationshipCore)"
            )
        core = cls.__dict__.get("core")
        if core is None:
            # inherit the parent's core, bound to this class (it makes this class's values)
            core = copy.copy(cls.core)
        elif isinstance(core, type) and issubclass(core, RelationshipCore):
            raise ArgumentTypeError(
                f"{cls.__name__}.core must be a gsv.RelationshipCore instance; got the class "
                f"{core.__name__}: write core = {core.__name__}()"
            )
        elif not isinstance(core, RelationshipCore):
            raise ArgumentTypeError(
                f"{cls.__name__}.core must be a gsv.RelationshipCore instance (e.g. "
                f"core = {cls.__name__}Core()); got {type(core).__name__} {core!r:.60}"
            )
        elif getattr(core, "relation_type", cls) is not cls:
            core = copy.copy(core)  # one core object per value class
        check_declaration(cls, core)  # once per class, before anything is bound
        core._bind(cls)
        cls.core = core
        cls.param_shape = core.param_shape
        cls.dof = core.dof

    # ------------------------------------------------------------------ construction
    def __init__(self, params: Any, covariance: Any = None, derivative: Any = None) -> None:
        cls = type(self)
        p = as_float_array(params, f"{cls.__name__} parameters")
        batch = check_trailing(p, cls.param_shape, f"{cls.__name__} parameters")
        check_finite(p, f"{cls.__name__} parameters")
        p = np.array(cls.core.check_params(p), dtype=np.float64)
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
        params.setflags(write=False)  # as ``flags.writeable = False``, without a flags object
        if cov is not None:
            cov.setflags(write=False)
        if isinstance(rate, np.ndarray):
            rate.setflags(write=False)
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
        p = np.array(np.broadcast_to(cls.core.checked_identity(), shp + cls.param_shape))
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
        p = self._params
        return p.shape[: p.ndim - len(self.param_shape)]  # a slice of a tuple is a tuple

    @property
    def single(self) -> bool:
        """True for a single value (batch shape ``()``)."""
        return self._params.ndim == len(self.param_shape)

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
            if isinstance(other, np.ndarray | np.generic | list | tuple):  # (numpy: "ufuncs")
                raise self._not_a_relationship(other, "right")
            return NotImplemented  # the operator protocol: other types may take it
        broadcast_batch(self.shape, other.shape, f"{type(self).__name__} @ {type(other).__name__}")
        cls = type(self)
        with np.errstate(over="ignore", invalid="ignore"):
            p, cov, rate = self._compose_with(other)
            if not quick_finite(cls.core, p, cov):
                check_finite_result(cls.core, "@", p, cov, self, other)
        known = self._known and other._known
        out = cls._new(p, cov, known, rate)
        if not known:
            out = out._mark_unknown(~self.known | ~other.known)
        return out

    def __rmatmul__(self, other: object) -> Any:
        if isinstance(other, np.ndarray | np.generic | list | tuple):
            raise self._not_a_relationship(other, "left")
        return NotImplemented

    def _not_a_relationship(self, other: object, side: str) -> ArgumentTypeError:
        name = type(self).__name__
        what = (f"an array of shape {other.shape}" if isinstance(other, np.ndarray)
                else f"a {type(other).__name__}")
        hint = (f"; wrap a matrix as {name}.from_matrix(m)" if name == "Transform" else
                f"; wrap parameters as {name}(...)")
        if name == "Transform":
            hint += ", and map points with T.apply(points) (or express a gsv.Point)"
        return ArgumentTypeError(
            f"{name} @ composes with another {name}; the {side} operand is {what}{hint}")

    def _compose_with(
        self, other: Relationship
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        cls = type(self)
        p = cls.core.checked_compose(self._params, other._params)
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        with_rate = self._rate_src is not None and other._rate_src is not None
        if self._cov is not None or other._cov is not None or with_rate:
            ja, jb = cls.core.checked_compose_jacobians(self._params, other._params)
            if self._cov is not None or other._cov is not None:
                cov = np.zeros(p.shape[: p.ndim - len(cls.param_shape)] + (cls.dof, cls.dof))
                if self._cov is not None:
                    cov = cov + ja @ self._cov @ np.swapaxes(ja, -1, -2)
                if other._cov is not None:
                    cov = cov + jb @ other._cov @ np.swapaxes(jb, -1, -2)
            if with_rate:
                assert self._rate is not None and other._rate is not None
                rate = mv(ja, self._rate) + mv(jb, other._rate)
        return p, cov, rate

    def inv(self: R) -> R:
        """The inverse relationship: ``R_A_B.inv()`` is ``R_B_A``."""
        cls = type(self)
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        with np.errstate(over="ignore", invalid="ignore"):
            p = cls.core.checked_inverse(self._params)
            if self._cov is not None or self._rate_src is not None:
                j = cls.core.checked_inverse_jacobian(self._params)
                if self._cov is not None:
                    cov = j @ self._cov @ np.swapaxes(j, -1, -2)
                if self._rate is not None:
                    rate = mv(j, self._rate)
            if not quick_finite(cls.core, p, cov):
                check_finite_result(cls.core, ".inv()", p, cov, self)
        out = cls._new(p, cov, self._known and not np.any(np.isnan(p)), rate)
        if not out._known:
            out = out._mark_unknown(~out.known)
        return out

    def _mark_unknown(self: R, mask: BoolArray) -> R:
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


def _numeric_jacobian(
    kind: Any, f: Callable[..., FloatArray], x: FloatArray, *others: FloatArray
) -> FloatArray:
    """:func:`numeric_jacobian` for a value class or a core (kept for the tests' imports)."""
    core = kind.core if isinstance(kind, type) and issubclass(kind, Relationship) else kind
    return numeric_jacobian(core, f, x, *others)


def _parent_name(cls: type) -> str:
    base = cls.__mro__[1]
    return "gsv." + base.__name__ if base.__module__.startswith("gsv") else base.__name__


def _a(name: str) -> str:
    return ("an " if name[:1].upper() in "AEIOU" else "a ") + name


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


Relationship.core._bind(Relationship)
