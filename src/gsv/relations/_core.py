"""The core of a relationship type: its type-author protocol, in one object per type.

A relationship type is two classes: the *value* class users hold (``gsv.Transform``, a subclass
of :class:`~gsv.Relationship`: constructors, readers, ``@``, ``.inv()``) and its *core*, a
:class:`RelationshipCore` instance kept as the value class's ``core`` attribute (as Sophus and
manif keep a group's algebra apart from its values). The core works on plain parameter arrays
with leading batch axes. A new type supplies only::

    param_shape              shape of one value's parameters, e.g. (4, 4) for Transform
    dof                      dimension of the tangent space the covariance lives in
    identity_params()        parameters of the identity, shape param_shape
    compose_params(a, b)     parameters of a @ b (broadcast over leading axes)
    inverse_params(a)        parameters of a.inv(); NaN where the inverse is unknown

and declares it on its value class::

    class Pose2DCore(gsv.RelationshipCore):
        param_shape = (3,)
        dof = 3
        def identity_params(self): ...
        def compose_params(self, a, b): ...
        def inverse_params(self, a): ...

    class Pose2D(gsv.Relationship):
        core = Pose2DCore()

Everything else is derived here once and may be overridden for speed or exactness:

    check_params(p)          validation for public constructors (raise InvalidValueError)
    perturb(p, delta)        the chart: p "plus" a tangent perturbation delta (default p + delta)
    difference(p, q)         its inverse: the delta with perturb(p, delta) == q (default q - p)
    compose_jacobians(a, b)  d(a @ b)/da, d(a @ b)/db in the chart (default: central differences)
    inverse_jacobian(a)      d(a.inv())/da (default: central differences)
    interpolate_params(a, b, s), interpolation_derivative(a, b, s, dt), interval_data(a, b),
    interpolate_interval(a, b, data, s, dt), interpolate_many(parts), hermite_params(...)
                             how sampled timelines interpolate (default: linear in parameters)
    transport(before, factor, v), transport_inverse(a, v)
                             tangent vectors moved through @ and .inv() (default: Jacobians)
    default_utility(value), default_utility_doc, default_interpolation, uncertainty_terms(p, c)
                             the domain's defaults (most certain, "linear", one term per
                             tangent coordinate)

gsv's own layers call the core through its *internal protocol* (not for type authors):
``new(params, cov, known, rate)`` the unchecked constructor of values, ``mark_unknown``,
``checked_identity()``, ``checked_compose``, ``checked_inverse``, ``checked_compose_jacobians``,
``checked_inverse_jacobian`` (the hooks, validated when the type comes from user code: shape,
finiteness; ``CallbackError`` naming the type and the hook; the built-in types' own hooks,
unchecked), ``require_finite``, and the flags ``user_type``, ``has_interval_data``,
``relation_type`` (the value class the core is bound to). The fields of values that those
layers read are declared in :class:`ValueFields`.

A value class that declares no ``core`` inherits a copy of its parent's, bound to itself (so a
``class ClockOffset(gsv.Offset): unit = "s"`` makes ``ClockOffset`` values and reports seconds).

What is checked, and when. The declaration once, when the value class is created
(:func:`check_declaration`): a core defining the three required hooks, ``param_shape`` a tuple
of positive integers, ``dof`` an integer >= 1 (``ArgumentTypeError`` / ``InvalidArgumentError``;
``gsv.Relationship`` itself is the one class bound without them). A user type's hooks on every
call through ``checked_*``, and inside the numeric Jacobians (which call ``compose_params``,
``inverse_params``, ``perturb`` and ``difference`` with one more batch axis): results of the
wrong shape or non-finite for finite inputs, and hooks that raise IndexError, ValueError or
TypeError (not broadcasting over leading batch axes, or writing to their read-only inputs),
are a ``CallbackError`` naming the type and the hook. The built-in types' hooks are called
unchecked (their declarations are checked like any other).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import Any, ClassVar, Generic, Protocol, TypeVar, cast

import numpy as np

from .._arrays import BoolArray, FloatArray, mv
from ..errors import (
    ArgumentTypeError,
    CallbackError,
    GSVError,
    InvalidArgumentError,
    NonFiniteError,
)
from ._checks import fmt_shape

#: The value class a core makes (covariant: a TransformCore is a core of Relationships).
V = TypeVar("V", bound="Value", covariant=True)

#: Step of the central differences used by the numeric Jacobian fallback.
NUMERIC_STEP = 1e-6

#: The hooks whose origin (gsv or user code) decides whether results are checked.
CORE_HOOKS = ("identity_params", "compose_params", "inverse_params", "compose_jacobians",
              "inverse_jacobian")

#: Every member of the type-author protocol (a value class defining one of these itself is
#: refused: it belongs in the core).
AUTHOR_MEMBERS = frozenset({
    "param_shape", "dof", "identity_params", "compose_params", "inverse_params", "check_params",
    "perturb", "difference", "compose_jacobians", "inverse_jacobian", "interpolate_params",
    "interpolation_derivative", "interval_data", "interpolate_interval", "interpolate_many",
    "transport", "transport_inverse", "hermite_params", "uncertainty_terms", "default_utility",
    "default_utility_doc", "default_interpolation", "left_jacobian_is_identity",
    "error_coordinates", "interpolate_covariance",
})

RateSource = FloatArray | Callable[[], FloatArray] | None


class ValueConstructors(Protocol):
    """What a core calls on its value class (internal protocol inside ``gsv.relations``)."""

    @classmethod
    def _new(
        cls, params: FloatArray, cov: FloatArray | None, known: bool = True,
        rate: RateSource = None,
    ) -> Any: ...

    def _mark_unknown(self, mask: BoolArray) -> Any: ...


class CoreBinding(Protocol):
    """What a value class does to the core it declares: bind it to itself."""

    def _bind(self, cls: type[Any]) -> None: ...


class ValueFields(Protocol):
    """The fields of a relationship value that gsv's own layers (timelines, graph, derivations)
    read directly: the internal protocol between the algebra and the layers above it. They are
    slots (no property, no copy) except ``_rate``; arrays are read-only; nothing outside
    ``gsv.relations`` writes them (a new value is made with ``R.core.new``).

    - ``_params``: parameters, shape ``batch + param_shape``
    - ``_cov``: covariance ``batch + (dof, dof)``, or None when exactly known (zero)
    - ``_known``: True when every element of the batch is known (a fast flag; False means
      "some may be unknown": read ``known`` for the mask)
    - ``_rate_src``: the tangent rate ``batch + (dof,)``, a zero-argument function computing
      it on first read, or None when not tracked
    - ``_rate``: the rate itself (computes a deferred one once); ``_has_rate``: whether
      ``_rate_src`` is set (without computing it)
    """

    _params: FloatArray
    _cov: FloatArray | None
    _known: bool
    _rate_src: RateSource

    @property
    def _rate(self) -> FloatArray | None: ...

    @property
    def _has_rate(self) -> bool: ...


class Value(ValueFields, ValueConstructors, Protocol):
    """What a core reads of the values of its type (every ``gsv.Relationship`` provides it)."""

    @property
    def shape(self) -> tuple[int, ...]: ...
    @property
    def known(self) -> BoolArray: ...


class RelationshipCore(Generic[V]):
    """The algebra of one relationship type on parameter arrays; see the module docstring.

    Subclass it for a new type and put an instance on the value class (``core = MyCore()``).
    Hooks are ordinary methods (``self`` is the core; ``self.relation_type`` the value class).
    """

    param_shape: ClassVar[tuple[int, ...]] = ()
    dof: ClassVar[int] = 0
    #: True when d(a @ b)/da is the identity (left-perturbation Lie groups, additive types):
    #: derivations then transport rates with ``transport`` alone.
    left_jacobian_is_identity: ClassVar[bool] = False
    #: How a sampled timeline interpolates values of this type unless told otherwise:
    #: ``"linear"`` (``interpolate_params``: linear, slerp for rotations) or ``"hold"`` (the
    #: latest sample until the next one; for types whose values do not blend, such as links).
    default_interpolation: ClassVar[str] = "linear"
    #: True when every derivation of A -> B estimates one and the same relationship (a group:
    #: a loop composes to the identity), so derivations can be fused and cycles checked for
    #: consistency. False for route qualities, where each path is a different route with its
    #: own value (Link's bottleneck rate, Traversability's cost): those are chosen among, by
    #: utility, never fused, and a loop need not close.
    paths_agree: ClassVar[bool] = True
    #: False when no value has an inverse (``.inv()`` is always unknown: Traversability, uphill
    #: is not downhill): path searches then walk this type's edges forward only (a path
    #: walking one backwards would only ever be unknown).
    invertible: ClassVar[bool] = True
    #: A line saying what ``default_utility`` prefers, for docs and ``explain()``.
    default_utility_doc: ClassVar[str] = "most certain (smallest covariance trace)"
    #: Largest finite magnitude of a parameter (``Gain``: ln of the largest float, beyond which
    #: its linear ratio overflows); results beyond it count as non-finite.
    param_bound: ClassVar[float] = math.inf

    #: The value class this core is bound to (set when the value class is created).
    relation_type: type[V]
    #: True when the core's identity, compose, inverse or Jacobians come from user code:
    #: the ``checked_*`` methods then validate what they return.
    user_type: bool = False
    #: True when ``interval_data`` is overridden (sampled timelines then cache it per interval).
    has_interval_data: bool = False

    # ------------------------------------------------------------------ binding
    def _bind(self, cls: type[Any]) -> None:
        """Attach to value class ``cls`` (called by ``Relationship.__init_subclass__``)."""
        self.relation_type = cast("type[V]", cls)
        kind = type(self)
        self.user_type = any(
            not _is_gsv(_owner(kind, h)) for h in CORE_HOOKS
        )
        self.has_interval_data = _owner(kind, "interval_data") is not RelationshipCore
        for name in ("checked_identity", "checked_compose", "checked_inverse",
                     "checked_compose_jacobians", "checked_inverse_jacobian", "new"):
            self.__dict__.pop(name, None)
        # the unchecked constructor, without a second call layer
        self.__dict__["new"] = cls._new
        if not self.user_type:  # gsv's own hooks: the checked names are the hooks themselves
            self.__dict__["checked_identity"] = self.identity_params
            self.__dict__["checked_compose"] = self.compose_params
            self.__dict__["checked_inverse"] = self.inverse_params
            self.__dict__["checked_compose_jacobians"] = self.compose_jacobians
            self.__dict__["checked_inverse_jacobian"] = self.inverse_jacobian

    @property
    def name(self) -> str:
        """The value class's name, for messages."""
        rt = self.__dict__.get("relation_type")
        return rt.__name__ if rt is not None else type(self).__name__

    def __repr__(self) -> str:
        return f"<{type(self).__name__} of {self.name}>"

    # ------------------------------------------------------------------ internal protocol
    def new(
        self,
        params: FloatArray,
        cov: FloatArray | None,
        known: bool = True,
        rate: RateSource = None,
    ) -> V:
        """Unchecked fast constructor of a value (gsv-internal): the arrays are taken, not
        copied, and made read-only. ``rate`` may be a zero-argument function: the rate is then
        computed only if it is read. (Bound to the value class's constructor directly.)"""
        out: V = self.relation_type._new(params, cov, known, rate)
        return out

    def mark_unknown(self, value: Value, mask: BoolArray) -> V:
        """``value`` with NaN parameters and covariance where ``mask`` (batch shape) is True."""
        return cast(V, value._mark_unknown(mask))

    def checked_identity(self) -> FloatArray:
        """``identity_params()``, validated for user types (shape ``param_shape``, no NaN)."""
        p = call_hook(self, "identity_params", self.identity_params)
        out = _as_result(self, "identity_params", p, self.param_shape)
        if np.any(np.isnan(out)):
            raise CallbackError(
                f"{self.name}.identity_params() returned NaN; the identity must be known"
            )
        return out

    def checked_compose(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """``compose_params(a, b)``, validated for user types: the broadcast batch shape plus
        ``param_shape``, and finite wherever both operands are (NaN only where one is unknown)."""
        p = call_hook(self, "compose_params", self.compose_params, a, b)
        k = len(self.param_shape)
        batch = np.broadcast_shapes(a.shape[: a.ndim - k], b.shape[: b.ndim - k])
        out = _as_result(self, "compose_params", p, batch + self.param_shape)
        bad = ~_finite_rows(out, k) & _finite_rows(a, k) & _finite_rows(b, k)
        if np.any(bad):
            raise CallbackError(
                f"{self.name}.compose_params() returned NaN or inf for finite operands"
                f"{_where(bad)}; a composition of known values must be finite"
            )
        return out

    def checked_inverse(self, a: FloatArray) -> FloatArray:
        """``inverse_params(a)``, validated for user types: ``a``'s shape; NaN means unknown,
        inf where ``a`` is finite is refused."""
        p = call_hook(self, "inverse_params", self.inverse_params, a)
        k = len(self.param_shape)
        out = _as_result(self, "inverse_params", p, a.shape)
        bad = np.any(np.isinf(out), axis=tuple(range(out.ndim - k, out.ndim))) & _finite_rows(
            a, k
        )
        if np.any(bad):
            raise CallbackError(
                f"{self.name}.inverse_params() returned inf for a finite value{_where(bad)}; "
                "return NaN where the inverse is unknown"
            )
        return out

    def checked_compose_jacobians(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``compose_jacobians(a, b)``, validated for user types: each (batch, dof, dof), finite
        wherever both operands are."""
        ja, jb = call_hook(self, "compose_jacobians", self.compose_jacobians, a, b)
        k = len(self.param_shape)
        batch = np.broadcast_shapes(a.shape[: a.ndim - k], b.shape[: b.ndim - k])
        shape = batch + (self.dof, self.dof)
        ja = _as_result(self, "compose_jacobians", ja, shape, broadcast=True)
        jb = _as_result(self, "compose_jacobians", jb, shape, broadcast=True)
        with np.errstate(invalid="ignore", over="ignore"):
            if not math.isfinite(float(ja.sum()) + float(jb.sum())):
                bad = ((~_finite_rows(ja, 2) | ~_finite_rows(jb, 2))
                       & _finite_rows(a, k) & _finite_rows(b, k))
                if np.any(bad):
                    raise CallbackError(
                        f"{_jacobian_hook(self, 'compose_jacobians', 'compose_params')} "
                        f"returned NaN or inf for finite operands{_where(bad)}; the "
                        "Jacobians of a composition of known values must be finite"
                    )
        return ja, jb

    def checked_inverse_jacobian(self, a: FloatArray) -> FloatArray:
        """``inverse_jacobian(a)``, validated for user types: (batch, dof, dof), finite wherever
        ``a`` is and its inverse is known (``inverse_params`` not NaN)."""
        j = call_hook(self, "inverse_jacobian", self.inverse_jacobian, a)
        k = len(self.param_shape)
        shape = a.shape[: a.ndim - k] + (self.dof, self.dof)
        j = _as_result(self, "inverse_jacobian", j, shape, broadcast=True)
        with np.errstate(invalid="ignore", over="ignore"):
            if not math.isfinite(float(j.sum())):
                # the error path only: where the inverse is unknown, NaN is the type's word
                known = ~np.any(np.isnan(self.checked_inverse(a)),
                                axis=tuple(range(a.ndim - k, a.ndim)))
                bad = ~_finite_rows(j, 2) & _finite_rows(a, k) & known
                if np.any(bad):
                    raise CallbackError(
                        f"{_jacobian_hook(self, 'inverse_jacobian', 'inverse_params')} "
                        f"returned NaN or inf for a finite value whose inverse is known"
                        f"{_where(bad)}; its Jacobian must be finite (return NaN from "
                        "inverse_params where the inverse is unknown)"
                    )
        return j

    def require_finite(
        self, params: FloatArray, covariance: FloatArray | None, *operands: Value,
        op: str = "@",
    ) -> None:
        """Raise NonFiniteError (CallbackError for a user type's parameters) where a result
        computed from ``operands`` holds inf or NaN although the operands are finite there: a
        value is finite or explicitly unknown, never known and non-finite. ``op`` names the
        operation in the message ("@", ".inv()", or e.g. "derivation D→C→B"); the graph layer
        calls this on derived values. Cheap when everything is finite (one sum per array)."""
        with np.errstate(over="ignore", invalid="ignore"):
            if not quick_finite(self, params, covariance):
                check_finite_result(self, op, params, covariance, *operands)

    # ------------------------------------------------------------------ core (author supplies)
    def identity_params(self) -> FloatArray:
        """Parameters of the identity relationship, shape ``param_shape``."""
        raise ArgumentTypeError(
            f"{self.name} does not define identity_params(), part of the core every "
            "relationship type supplies (see gsv.RelationshipCore)"
        )

    def compose_params(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """Parameters of ``a @ b``; broadcast over leading batch axes."""
        raise ArgumentTypeError(
            f"{self.name} does not define compose_params(), part of the core every "
            "relationship type supplies (see gsv.RelationshipCore)"
        )

    def inverse_params(self, a: FloatArray) -> FloatArray:
        """Parameters of ``a.inv()``; NaN where the inverse is unknown."""
        raise ArgumentTypeError(
            f"{self.name} does not define inverse_params(), part of the core every "
            "relationship type supplies (see gsv.RelationshipCore)"
        )

    # ------------------------------------------------------------------ derived (may override)
    def check_params(self, p: FloatArray) -> FloatArray:
        """Validate (and possibly normalize) parameters from a public constructor."""
        return p

    def perturb(self, p: FloatArray, delta: FloatArray) -> FloatArray:
        """Apply a tangent perturbation ``delta`` (..., dof) to parameters ``p``."""
        size = int(np.prod(self.param_shape))
        if size != self.dof:
            raise ArgumentTypeError(
                f"{self.name}: the default chart adds delta to the parameters, which needs "
                f"prod(param_shape) == dof ({size} != {self.dof}); define perturb() and "
                "difference()"
            )
        out: FloatArray = p + delta.reshape(delta.shape[:-1] + self.param_shape)
        return out

    def interpolate_covariance(
        self, c0: FloatArray, c1: FloatArray, s: FloatArray, a: FloatArray, b: FloatArray,
        p: FloatArray | None,
    ) -> FloatArray:
        """The covariance a fraction ``s`` from sample ``a`` (covariance ``c0``) to ``b``
        (``c1``), at the interpolated value ``p`` (None: the linear interpolation's): linear
        in the covariance by default, ``c0 + s (c1 - c0)``."""
        out: FloatArray = c0 + s[..., None, None] * (c1 - c0)
        return out

    def error_coordinates(self, p: FloatArray) -> FloatArray | None:
        """A linear change of tangent coordinates at ``p`` (..., dof, dof), ``e = C delta``,
        in which covariances are well conditioned, for the analyses that invert them
        (fusion); None: the tangent coordinates themselves (the default)."""
        return None

    def difference(self, p: FloatArray, q: FloatArray) -> FloatArray:
        """The tangent ``delta`` with ``perturb(p, delta) == q``."""
        k = len(self.param_shape)
        d = q - p
        out: FloatArray = d.reshape(d.shape[: d.ndim - k] + (self.dof,))
        return out

    def compose_jacobians(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(d(a@b)/da, d(a@b)/db)``, each (..., dof, dof), in the chart of perturb()."""
        k = len(self.param_shape)
        batch = np.broadcast_shapes(a.shape[: a.ndim - k], b.shape[: b.ndim - k])
        ja = numeric_jacobian(self, lambda x, y: self.compose_params(x, y), a, b,
                              hook="compose_params")
        jb = numeric_jacobian(self, lambda x, y: self.compose_params(y, x), b, a,
                              hook="compose_params")
        n = self.dof
        return np.broadcast_to(ja, batch + (n, n)), np.broadcast_to(jb, batch + (n, n))

    def inverse_jacobian(self, a: FloatArray) -> FloatArray:
        """``d(a.inv())/da``, (..., dof, dof), in the chart of perturb()."""
        return numeric_jacobian(self, lambda x: self.inverse_params(x), a, hook="inverse_params")

    def interpolate_params(self, a: FloatArray, b: FloatArray, s: FloatArray) -> FloatArray:
        """Parameters a fraction ``s`` (...) of the way from ``a`` to ``b``."""
        w = s.reshape(s.shape + (1,) * len(self.param_shape))
        out: FloatArray = a + w * (b - a)
        return out

    def interpolation_derivative(
        self, a: FloatArray, b: FloatArray, s: FloatArray, dt: FloatArray
    ) -> FloatArray:
        """Tangent rate of ``interpolate_params(a, b, s)`` for samples ``dt`` seconds apart
        (default: central differences of the interpolant in the chart)."""
        h = 1e-6
        p = self.interpolate_params(a, b, s)
        fwd = self.difference(p, self.interpolate_params(a, b, s + h))
        bwd = self.difference(p, self.interpolate_params(a, b, s - h))
        out: FloatArray = (fwd - bwd) / (2 * h * dt[..., None])
        return out

    def interval_data(self, a: FloatArray, b: FloatArray) -> FloatArray | None:
        """Data about the interval between consecutive samples that interpolation reuses (computed
        once per interval by sampled timelines); default None."""
        return None

    def interpolate_interval(
        self,
        a: FloatArray,
        b: FloatArray,
        data: FloatArray | None,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, Any]:
        """``(params, tangent rate)`` of the linear interpolant at fraction ``s``; the rate may
        be a zero-argument function computing it (deferred until read: here it is, as most
        queries never read it)."""
        p = self.interpolate_params(a, b, s)
        return p, lambda: self.interpolation_derivative(a, b, s, dt)

    def interpolate_many(self, parts: list[tuple[Any, ...]]) -> list[tuple[FloatArray, Any]]:
        """``interpolate_interval`` for several independent intervals (one per edge of a path, at
        one time): ``parts`` are ``(a, b, data, s, dt)``. Types override it to vectorize across
        the edges; the results must equal one ``interpolate_interval`` per part exactly."""
        return [self.interpolate_interval(a, b, data, s, dt) for a, b, data, s, dt in parts]

    def transport(self, before: FloatArray, factor: FloatArray, v: FloatArray) -> FloatArray:
        """``Jb v``: how a tangent vector ``v`` of ``factor`` moves ``before @ factor``."""
        return mv(self.compose_jacobians(before, factor)[1], v)

    def transport_inverse(self, a: FloatArray, v: FloatArray) -> FloatArray:
        """``Ji v``: how a tangent vector ``v`` of ``a`` moves ``a.inv()``."""
        return mv(self.inverse_jacobian(a), v)

    def hermite_params(
        self,
        a: FloatArray,
        b: FloatArray,
        ra: FloatArray,
        rb: FloatArray,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Cubic Hermite interpolation between samples with tangent rates ``ra``, ``rb``:
        ``(params, tangent rate)`` at fraction ``s``. The default works in the additive chart."""
        size = int(np.prod(self.param_shape))
        if size != self.dof:
            raise InvalidArgumentError(
                f"{self.name} does not support Hermite interpolation: it defines no "
                "hermite_params() and its parameters are not its tangent space "
                f"(prod(param_shape) = {size} != dof = {self.dof}); use 'linear' or 'hold'"
            )
        k = len(self.param_shape)
        fa = a.reshape(a.shape[: a.ndim - k] + (size,))
        fb = b.reshape(b.shape[: b.ndim - k] + (size,))
        val, der = hermite(fa, fb, ra, rb, s, dt)
        return val.reshape(val.shape[:-1] + self.param_shape), der

    # ------------------------------------------------------------------ domain defaults
    def default_utility(self, value: Any) -> FloatArray:
        """The default arbitration utility of a derived value, per time (batch shape; higher is
        better; ``-inf`` where unknown). The base: *most certain*, minus the covariance trace."""
        if value._cov is None:
            u: FloatArray = np.zeros(value.shape)
        else:
            u = -np.trace(value._cov, axis1=-2, axis2=-1)
        out: FloatArray = np.where(value.known, u, -np.inf)
        return out

    def uncertainty_terms(
        self, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """The uncertainty of one value (``params`` of shape ``param_shape``, ``covariance``
        (dof, dof)) as ``(quantity, standard deviation, unit)`` in the type's own units, for
        budgets, ``explain()`` and reprs. The base: one entry per tangent coordinate, unitless."""
        var = np.clip(np.diagonal(np.asarray(covariance, dtype=np.float64)), 0.0, None)
        return [(f"xi[{i}]", float(np.sqrt(v)), "") for i, v in enumerate(var)]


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


def numeric_jacobian(
    core: RelationshipCore[Any],
    f: Callable[..., FloatArray],
    x: FloatArray,
    *others: FloatArray,
    hook: str | None = None,
) -> FloatArray:
    """Central-difference Jacobian of ``f(x, *others)`` with respect to ``x``, in the chart of
    ``core``; (..., dof, dof). ``f``, ``perturb`` and ``difference`` are called with one more
    batch axis than ``x`` has (one row per perturbed tangent coordinate); where one fails or
    returns the wrong shape there, CallbackError names it (``hook``: the core hook ``f``
    calls)."""
    k = len(core.param_shape)
    n = core.dof
    h = NUMERIC_STEP
    shape = core.param_shape
    y0 = call_hook(core, hook, f, x, *others)
    xe = np.expand_dims(x, x.ndim - k)  # (..., 1, *P)
    oe = [np.expand_dims(o, o.ndim - k) for o in others]
    eye = np.eye(n)
    batch = x.shape[: x.ndim - k] + (n,)
    xp = _expect(core, "perturb", call_hook(core, "perturb", core.perturb, xe, h * eye),
                 batch + shape)  # (..., n, *P)
    xm = _expect(core, "perturb", call_hook(core, "perturb", core.perturb, xe, -h * eye),
                 batch + shape)
    fbatch = np.broadcast_shapes(batch, *(o.shape[: o.ndim - k] for o in oe))
    y0 = _expect(core, hook, y0, fbatch[:-1] + shape)
    y0e = np.expand_dims(y0, y0.ndim - k)
    fp = _expect(core, hook, call_hook(core, hook, f, xp, *oe), fbatch + shape)
    fm = _expect(core, hook, call_hook(core, hook, f, xm, *oe), fbatch + shape)
    dp = _expect(core, "difference",
                 call_hook(core, "difference", core.difference, y0e, fp), fbatch + (n,))
    dm = _expect(core, "difference",
                 call_hook(core, "difference", core.difference, y0e, fm), fbatch + (n,))
    j: FloatArray = np.swapaxes((dp - dm) / (2 * h), -1, -2)  # (..., n_out, n_in)
    return j


#: What a user hook raises when it does not broadcast over batch axes or writes to its
#: (read-only) inputs; gsv translates them into a CallbackError naming the hook.
HOOK_FAILURES = (IndexError, ValueError, TypeError)


def hook_failure(
    core: RelationshipCore[Any], hook: str | None, exc: BaseException
) -> CallbackError:
    """The CallbackError for user hook ``hook`` of ``core`` that raised ``exc``."""
    name = _hook_name(core, hook)
    if isinstance(exc, ValueError) and "read-only" in str(exc):
        return CallbackError(
            f"{name} modified one of its input arrays in place ({exc}); hooks must not modify "
            "their inputs (the values' parameters are read-only): return new arrays "
            "(c = a + b, not a += b)"
        )
    p = "(..., " + ", ".join(str(s) for s in core.param_shape) + ")"
    return CallbackError(
        f"{name} raised {type(exc).__name__}: {exc}; hooks are called with parameter arrays "
        f"of shape {p} and must accept and broadcast over leading batch axes ('...': a batch "
        "of values, or the perturbations of gsv's numeric Jacobians): index the trailing "
        "axes (a[..., 0], not a[0])"
    )


def _hook_name(core: RelationshipCore[Any], hook: str | None) -> str:
    return (f"{core.name}.{hook}()" if hook is not None
            else f"the function differentiated for {core.name}")


def call_hook(
    core: RelationshipCore[Any], hook: str | None, fn: Callable[..., Any], *args: Any
) -> Any:
    """``fn(*args)``, a failure of user code translated by :func:`hook_failure`."""
    try:
        return fn(*args)
    except GSVError:
        raise
    except HOOK_FAILURES as exc:
        raise hook_failure(core, hook, exc) from exc


def _expect(
    core: RelationshipCore[Any], hook: str | None, value: Any, shape: tuple[int, ...]
) -> Any:
    """``value`` if its shape is ``shape`` (a hook's result inside the numeric Jacobian)."""
    got = np.shape(value)
    if got != shape:
        tangent = hook == "difference"
        raise CallbackError(
            f"{_hook_name(core, hook)} returned shape {fmt_shape(got)} inside gsv's numeric "
            f"Jacobian; expected {fmt_shape(shape)} (the batch shape of its inputs, with one "
            "row per perturbed tangent coordinate, plus "
            + (f"(dof,) = {fmt_shape((core.dof,))}" if tangent
               else f"param_shape {fmt_shape(core.param_shape)}")
            + "): hooks must accept and broadcast over leading batch axes ('...')"
        )
    return value


def _jacobian_hook(core: RelationshipCore[Any], hook: str, differentiated: str) -> str:
    """The hook a Jacobian comes from, for messages: the user's own, or gsv's numeric default
    differentiating the user's ``differentiated``."""
    if _owner(type(core), hook) is RelationshipCore:
        return (f"{core.name}.{hook}() (gsv's central differences of "
                f"{core.name}.{differentiated}())")
    return f"{core.name}.{hook}()"


#: The hooks every relationship type's core defines itself (everything else has a default).
REQUIRED_HOOKS = ("identity_params", "compose_params", "inverse_params")


def check_declaration(cls: type, core: RelationshipCore[Any]) -> None:
    """Validate the core a value class ``cls`` is about to be bound to, when the class is
    created (``Relationship.__init_subclass__``; nothing per call): the three required hooks
    are defined, ``param_shape`` is a tuple of positive integers and ``dof`` an integer >= 1.
    ArgumentTypeError or InvalidArgumentError otherwise, before anything is bound."""
    kind = type(core)
    missing = [h for h in REQUIRED_HOOKS
               if _owner(kind, h) is RelationshipCore and h not in vars(core)]
    if len(missing) == len(REQUIRED_HOOKS) and kind is RelationshipCore:
        why = ("its core is a bare gsv.RelationshipCore()" if "core" in cls.__dict__
               else "it declares no core")
        raise ArgumentTypeError(
            f"{cls.__name__} does not define identity_params(), compose_params() or "
            f"inverse_params(): {why}. A relationship type declares its algebra "
            f"as core = {cls.__name__}Core() on its value class, an instance of a subclass of "
            "gsv.RelationshipCore that defines param_shape, dof, identity_params(), "
            "compose_params() and inverse_params() (see gsv.RelationshipCore; a base class "
            "shared by several types declares the core they share)"
        )
    core_name = f"{cls.__name__}'s core {kind.__name__}"
    if missing:
        raise ArgumentTypeError(
            f"{core_name} does not define {', '.join(h + '()' for h in missing)}, part of "
            "the core every relationship type supplies (see gsv.RelationshipCore)"
        )
    shape: Any = core.param_shape  # as the user wrote it (any object)
    if not isinstance(shape, tuple) or not all(
        isinstance(d, int | np.integer) and not isinstance(d, bool) for d in shape
    ):
        hint = (f": write param_shape = ({shape},)"
                if isinstance(shape, int | np.integer) and not isinstance(shape, bool)
                else "")
        raise ArgumentTypeError(
            f"{core_name}: param_shape must be a tuple of positive integers, the shape of one "
            f"value's parameters (e.g. (3,) or (4, 4)); got {type(shape).__name__} "
            f"{shape!r:.60}{hint}"
        )
    if any(d < 1 for d in shape):
        raise InvalidArgumentError(
            f"{core_name}: param_shape must be a tuple of positive integers, the shape of one "
            f"value's parameters; got {shape!r}"
        )
    dof: Any = core.dof
    if isinstance(dof, bool) or not isinstance(dof, int | np.integer):
        raise ArgumentTypeError(
            f"{core_name}: dof must be an integer, the dimension of the tangent space the "
            f"covariance lives in; got {type(dof).__name__} {dof!r:.60}"
        )
    if dof < 1:
        size = int(np.prod(shape))
        raise InvalidArgumentError(
            f"{core_name}: dof must be >= 1, the dimension of the tangent space the "
            f"covariance lives in (covariances are (..., dof, dof)); got {dof!r}. Declare it "
            f"on the core, e.g. dof = {size} for param_shape {fmt_shape(shape)} in the default "
            "additive chart"
        )


def _owner(cls: type, name: str) -> type:
    """The class of ``cls``'s MRO that defines attribute ``name``."""
    for k in cls.__mro__:
        if name in k.__dict__:
            return k
    return cls


def _as_result(
    core: RelationshipCore[Any], hook: str, value: Any, shape: tuple[int, ...],
    broadcast: bool = False,
) -> FloatArray:
    """A user hook's result as a float64 array of ``shape`` (CallbackError otherwise)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CallbackError(
            f"{core.name}.{hook}() must return an array of numbers; got "
            f"{type(value).__name__}"
        ) from None
    if broadcast and arr.shape != shape:
        with contextlib.suppress(ValueError):
            arr = np.broadcast_to(arr, shape)
    if arr.shape != shape:
        batched = len(shape) > (2 if broadcast else len(core.param_shape))
        raise CallbackError(
            f"{core.name}.{hook}() returned shape {fmt_shape(arr.shape)}; expected "
            f"{fmt_shape(shape)} (batch shape plus "
            + (f"param_shape {fmt_shape(core.param_shape)})" if not broadcast
               else f"(dof, dof) = ({core.dof}, {core.dof}))")
            + ("; hooks must accept and broadcast over leading batch axes ('...')"
               if batched else "")
        )
    return arr


def _finite_rows(x: FloatArray, k: int) -> BoolArray:
    """Per batch element: True where all of the trailing ``k`` axes are finite."""
    out: BoolArray = np.all(np.isfinite(x), axis=tuple(range(x.ndim - k, x.ndim)))
    return out


def _where(mask: BoolArray) -> str:
    if mask.ndim == 0:
        return ""
    return f" (first at batch index {tuple(int(i) for i in np.argwhere(mask)[0])})"


def quick_finite(core: RelationshipCore[Any], p: FloatArray, cov: FloatArray | None) -> bool:
    """True when the result is certainly finite (and within the type's bound): one sum per
    array (call under ``np.errstate(invalid="ignore")``: a sum of +inf and -inf is NaN). A
    false alarm (finite entries whose sum overflows) only costs the exact check."""
    total = float(p.sum()) if cov is None else float(p.sum()) + float(cov.sum())
    if not math.isfinite(total):
        return False
    bound = core.param_bound
    return bound == math.inf or float(np.max(np.abs(p), initial=0.0)) <= bound


def check_finite_result(
    core: RelationshipCore[Any],
    op: str,
    p: FloatArray,
    cov: FloatArray | None,
    *operands: Value,
) -> None:
    """A value is finite, or explicitly unknown, never a known value holding inf or NaN.

    Raise where the result of ``op`` is not finite although every operand is finite there
    (an overflow, or a user hook returning NaN); NaN parameters from ``.inv()`` mean unknown
    (the type's own statement) and pass. Callers take :func:`quick_finite` first."""
    bound = core.param_bound
    k = len(core.param_shape)
    batch = p.shape[: p.ndim - k]
    ok_in = np.ones(batch, dtype=bool)
    for o in operands:
        ok_in &= np.broadcast_to(_finite_rows(o._params, k), batch)
        if o._cov is not None:
            ok_in &= np.broadcast_to(_finite_rows(o._cov, 2), batch)
    axes = tuple(range(p.ndim - k, p.ndim))
    p_bad = ~_finite_rows(p, k)
    if bound != np.inf:
        p_bad = p_bad | np.any(np.abs(p) > bound, axis=axes)
    if op == ".inv()":
        p_bad = np.any(np.isinf(p), axis=axes)
    unknown_out = np.any(np.isnan(p), axis=axes)
    c_bad = (np.zeros(batch, dtype=bool) if cov is None
             else ~_finite_rows(cov, 2) & ~unknown_out)
    bad = (p_bad | c_bad) & ok_in
    if not np.any(bad):
        return
    if op == "@":
        names = " @ ".join(type(o).__name__ for o in operands)
    elif op == ".inv()":
        names = f"{core.name}.inv()"
    else:
        names = op
    if core.user_type and np.any(p_bad & ok_in):
        hook = "compose_params" if op == "@" else "inverse_params"
        raise CallbackError(
            f"{core.name}.{hook}() returned a non-finite value for finite operands"
            f"{_where(bad)}"
        )
    what = "parameters are" if np.any(p_bad & ok_in) else "covariance is"
    raise NonFiniteError(
        f"{names} overflowed: the result's {what} not finite{_where(bad)} although the "
        "operands are; a known value must be finite (rescale the units, e.g. metres to "
        "kilometres, or state the relationship as unknown)"
    )


def _is_gsv(cls: type) -> bool:
    """True for a class defined by gsv itself (the facade may report module ``gsv``)."""
    return cls.__module__ == "gsv" or cls.__module__.startswith("gsv.")
