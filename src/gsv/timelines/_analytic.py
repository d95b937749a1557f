"""Analytic timelines, each exact in value and rate, and piecewise timelines that join them.

- :class:`ConstantTimeline`: one value over a window, zero rate.
- :class:`ConstantRateRotation`: ``C(t) = Exp(w (t - epoch)) C0`` about a fixed axis of the
  reference frame (a planet's rotation, a spinning spacecraft), with a fixed translation.
- :class:`PolynomialTimeline`: ``x(t) = sum_k c_k (t - epoch)^k`` — the translation of a
  ``Transform`` (fixed rotation) or the value of an ``Offset`` (a clock model).
- :class:`ChebyshevTimeline`: records of Chebyshev series as in SPICE SPK types 2 (position
  only; velocity is the series' derivative) and 3 (separate velocity series), so that
  ephemerides can be loaded record for record.
- :class:`PiecewiseTimeline`: segments joined over coverage windows; a time in a gap raises.

Every array given to a constructor is copied (read-only), so changing the caller's array later
changes nothing. ``covariance=`` is one constant covariance of the type's tangent vector
(``Transform``: ``(ρ, φ)``, left perturbation), the same at every time.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    ShapeError,
)
from ..relations import Offset, Relationship, Transform, _se3
from ..relations._checks import as_float_array, check_finite, check_trailing
from ._protocol import BoolArray
from ._timeline import (
    Extrapolation,
    Timeline,
    WindowedTimeline,
    as_time,
    as_times,
    check_number,
    frozen,
    merge,
    range_error,
    spread,
)


class ConstantTimeline(WindowedTimeline):
    """One value over ``[start, end]`` (default: all time), with zero rate."""

    def __init__(
        self,
        value: Relationship,
        *,
        start: float = -np.inf,
        end: float = np.inf,
        name: str = "constant",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        if not isinstance(value, Relationship) or not value.single or not value.is_known:
            raise InvalidRelationshipError(
                f"{name}: a constant timeline needs one known relationship value"
            )
        super().__init__(type(value), name=name, extrapolation=extrapolation)
        self.value = value
        self._set_window(start, end)

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        return (self.value._cov,)

    def _inside(self, tt: FloatArray) -> Relationship:
        v = self.value.broadcast_to(tt.shape)
        return type(v).core.new(v._params, v._cov, True, np.zeros(tt.shape + (v.dof,)))


class ConstantRateRotation(WindowedTimeline):
    """``T_A_B(t)``: rotation ``Exp(w (t - epoch)) C0`` with ``w`` the constant angular velocity
    of B relative to A in A's axes (rad/s), and a fixed translation."""

    def __init__(
        self,
        rotation_at_epoch: Any,
        angular_velocity: Any,
        epoch: float,
        *,
        translation: Any = (0.0, 0.0, 0.0),
        covariance: Any = None,
        start: float = -np.inf,
        end: float = np.inf,
        name: str = "constant-rate rotation",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        super().__init__(Transform, name=name, extrapolation=extrapolation)
        t0 = Transform.from_components(translation, rotation_at_epoch, covariance)
        if not t0.single:
            raise ShapeError(f"{name}: expected one rotation and translation")
        w = as_float_array(angular_velocity, "angular_velocity")
        check_trailing(w, (3,), "angular_velocity")
        check_finite(w, "angular_velocity")
        if w.ndim != 1:
            raise ShapeError(f"{name}: expected one angular velocity, shape (3,)")
        self.epoch = as_time(epoch, f"{name} epoch")
        self.angular_velocity = frozen(w)
        self._t0 = t0
        self._set_window(start, end)

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        return (self._t0._cov,)

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        lo, hi = self.coverage
        p = self._t0._params
        return "spin", {
            "rotation_at_epoch": p[:3, :3], "angular_velocity": self.angular_velocity,
            "epoch": self.epoch, "translation": p[:3, 3], "start": lo, "end": hi,
            "cov": self._t0._cov,
        }

    def _inside(self, tt: FloatArray) -> Relationship:
        dt = (tt - self.epoch)[..., None]
        c = _se3.so3_exp(dt * self.angular_velocity) @ self._t0._params[:3, :3]
        m = np.zeros(tt.shape + (4, 4))
        m[..., :3, :3] = c
        m[..., :3, 3] = self._t0._params[:3, 3]
        m[..., 3, 3] = 1.0
        trans = self._t0._params[:3, 3]
        w = np.broadcast_to(self.angular_velocity, tt.shape + (3,))
        rate = np.concatenate([-np.cross(w, trans), w], axis=-1)
        cov = None if self._t0._cov is None else spread(self._t0._cov, tt.shape)
        return Transform.core.new(m, cov, True, rate)


_EYE3 = frozen(np.eye(3))


def _vector_type(relation_type: type[Relationship], name: str) -> int:
    if relation_type is Transform:
        return 3
    if relation_type is Offset:
        return 1
    raise InvalidRelationshipError(
        f"{name}: analytic series describe Transform translations or Offset values; "
        f"got {relation_type.__name__}"
    )


def _assemble(
    relation_type: type[Relationship],
    x: FloatArray,
    v: FloatArray,
    rotation: FloatArray | None,
    cov: FloatArray | None,
) -> Relationship:
    """Build values from series output: positions x (..., k) and their time derivatives v."""
    shape = x.shape[:-1]
    c = None if cov is None else spread(cov, shape)
    if relation_type is Offset:
        return Offset.core.new(np.array(x), c, True, np.array(v))
    m = np.zeros(shape + (4, 4))
    m[..., :3, :3] = np.eye(3) if rotation is None else rotation
    m[..., :3, 3] = x
    m[..., 3, 3] = 1.0
    # fixed rotation: w = 0, so the left tangent rate is (v, 0)
    return Transform.core.new(m, c, True, np.concatenate([v, np.zeros_like(v)], axis=-1))


def _fixed_rotation(rotation: Any) -> FloatArray | None:
    if rotation is None:
        return None
    t = Transform.from_components([0.0, 0.0, 0.0], rotation)
    out: FloatArray = np.array(t._params[:3, :3])
    return out


class PolynomialTimeline(WindowedTimeline):
    """``x(t) = sum_k coefficients[k] (t - epoch)^k`` over ``[start, end]``.

    ``coefficients`` has shape ``(degree + 1, 3)`` for a ``Transform`` translation (with a fixed
    ``rotation``) or ``(degree + 1,)`` for an ``Offset`` value. Rates are the exact derivative.
    """

    def __init__(
        self,
        relation_type: type[Relationship],
        coefficients: Any,
        epoch: float,
        *,
        rotation: Any = None,
        covariance: Any = None,
        start: float = -np.inf,
        end: float = np.inf,
        name: str = "polynomial",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        super().__init__(relation_type, name=name, extrapolation=extrapolation)
        k = _vector_type(relation_type, name)
        c = as_float_array(coefficients, "coefficients")
        if k == 1 and c.ndim == 1:
            c = c[:, None]
        if c.ndim != 2 or c.shape[1] != k or c.shape[0] < 1:
            raise ShapeError(
                f"{name}: expected coefficients of shape (degree + 1, {k}), got {c.shape}"
            )
        check_finite(c, "coefficients")
        self.coefficients = frozen(c)
        self.epoch = as_time(epoch, f"{name} epoch")
        self._rotation = _fixed_rotation(rotation)
        self._covariance = _checked_cov(relation_type, covariance, name)
        self._set_window(start, end)

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        return (self._covariance,)

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        if self.relation_type is not Transform:
            return None
        lo, hi = self.coverage
        return "polynomial", {
            "coefficients": self.coefficients, "epoch": self.epoch,
            "rotation": _EYE3 if self._rotation is None else self._rotation,
            "start": lo, "end": hi, "cov": self._covariance,
        }

    def _inside(self, tt: FloatArray) -> Relationship:
        x, v = _horner(self.coefficients, tt - self.epoch)
        return _assemble(self.relation_type, x, v, self._rotation, self._covariance)


def _checked_cov(relation_type: type[Relationship], cov: Any, name: str) -> FloatArray | None:
    if cov is None:
        return None
    value = relation_type.identity()
    if relation_type is Offset:
        c = as_float_array(cov, f"{name}: covariance (variance of the Offset)")
        if c.size != 1:
            raise ShapeError(
                f"{name}: an Offset covariance is one variance (a number); got shape {c.shape}"
            )
        cov = np.reshape(c, (1, 1))
    out = value.with_covariance(cov)
    return None if out._cov is None else frozen(out._cov)


def _horner(c: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Polynomial with coefficient rows c[k] (lowest order first) and its derivative at x."""
    xe = x[..., None]
    val = np.zeros(x.shape + c.shape[1:])
    der = np.zeros(x.shape + c.shape[1:])
    for k in range(c.shape[0] - 1, -1, -1):
        der = der * xe + val
        val = val * xe + c[k]
    return val, der


def chebyshev(coef: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Clenshaw evaluation of Chebyshev series and their derivative d/dtau.

    ``coef`` (..., n, k) holds per-time coefficients (lowest order first) for k components,
    ``tau`` (...) in [-1, 1]. Returns values and derivatives, each (..., k).
    """
    n = coef.shape[-2]
    t = tau[..., None]
    # T_j and dT_j/dtau by the recurrences, accumulated term by term (n is small: ~10-20)
    t_prev = np.ones_like(t)
    t_cur = t
    d_prev = np.zeros_like(t)
    d_cur = np.ones_like(t)
    val = coef[..., 0, :] * t_prev
    der = np.zeros_like(val)
    if n > 1:
        val = val + coef[..., 1, :] * t_cur
        der = der + coef[..., 1, :] * d_cur
    for j in range(2, n):
        t_next = 2 * t * t_cur - t_prev
        d_next = 2 * t_cur + 2 * t * d_cur - d_prev
        val = val + coef[..., j, :] * t_next
        der = der + coef[..., j, :] * d_next
        t_prev, t_cur = t_cur, t_next
        d_prev, d_cur = d_cur, d_next
    return val, der


def _float_view(x: Any, name: str) -> FloatArray:
    """``x`` itself when it is a float64 array of either byte order (``copy=False``)."""
    if not (isinstance(x, np.ndarray) and x.dtype.kind == "f" and x.dtype.itemsize == 8):
        raise ArgumentTypeError(
            f"{name}: copy=False takes a float64 numpy array (either byte order); got "
            f"{type(x).__name__} of dtype {getattr(x, 'dtype', None)}"
        )
    return x


def _read_only(a: FloatArray) -> FloatArray:
    """A read-only view of ``a`` (no copy)."""
    out = a.view()
    out.flags.writeable = False
    return out


class ChebyshevTimeline(Timeline):
    """Chebyshev records of equal length, as SPICE SPK types 2 and 3.

    Record ``r`` covers ``[init + r * intlen, init + (r + 1) * intlen]``; within it
    ``x(t) = sum_j coefficients[r, j] T_j(tau)`` with ``tau = (t - mid) / radius``.
    ``coefficients`` has shape ``(records, n, 3)`` (``Transform`` translation, fixed
    ``rotation``) or ``(records, n)`` (``Offset``). Type 2: the velocity is ``dx/dtau / radius``.
    Type 3: pass ``velocity_coefficients`` of the same shape.

    ``position_scale`` multiplies the result, e.g. ``position_scale=1000`` for kilometres to
    metres (rates are scaled consistently); ``init`` and ``intlen`` are in the query's seconds.

    ``copy=False`` uses float64 coefficient arrays (either byte order) as given, without the
    copy and the finiteness check: for read-only views of a memory-mapped file (an SPK's
    records are then read only where queried). The caller vouches they never change.
    """

    def __init__(
        self,
        relation_type: type[Relationship],
        init: float,
        intlen: float,
        coefficients: Any,
        *,
        velocity_coefficients: Any = None,
        rotation: Any = None,
        covariance: Any = None,
        position_scale: float = 1.0,
        name: str = "chebyshev",
        extrapolation: Extrapolation = "raise",
        copy: bool = True,
    ) -> None:
        super().__init__(relation_type, name=name, extrapolation=extrapolation)
        k = _vector_type(relation_type, name)
        take = as_float_array if copy else _float_view
        c = take(coefficients, "coefficients")
        if k == 1 and c.ndim == 2:
            c = c[..., None]
        if c.ndim != 3 or c.shape[2] != k or c.shape[0] < 1 or c.shape[1] < 1:
            raise ShapeError(f"{name}: expected coefficients of shape (records, n, {k}) with at "
                             f"least one record of at least one coefficient, got {c.shape}")
        if copy:
            check_finite(c, "coefficients")
        vc = None
        if velocity_coefficients is not None:
            vc = take(velocity_coefficients, "velocity_coefficients")
            if k == 1 and vc.ndim == 2:
                vc = vc[..., None]
            if vc.ndim != 3 or vc.shape[0] != c.shape[0] or vc.shape[2] != k or vc.shape[1] < 1:
                raise ShapeError(
                    f"{name}: velocity_coefficients must have shape (records, m, {k}) with "
                    f"{c.shape[0]} records, got {vc.shape}"
                )
            if copy:
                check_finite(vc, "velocity_coefficients")
        il = check_number(intlen, f"{name}: intlen (seconds per record)")
        if not il > 0:
            raise InvalidArgumentError(
                f"{name}: intlen must be a positive number of seconds per record; got {il!r}"
            )
        scale = check_number(position_scale, f"{name}: position_scale")
        if scale == 0:
            raise InvalidArgumentError(f"{name}: position_scale must be nonzero; got 0")
        self.init = as_time(init, f"{name} init")
        self.intlen = il
        keep = frozen if copy else _read_only
        self.coefficients = keep(c)
        self.velocity_coefficients = None if vc is None else keep(vc)
        self.position_scale = scale
        self._rotation = _fixed_rotation(rotation)
        self._covariance = _checked_cov(relation_type, covariance, name)

    @property
    def coverage(self) -> tuple[float, float]:
        return self.init, self.init + self.intlen * self.coefficients.shape[0]

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        return (self._covariance,)

    def _analytic(self) -> tuple[str, dict[str, Any]] | None:
        if self.relation_type is not Transform:
            return None
        lo, hi = self.coverage
        return "chebyshev", {
            "coefficients": self.coefficients,
            "velocity_coefficients": self.velocity_coefficients, "init": self.init,
            "intlen": self.intlen, "scale": self.position_scale,
            "rotation": _EYE3 if self._rotation is None else self._rotation,
            "start": lo, "end": hi, "cov": self._covariance,
        }

    def _inside(self, tt: FloatArray) -> Relationship:
        n_rec = self.coefficients.shape[0]
        r = np.clip(np.floor((tt - self.init) / self.intlen).astype(np.int64), 0, n_rec - 1)
        radius = 0.5 * self.intlen
        mid = self.init + (r + 0.5) * self.intlen
        tau = (tt - mid) / radius
        x, dx = chebyshev(self.coefficients[r], tau)
        if self.velocity_coefficients is not None:
            v, _ = chebyshev(self.velocity_coefficients[r], tau)
        else:
            v = dx / radius
        s = self.position_scale
        return _assemble(self.relation_type, x * s, v * s, self._rotation, self._covariance)


class PiecewiseTimeline(Timeline):
    """Timelines joined over non-overlapping coverage windows, in time order.

    Each piece answers the times in its own coverage (a shared endpoint goes to the later
    piece); a time in a gap between pieces raises :class:`~gsv.errors.TimelineRangeError`.
    The pieces' coverage is read as it is now (a sampled piece that grows, or whose window
    moves, answers its new times); a piece grown into the next one's window answers only until
    the next one starts.
    """

    def __init__(
        self,
        pieces: Sequence[Timeline],
        *,
        name: str = "piecewise",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        if isinstance(pieces, Timeline | str) or not isinstance(pieces, Sequence):
            raise ArgumentTypeError(
                f"{name}: pieces must be a list of timelines; got {type(pieces).__name__}"
            )
        pieces = list(pieces)
        if not pieces:
            raise InvalidArgumentError(f"{name}: needs at least one piece; got none")
        for p in pieces:
            if not isinstance(p, Timeline):
                raise ArgumentTypeError(
                    f"{name}: pieces must be timelines; got {type(p).__name__} {p!r}"
                )
        rt = pieces[0].relation_type
        for p in pieces:
            if p.relation_type is not rt:
                raise InvalidRelationshipError(
                    f"{name}: pieces must share one relationship type; {rt.__name__} and "
                    f"{p.relation_type.__name__}"
                )
        ordered = sorted(pieces, key=lambda p: p.coverage[0])
        for a, b in itertools.pairwise(ordered):
            if b.coverage[0] < a.coverage[1]:
                raise InvalidArgumentError(
                    f"{name}: pieces {a.name!r} {a.coverage} and {b.name!r} {b.coverage} overlap"
                )
        super().__init__(rt, name=name, extrapolation=extrapolation)
        self.pieces = tuple(ordered)
        self._bounds_key: tuple[int, ...] | None = None
        self._bounds_now: tuple[tuple[Timeline, ...], FloatArray, FloatArray] | None = None

    def _bounds(self) -> tuple[tuple[Timeline, ...], FloatArray, FloatArray]:
        """The pieces in order of their coverage now, with its starts and ends (recomputed
        when a piece's version changes: a sampled piece grows, its window moves)."""
        key = tuple(p.version for p in self.pieces)
        got = self._bounds_now
        if got is None or key != self._bounds_key:
            order = tuple(sorted(self.pieces, key=lambda p: p.coverage[0]))
            got = (order, np.array([p.coverage[0] for p in order]),
                   np.array([p.coverage[1] for p in order]))
            self._bounds_now, self._bounds_key = got, key  # (one tuple: readers see one)
        return got

    @property
    def coverage(self) -> tuple[float, float]:
        _, starts, ends = self._bounds()
        return float(starts[0]), float(ends[-1])

    @property
    def version(self) -> int:
        return self._version + sum(p.version for p in self.pieces)

    def covers(self, t: Any) -> BoolArray:
        tt = as_times(t, f"{self.name}.covers")
        _, starts, ends = self._bounds()
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(self.pieces) - 1)
        inside: BoolArray = (tt >= starts[idx]) & (tt <= ends[idx])
        if self.extrapolation == "hold":
            lo, hi = self.coverage
            inside = inside | (tt < lo) | (tt > hi)
        return inside

    def _inside(self, tt: FloatArray) -> Relationship:
        if tt.ndim == 0:
            return self._inside(tt.reshape(1))[0]
        pieces, starts, ends = self._bounds()
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(pieces) - 1)
        gap = tt > ends[idx]
        if np.any(gap):
            j = int(np.ravel(idx[gap])[0])
            raise range_error(
                self.name, tt[gap], (float(starts[0]), float(ends[-1])),
                gap=f"between pieces {pieces[j].name!r} (ends {float(ends[j])!r}) "
                f"and {pieces[j + 1].name!r} (starts {float(starts[j + 1])!r})",
            )
        parts: list[tuple[BoolArray, Relationship]] = []
        for j in np.unique(idx):
            mask = idx == j
            parts.append((mask, pieces[int(j)]._query(tt[mask])[0]))
        if len(parts) == 1:
            return parts[0][1]
        return merge(self.relation_type, tt.shape, parts)


__all__ = [
    "ChebyshevTimeline",
    "ConstantRateRotation",
    "ConstantTimeline",
    "PiecewiseTimeline",
    "PolynomialTimeline",
    "chebyshev",
]
