"""Transform: a batch of 6-DOF rigid transforms (SE(3)) with covariance."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray
from ..errors import (
    BatchShapeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    NonFiniteError,
    NotOnManifoldError,
    ShapeError,
)
from . import _se3
from ._base import Relationship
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
from ._core import RelationshipCore, hermite

#: How far a rotation may be from orthonormal (max |R^T R - I|) or a quaternion from unit norm.
ROTATION_TOL = 1e-6

#: read-only identities (a copy of _EYE4 is the identity's parameters; _EYE6 is d(a@b)/da)
_EYE3 = np.eye(3)
_EYE4 = np.eye(4)
_EYE6 = np.eye(6)
for _e in (_EYE3, _EYE4, _EYE6):
    _e.flags.writeable = False


def hermite_turn(phi1: FloatArray, w0: FloatArray, w1: FloatArray, dt: FloatArray) -> FloatArray:
    """The rotation vector of an interval of Hermite interpolation: ``Log(C0ᵀ C1)`` (the short
    way, |φ| <= π) or the long way round, ``φ - 2π φ/|φ|``, whichever is nearer the turn the
    samples' rates say, ``(w0 + w1) / 2 · dt`` (both in the first sample's axes): 3.2 rad in
    1 s at 3.2 rad/s is the long way, where the short way turned backwards against both rates.
    (Beyond one of the two, more than 2π between samples, interpolation cannot tell.)"""
    turn = 0.5 * (w0 + w1) * np.asarray(dt)[..., None]
    angle = np.sqrt(np.einsum("...i,...i->...", phi1, phi1))
    safe = np.where(angle > 1e-12, angle, 1.0)
    long = phi1 - (2.0 * np.pi / safe)[..., None] * phi1
    d_short = np.einsum("...i,...i->...", turn - phi1, turn - phi1)
    d_long = np.einsum("...i,...i->...", turn - long, turn - long)
    use = (angle > 1e-12) & (d_long < d_short)
    out: FloatArray = np.where(use[..., None], long, phi1)
    return out


class TransformCore(RelationshipCore["Transform"]):
    """The core of :class:`Transform`: SE(3) with a left perturbation over ``(rho, phi)``."""

    param_shape = (4, 4)
    dof = 6
    left_jacobian_is_identity = True

    def identity_params(self) -> FloatArray:
        return _EYE4.copy()

    def compose_params(self, a: FloatArray, b: FloatArray) -> FloatArray:
        out: FloatArray = a @ b
        return out

    def inverse_params(self, a: FloatArray) -> FloatArray:
        return _se3.inverse(a)

    def perturb(self, p: FloatArray, delta: FloatArray) -> FloatArray:
        out: FloatArray = _se3.exp(delta) @ p
        return out

    def interpolate_covariance(
        self, c0: FloatArray, c1: FloatArray, s: FloatArray, a: FloatArray, b: FloatArray,
        p: FloatArray | None,
    ) -> FloatArray:
        """Linear in the position/attitude errors, not in (rho, phi): each sample's
        covariance moved to the interpolated pose's lever arm, ``K Σ Kᵀ`` with ``K = [[I,
        hat(t_p - t_i)], [0, I]]``, then blended. Linear in (rho, phi) carried the samples'
        lever arms: 18 m midway between two 5 m fixes 2 km apart, 288 m between 1 m orbit
        fixes 3700 km from Mars's centre."""
        pos = (a[..., :3, 3] + s[..., None] * (b[..., :3, 3] - a[..., :3, 3]) if p is None
               else p[..., :3, 3])
        m0 = _moved_covariance(c0, pos - a[..., :3, 3])
        m1 = _moved_covariance(c1, pos - b[..., :3, 3])
        out: FloatArray = m0 + s[..., None, None] * (m1 - m0)
        return out

    def error_coordinates(self, p: FloatArray) -> FloatArray:
        """Position and attitude errors ``(dp, phi) = (rho - t x phi, phi)`` at the pose ``p``:
        far from the frame's origin the (rho, phi) covariance carries the lever arm (condition
        numbers near 1e14 at 1e6 m), the position/attitude one does not."""
        t = p[..., :3, 3]
        out = np.zeros(t.shape[:-1] + (6, 6))
        out[..., :, :] = np.eye(6)
        out[..., :3, 3:] = -_se3.hat(t)
        return out

    def difference(self, p: FloatArray, q: FloatArray) -> FloatArray:
        return _se3.log(q @ _se3.inverse(p))

    def compose_jacobians(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        # Left perturbation: Exp(da) A Exp(db) B = Exp(da) Exp(Ad(A) db) A B.
        jb = _se3.adjoint(a)
        ab, bb = a.shape[:-2], b.shape[:-2]
        batch = ab if ab == bb else np.broadcast_shapes(ab, bb)
        if not batch:  # one value: the read-only identity itself, no broadcast views
            jb.flags.writeable = False
            return _EYE6, jb
        ja = np.broadcast_to(_EYE6, batch + (6, 6))
        return ja, np.broadcast_to(jb, batch + (6, 6))

    def inverse_jacobian(self, a: FloatArray) -> FloatArray:
        out: FloatArray = -_se3.adjoint(_se3.inverse(a))
        return out

    def interpolate_params(self, a: FloatArray, b: FloatArray, s: FloatArray) -> FloatArray:
        """Linear in translation, geodesic (slerp) in rotation, as ROS tf2."""
        return _slerp(a, b, self.interval_data(a, b), s)[0]

    def interpolation_derivative(
        self, a: FloatArray, b: FloatArray, s: FloatArray, dt: FloatArray
    ) -> FloatArray:
        """Exact rate of the linear + slerp interpolant: v = (t1 - t0)/dt, w = C0 phi / dt."""
        step, pos = _lerp(a, b, s)
        return _slerp_rate(a[..., :3, :3], self.interval_data(a, b), step, pos, dt)

    def interval_data(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """Rotation vector from sample a's attitude to b's, in a's axes: Log(C_aᵀ C_b)."""
        return _se3.so3_log(np.swapaxes(a[..., :3, :3], -1, -2) @ b[..., :3, :3])

    def interpolate_interval(
        self,
        a: FloatArray,
        b: FloatArray,
        data: FloatArray | None,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, Any]:
        """Linear translation and slerp rotation (as tf2), with the interpolant's exact rate
        (deferred: computed when read)."""
        phi = self.interval_data(a, b) if data is None else data
        out, step, pos = _slerp(a, b, phi, s)
        return out, _deferred_rate(a[..., :3, :3], phi, step, pos, dt)

    def interpolate_many(self, parts: list[tuple[Any, ...]]) -> list[tuple[FloatArray, Any]]:
        """Slerp several single-valued edges at one time in one stacked call of the same
        ``_slerp`` (element-wise the same arithmetic, so the results equal one
        ``interpolate_interval`` per part)."""
        if len(parts) < 2 or any(p[0].shape != (4, 4) or p[1].shape != (4, 4) for p in parts):
            return super().interpolate_many(parts)
        shapes = {(np.shape(p[3]), np.shape(p[4])) for p in parts}
        if len(shapes) != 1:
            return super().interpolate_many(parts)
        a = np.stack([p[0] for p in parts])
        b = np.stack([p[1] for p in parts])
        phi = np.stack([
            self.interval_data(p[0], p[1]) if p[2] is None else p[2] for p in parts
        ])
        s = np.stack([np.asarray(p[3], dtype=np.float64) for p in parts])
        # parts' s may carry batch axes: move the edge axis behind them, as one batch
        k = s.ndim - 1
        if k:
            a = np.expand_dims(a, tuple(range(1, k + 1)))
            b = np.expand_dims(b, tuple(range(1, k + 1)))
            phi = np.expand_dims(phi, tuple(range(1, k + 1)))
        out, step, pos = _slerp(a, b, phi, s)
        ca = a[..., :3, :3]
        return [
            (out[i], _deferred_rate(ca[i], phi[i], step[i], pos[i], parts[i][4]))
            for i in range(len(parts))
        ]

    def transport(self, before: FloatArray, factor: FloatArray, v: FloatArray) -> FloatArray:
        """``Ad(before) v`` without forming 6x6 matrices."""
        c = before[..., :3, :3]
        t = before[..., :3, 3]
        rho = np.einsum("...ij,...j->...i", c, v[..., :3])
        phi = np.einsum("...ij,...j->...i", c, v[..., 3:])
        return np.concatenate([rho + _se3.cross(t, phi), phi], axis=-1)

    def transport_inverse(self, a: FloatArray, v: FloatArray) -> FloatArray:
        """``-Ad(a⁻¹) v``."""
        ct = np.swapaxes(a[..., :3, :3], -1, -2)
        t_inv = -np.einsum("...ij,...j->...i", ct, a[..., :3, 3])
        rho = np.einsum("...ij,...j->...i", ct, v[..., :3])
        phi = np.einsum("...ij,...j->...i", ct, v[..., 3:])
        return -np.concatenate([rho + _se3.cross(t_inv, phi), phi], axis=-1)

    def hermite_params(
        self,
        a: FloatArray,
        b: FloatArray,
        ra: FloatArray,
        rb: FloatArray,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Cubic Hermite in translation (with the samples' velocities) and in the rotation vector
        relative to the first sample's attitude (with the samples' angular velocities)."""
        t0, t1 = a[..., :3, 3], b[..., :3, 3]
        w0, w1 = ra[..., 3:], rb[..., 3:]
        v0 = ra[..., :3] + _se3.cross(w0, t0)
        v1 = rb[..., :3] + _se3.cross(w1, t1)
        pos, vel = hermite(t0, t1, v0, v1, s, dt)
        c0, c1 = a[..., :3, :3], b[..., :3, :3]
        rel = np.swapaxes(c0, -1, -2) @ c1
        # body-frame rates as derivatives of the rotation vector phi(t), C(t) = C0 Exp(phi(t))
        dphi0 = np.einsum("...ji,...j->...i", c0, w0)
        phi1 = hermite_turn(_se3.so3_log(rel), dphi0, np.einsum("...ji,...j->...i", c0, w1), dt)
        jr_inv1 = np.swapaxes(_se3.left_jacobian_inverse(phi1), -1, -2)
        dphi1 = np.einsum("...ij,...j->...i", jr_inv1, np.einsum("...ji,...j->...i", c1, w1))
        zero = np.zeros_like(phi1)
        phi, dphi = hermite(zero, phi1, dphi0, dphi1, s, dt)
        shape = np.broadcast_shapes(a.shape, b.shape, s.shape + (4, 4))
        c = c0 @ _se3.so3_exp(phi)
        out = np.zeros(shape)
        out[..., :3, :3] = c
        out[..., :3, 3] = pos
        out[..., 3, 3] = 1.0
        jr = np.swapaxes(_se3.left_jacobian(phi), -1, -2)
        w = np.einsum("...ij,...j->...i", c, np.einsum("...ij,...j->...i", jr, dphi))
        return out, np.concatenate([vel - _se3.cross(w, pos), w], axis=-1)

    def uncertainty_terms(
        self, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """``[("position", σ, "m"), ("attitude", σ, "rad")]``: the 3-D RMS errors, roots of the
        traces of the position covariance of B in A (not the rho block) and of the attitude
        (phi) covariance."""
        c = np.asarray(covariance, dtype=np.float64)
        m = np.zeros((3, 6))
        m[:, :3] = np.eye(3)
        m[:, 3:] = -_se3.hat(np.asarray(params, dtype=np.float64)[:3, 3])
        pos = float(np.trace(m @ c @ m.T))
        att = float(np.trace(c[3:, 3:]))
        return [
            ("position", float(np.sqrt(np.clip(pos, 0.0, None))), "m"),
            ("attitude", float(np.sqrt(np.clip(att, 0.0, None))), "rad"),
        ]

    def check_params(self, p: FloatArray) -> FloatArray:
        off = float(np.abs(p[..., 3, :] - _BOTTOM_ROW).max(initial=0.0))
        if off > 1e-9:
            raise NotOnManifoldError(
                f"last row of a homogeneous transform must be (0, 0, 0, 1); it is off by {off:.3g}"
            )
        out = np.array(p)
        if _rotation_off(p[..., :3, :3], "rotation block") > _ORTHONORMAL:
            out[..., :3, :3] = _nearest_rotation(p[..., :3, :3])
        out[..., 3, :] = _BOTTOM_ROW
        return out


class Transform(Relationship):
    """A batch of rigid transforms ``T_A_B``: the pose of frame B expressed in frame A.

    Notation conventions
    --------------------
    - ``T_A_B`` maps coordinates of a point given in B into A: ``p_A = T_A_B.apply(p_B)``.
    - Composition reads so that inner frames cancel: ``T_A_C = T_A_B @ T_B_C``;
      ``T_B_A = T_A_B.inv()``.
    - Quaternions are scalar-last ``(x, y, z, w)``; ``rotation`` is a SciPy ``Rotation``.
    - The covariance is 6x6 over the tangent vector ``xi = (rho, phi)``, translation first, with a
      *left* perturbation ``T = Exp(xi) @ T_mean``: the perturbation lives in frame A.
      ``@`` propagates it to first order treating its operands as independent; ``inv()`` is exact.
      Its first 3x3 block is *rho*, **not** the position uncertainty of B in A: read that with
      ``position_covariance()`` / ``position_std()``, the attitude (``phi``, about A's axes) with
      ``attitude_covariance()`` / ``attitude_std()``; state them with the constructors'
      ``position_std=`` / ``attitude_std=`` (or ``position_covariance=`` /
      ``attitude_covariance=``).
    - Rates (optional): ``velocity`` is d(translation)/dt, the velocity of B's origin relative to
      A, in A's axes; ``angular_velocity`` is B's angular velocity relative to A, in A's axes
      (``dC/dt = hat(w) C``). They are stored as the left tangent rate
      ``derivative = (v - w x t, w)`` and propagate exactly through ``@`` and ``inv()``.

    Invariants: parameters are (..., 4, 4) homogeneous matrices with an orthonormal, right-handed
    rotation block and last row (0, 0, 0, 1); arrays are read-only.
    """

    core: ClassVar[TransformCore] = TransformCore()
    __slots__ = ()

    # ------------------------------------------------------------------ constructors
    def __init__(self, matrix: Any, covariance: Any = None, derivative: Any = None) -> None:
        super().__init__(matrix, covariance, derivative)

    @classmethod
    def from_matrix(
        cls,
        m: Any,
        covariance: Any = None,
        *,
        position_std: Any = None,
        attitude_std: Any = None,
        position_covariance: Any = None,
        attitude_covariance: Any = None,
    ) -> Transform:
        """From (..., 4, 4) homogeneous matrices (validated: orthonormal rotation block).

        The uncertainty is either ``covariance`` (over ``xi = (rho, phi)``) or the pose
        uncertainty keywords of :meth:`from_components`."""
        if not _any_pose_uncertainty(position_std, attitude_std, position_covariance,
                                     attitude_covariance):
            return cls(m, covariance)
        _refuse_both(covariance)
        exact = cls(m)
        cov = pose_uncertainty_to_xi(exact.translation, exact.shape, position_std, attitude_std,
                                     position_covariance, attitude_covariance)
        return cls._new(np.array(exact._params), cov)

    @classmethod
    def from_components(
        cls,
        translation: Any = (0.0, 0.0, 0.0),
        rotation: Any = None,
        covariance: Any = None,
        velocity: Any = None,
        angular_velocity: Any = None,
        *,
        position_std: Any = None,
        attitude_std: Any = None,
        position_covariance: Any = None,
        attitude_covariance: Any = None,
    ) -> Transform:
        """From a translation (..., 3) and a rotation: a SciPy ``Rotation`` or (..., 4) quaternions
        ``(x, y, z, w)``. ``None`` means no rotation. Quaternions must be unit within 1e-6.
        ``velocity`` and ``angular_velocity`` (..., 3), in A's axes, give the rate; if one is
        given the other defaults to zero.

        The uncertainty is stated one of two ways, never both:

        - ``covariance`` (..., 6, 6) over the tangent vector ``xi = (rho, phi)`` of the left
          perturbation ``T = Exp(xi) T_mean``. Its first block is *rho*, not the position:
          the position error is ``rho - t x phi`` (see :meth:`position_covariance`).
        - the pose uncertainty: ``position_std`` (scalar or (..., 3), metres, per axis of A) or
          ``position_covariance`` (..., 3, 3), the uncertainty of B's origin in A; and
          ``attitude_std`` (scalar or (..., 3), radians) or ``attitude_covariance``
          (..., 3, 3), the rotation error ``phi`` in A's axes (``C = Exp(phi) C_mean``). The
          two are independent; either may be left out (zero). They are converted exactly to
          the ``xi`` covariance by ``rho = dt + t x phi``.

        >>> T = Transform.from_components([2.0, 0, 0], position_std=0.01, attitude_std=0.001)
        >>> bool(np.allclose(T.position_std(), 0.01)), bool(np.allclose(T.attitude_std(), 0.001))
        (True, True)
        """
        if (velocity is None and angular_velocity is None and not _any_pose_uncertainty(
                position_std, attitude_std, position_covariance, attitude_covariance)):
            one = _one_pose(translation, rotation)
            if one is not None:  # one pose, valid: the same matrix the checks below make
                cov = check_covariance(covariance, 6, (), "Transform covariance")
                return cls._new(one, None if cov is None else readonly(cov), True, None)
        elif (velocity is None and angular_velocity is None and covariance is None
              and position_covariance is None and attitude_covariance is None):
            sp, sa = _plain_std(position_std), _plain_std(attitude_std)
            if sp is not None and sa is not None:
                one = _one_pose(translation, rotation)
                xi = None if one is None else _one_pose_xi(one[:3, 3].tolist(), sp, sa)
                if one is not None and xi is not False:  # Σ_xi in closed form
                    return cls._new(one, None if xi is True else xi, True, None)
        t = as_float_array(translation, "translation")
        tbatch = check_trailing(t, (3,), "translation")
        check_finite(t, "translation")
        if rotation is None:
            c = _EYE3  # only read (copied into the matrix)
            rbatch: tuple[int, ...] = ()
        elif isinstance(rotation, Rotation):
            c = np.asarray(rotation.as_matrix())
            rbatch = tuple(c.shape[:-2])
        else:
            q = as_float_array(rotation, "rotation quaternion")
            _refuse_matrix_as_quaternions(q)
            rbatch = check_trailing(q, (4,), "rotation quaternion (x, y, z, w)")
            check_finite(q, "rotation quaternion")
            norm = np.linalg.norm(q, axis=-1)
            off = float(np.max(np.abs(norm - 1.0), initial=0.0))
            if off > ROTATION_TOL:
                raise NotOnManifoldError(
                    f"rotation quaternion is not unit: its norm is off from 1 by {off:.3g} "
                    f"(tolerance {ROTATION_TOL:g}); quaternions are (x, y, z, w), scalar last. "
                    "A quaternion rounded to a few digits (as in ROS messages and files) is "
                    "one to normalize: q / np.linalg.norm(q, axis=-1, keepdims=True), or "
                    "pass Rotation.from_quat(q), which normalizes"
                )
            c = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(rbatch + (3, 3))
        batch = broadcast_batch(tbatch, rbatch, "translation and rotation")
        m = np.zeros(batch + (4, 4))
        m[..., :3, :3] = c
        m[..., :3, 3] = t
        m[..., 3, 3] = 1.0
        if _any_pose_uncertainty(position_std, attitude_std, position_covariance,
                                 attitude_covariance):
            _refuse_both(covariance)
            cov = pose_uncertainty_to_xi(np.broadcast_to(t, batch + (3,)), batch, position_std,
                                         attitude_std, position_covariance, attitude_covariance)
        else:
            cov = check_covariance(covariance, 6, batch, "Transform covariance")
        rate = None
        if velocity is not None or angular_velocity is not None:
            v = as_float_array(0.0 if velocity is None else velocity, "velocity")
            w = as_float_array(0.0 if angular_velocity is None else angular_velocity,
                               "angular_velocity")
            v = np.broadcast_to(v, v.shape if v.ndim else (3,))
            w = np.broadcast_to(w, w.shape if w.ndim else (3,))
            check_trailing(v, (3,), "velocity")
            check_trailing(w, (3,), "angular_velocity")
            check_finite(v, "velocity")
            check_finite(w, "angular_velocity")
            for x, name in ((v, "velocity"), (w, "angular_velocity")):
                xb = x.shape[:-1]
                if broadcast_batch(xb, batch, name) != batch:
                    raise BatchShapeError(
                        f"{name}: batch shape {fmt_shape(xb)} does not match the value's batch "
                        f"shape {fmt_shape(batch)}"
                    )
            eta = np.concatenate(np.broadcast_arrays(v - _se3.cross(w, t), w), axis=-1)
            rate = check_rate(eta, 6, batch, "Transform rate")
        return cls._new(m, None if cov is None else readonly(cov), True, rate)

    @classmethod
    def exp(cls, xi: Any, covariance: Any = None) -> Transform:
        """``Exp(xi)`` of (..., 6) tangent vectors ``(rho, phi)``."""
        x = as_float_array(xi, "tangent vector")
        batch = check_trailing(x, (6,), "tangent vector (rho, phi)")
        check_finite(x, "tangent vector")
        cov = check_covariance(covariance, 6, batch, "Transform covariance")
        with np.errstate(over="ignore", invalid="ignore"):
            m = _se3.exp(x)
        if not np.isfinite(m).all():  # a rotation angle of 1e300 rad has no sine
            raise NonFiniteError(
                "Transform.exp: the tangent vector is too large to exponentiate (a rotation "
                f"angle up to {float(np.max(np.abs(x[..., 3:]), initial=0.0)):.3g} rad, or a "
                "translation that overflows): reduce the rotation part modulo 2π")
        return cls._new(m, cov)

    # ------------------------------------------------------------------ readers
    @property
    def translation(self) -> FloatArray:
        """Translation of B's origin in A, (..., 3)."""
        return self._params[..., :3, 3]

    def position_covariance(self) -> FloatArray:
        """Covariance of the position of B's origin in A (in A's axes, m²), (..., 3, 3).

        This is **not** the first 3x3 block of :attr:`covariance`: under the left perturbation
        ``T = Exp(xi) T_mean`` with ``xi = (rho, phi)``, the position is
        ``t = t_mean + rho - t_mean x phi`` to first order, so its covariance is ``M Σ Mᵀ`` with
        ``M = [I, -hat(t_mean)]``. NaN where the value is unknown; zero when exactly known."""
        cov = self.covariance
        m = np.zeros(self.shape + (3, 6))
        m[..., :, :3] = np.eye(3)
        m[..., :, 3:] = -_se3.hat(self.translation)
        out: FloatArray = m @ cov @ np.swapaxes(m, -1, -2)
        return readonly(0.5 * (out + np.swapaxes(out, -1, -2)))

    def attitude_covariance(self) -> FloatArray:
        """Covariance of the attitude error ``phi`` (rad²), (..., 3, 3): the rotation vector of
        ``C C_meanᵀ``, a small rotation about **A's axes** (the left perturbation's ``phi``
        block of :attr:`covariance`)."""
        return readonly(np.array(self.covariance[..., 3:, 3:]))

    def position_std(self) -> FloatArray:
        """Standard deviation of B's position in A per axis of A (m), (..., 3): the root of the
        diagonal of :meth:`position_covariance`. ``sqrt(sum(position_std()**2))`` is the 3-D
        RMS position error."""
        out: FloatArray = np.sqrt(np.clip(np.diagonal(self.position_covariance(), 0, -2, -1),
                                          0.0, None))
        return readonly(out)

    def attitude_std(self) -> FloatArray:
        """Standard deviation of the attitude error about each of A's axes (rad), (..., 3)."""
        out: FloatArray = np.sqrt(np.clip(np.diagonal(self.attitude_covariance(), 0, -2, -1),
                                          0.0, None))
        return readonly(out)

    @property
    def velocity(self) -> FloatArray | None:
        """d(translation)/dt in A's axes, (..., 3); None when the rate is not tracked."""
        if self._rate is None:
            return None
        out: FloatArray = self._rate[..., :3] + _se3.cross(self._rate[..., 3:], self.translation)
        return out

    @property
    def angular_velocity(self) -> FloatArray | None:
        """Angular velocity of B relative to A in A's axes, (..., 3); None when not tracked."""
        return None if self._rate is None else self._rate[..., 3:]

    def as_state(self) -> FloatArray:
        """Position and velocity of B's origin in A, (..., 6), like a SPICE state vector."""
        v = self.velocity
        if v is None:
            raise InvalidRelationshipError(
                "this Transform does not carry a rate, so it has no velocity to report; build it "
                "with velocity= (from_components) or read it from a timeline that tracks rates"
            )
        return np.concatenate([self.translation, v], axis=-1)

    @property
    def rotation(self) -> Rotation:
        """Rotation from B's axes to A's, as a SciPy ``Rotation`` with the batch shape."""
        # stored matrices were made orthonormal on the way in
        return Rotation.from_matrix(self._params[..., :3, :3], assume_valid=True)

    def as_matrix(self) -> FloatArray:
        """A copy of the (..., 4, 4) homogeneous matrices."""
        return np.array(self._params)

    def as_quat(self) -> FloatArray:
        """Rotation quaternions (..., 4), scalar last ``(x, y, z, w)``."""
        out: FloatArray = np.asarray(self.rotation.as_quat())
        return out

    def log(self) -> FloatArray:
        """Tangent vectors ``(rho, phi)`` with ``Transform.exp(T.log()) == T``, (..., 6)."""
        return _se3.log(self._params)

    def adjoint(self) -> FloatArray:
        """``Ad(T) = [[C, t^ C], [0, C]]``, (..., 6, 6)."""
        return _se3.adjoint(self._params)

    def apply(self, points: Any) -> FloatArray:
        """Map points given in B into A: ``p_A = R p_B + t``; (..., 3) broadcast with the batch."""
        p = as_float_array(points, "points")
        check_trailing(p, (3,), "points")
        check_finite(p, "points")
        broadcast_batch(self.shape, p.shape[:-1], "Transform.apply")
        out: FloatArray = (
            np.einsum("...ij,...j->...i", self._params[..., :3, :3], p) + self._params[..., :3, 3]
        )
        return out

    def rotate(self, vectors: Any) -> FloatArray:
        """Express free vectors (directions, velocities) given in B in A: ``v_A = R v_B``."""
        v = as_float_array(vectors, "vectors")
        check_trailing(v, (3,), "vectors")
        check_finite(v, "vectors")
        broadcast_batch(self.shape, v.shape[:-1], "Transform.rotate")
        out: FloatArray = np.einsum("...ij,...j->...i", self._params[..., :3, :3], v)
        return out

    def _repr_body(self) -> str:
        with np.printoptions(precision=6, suppress=True, threshold=12):
            if not self.is_known and self.single:
                return "unknown"
            t = np.array2string(self.translation, separator=", ").replace("\n", "")
            q = np.array2string(self.as_quat(), separator=", ").replace("\n", "")
            return f"translation={t}, quat_xyzw={q}"


def _any_pose_uncertainty(*args: Any) -> bool:
    return any(a is not None for a in args)


def _refuse_both(covariance: Any) -> None:
    if covariance is not None:
        raise InvalidArgumentError(
            "give the uncertainty either as covariance= (over xi = (rho, phi)) or as "
            "position_std= / attitude_std= / position_covariance= / attitude_covariance=, "
            "not both"
        )


def _block(std: Any, cov: Any, batch: tuple[int, ...], what: str, unit: str) -> FloatArray:
    """A (batch, 3, 3) covariance from ``{what}_std`` (scalar or (..., 3)) or
    ``{what}_covariance`` (..., 3, 3); zero when neither is given."""
    if std is not None and cov is not None:
        raise InvalidArgumentError(
            f"give {what}_std= or {what}_covariance=, not both"
        )
    if cov is not None:
        c = check_covariance(cov, 3, batch, f"{what}_covariance")
        return np.zeros(batch + (3, 3)) if c is None else c
    if std is None:
        return np.zeros(batch + (3, 3))
    s = as_float_array(std, f"{what}_std")
    check_finite(s, f"{what}_std")
    if s.ndim == 0:
        s = np.broadcast_to(s, (3,))
    sbatch = check_trailing(s, (3,), f"{what}_std ({unit}; a scalar or per axis (..., 3))")
    if broadcast_batch(sbatch, batch, f"{what}_std") != batch:
        raise BatchShapeError(
            f"{what}_std: batch shape {fmt_shape(sbatch)} does not match the value's batch "
            f"shape {fmt_shape(batch)}"
        )
    if np.any(s < 0):
        raise InvalidArgumentError(
            f"{what}_std must be >= 0 ({unit}); got {float(np.min(s)):.6g}"
        )
    with np.errstate(over="ignore"):
        var = np.broadcast_to(s**2, batch + (3,))
    check_finite(var, f"{what}_std squared (the variance)")
    out: FloatArray = var[..., :, None] * np.eye(3)
    return out


def pose_uncertainty_to_xi(
    t: FloatArray,
    batch: tuple[int, ...],
    position_std: Any,
    attitude_std: Any,
    position_covariance: Any,
    attitude_covariance: Any,
) -> FloatArray | None:
    """The (rho, phi) covariance of a pose whose position (of B in A) and attitude (phi, about
    A's axes) errors are independent with the given covariances: ``rho = dt + hat(t) phi``,
    so ``Σ_xi = N diag(P, Q) Nᵀ`` with ``N = [[I, hat(t)], [0, I]]``. None when all zero."""
    p = _block(position_std, position_covariance, batch, "position", "m")
    q = _block(attitude_std, attitude_covariance, batch, "attitude", "rad")
    errors = np.zeros(batch + (6, 6))  # diag(P, Q), moved to the lever arm t
    errors[..., :3, :3] = p
    errors[..., 3:, 3:] = q
    with np.errstate(over="ignore", invalid="ignore"):
        out = _moved_covariance(errors, np.broadcast_to(t, batch + (3,)))
    if not np.any(out):
        return None
    out = 0.5 * out + 0.5 * np.swapaxes(out, -1, -2)  # (no overflow near the float range)
    check_finite(out, "Transform covariance (from the pose uncertainty)")
    return readonly(out)


def _refuse_matrix_as_quaternions(q: FloatArray) -> None:
    """A rotation matrix given where quaternions belong: a (..., 3, 3) one is refused by shape
    anyway (say what to pass); a 4x4 homogeneous matrix would read as four quaternions, its
    rows (one of them a 180° turn): refused."""
    if q.ndim >= 2 and q.shape[-2:] == (3, 3):
        raise ShapeError(
            "rotation: a (3, 3) matrix is not a quaternion (x, y, z, w); pass "
            "Rotation.from_matrix(m) (scipy.spatial.transform), or use Transform.from_matrix "
            "for a 4x4 homogeneous matrix")
    if q.shape == (4, 4) and np.array_equal(q[3], [0.0, 0.0, 0.0, 1.0]) and np.allclose(
            q[:3, :3] @ q[:3, :3].T, np.eye(3), atol=1e-6):
        raise ShapeError(
            "rotation: this (4, 4) array is a homogeneous transform matrix, not four "
            "quaternions (x, y, z, w); use Transform.from_matrix(m), or pass "
            "Rotation.from_matrix(m[:3, :3])")


def _plain_std(x: Any) -> float | None:
    """A standard deviation given as one plain number >= 0 whose square is finite (None given:
    0.0); None for anything else (the full checks then decide)."""
    if x is None:
        return 0.0
    if not isinstance(x, float) and (type(x) is not int or isinstance(x, bool)):
        return None
    f = float(x)
    return f if f >= 0.0 and math.isfinite(f * f) else None


def _one_pose_xi(t: list[float], sp: float, sa: float) -> FloatArray | bool:
    """:func:`pose_uncertainty_to_xi` of one pose at ``t`` with isotropic position and
    attitude standard deviations ``sp`` (m) and ``sa`` (rad): ``[[P + H Q Hᵀ, H Q], [Q Hᵀ,
    Q]]`` with ``P = sp² I``, ``Q = sa² I``, ``H = hat(t)`` (so ``H Hᵀ = |t|² I - t tᵀ``), in
    Python floats; True when both are 0 (no covariance); False where a number overflows (the
    full path then says so)."""
    p, q = sp * sp, sa * sa
    if p == 0.0 and q == 0.0:
        return True
    x, y, z = t
    n2 = x * x + y * y + z * z
    qx, qy, qz = q * x, q * y, q * z
    out = np.array([
        [p + q * n2 - qx * x, -qx * y, -qx * z, 0.0, -qz, qy],
        [-qx * y, p + q * n2 - qy * y, -qy * z, qz, 0.0, -qx],
        [-qx * z, -qy * z, p + q * n2 - qz * z, -qy, qx, 0.0],
        [0.0, qz, -qy, q, 0.0, 0.0],
        [-qz, 0.0, qx, 0.0, q, 0.0],
        [qy, -qx, 0.0, 0.0, 0.0, q],
    ])
    if not np.isfinite(out).all():
        return False
    return readonly(out)


def _floats(x: Any, n: int) -> list[float] | None:
    """``x`` as ``n`` finite Python floats when it is plainly that (a list, tuple or float64
    array of ``n`` real numbers); None for anything else (the full checks then decide)."""
    if isinstance(x, np.ndarray):
        if x.shape != (n,) or x.dtype != np.float64:
            return None
        vals: list[Any] = x.tolist()
    elif type(x) in (list, tuple) and len(x) == n:
        vals = list(x)
    else:
        return None
    out = []
    for v in vals:
        if not isinstance(v, float) and (type(v) is not int or isinstance(v, bool)):
            return None
        f = float(v)
        if not math.isfinite(f):
            return None
        out.append(f)
    return out


def _one_pose(translation: Any, rotation: Any) -> FloatArray | None:
    """The hot path of :meth:`Transform.from_components` for one pose given as 3 + 4 plain
    numbers (or no rotation): its matrix by SciPy's normalization and quaternion formula, in
    the same order (what the full path makes, to rounding), or None to take the full path
    (anything else, and a norm near the tolerance, where the full path decides)."""
    t = _floats(translation, 3)
    if t is None:
        return None
    if rotation is None:
        return np.array([[1.0, 0.0, 0.0, t[0]], [0.0, 1.0, 0.0, t[1]],
                         [0.0, 0.0, 1.0, t[2]], [0.0, 0.0, 0.0, 1.0]])
    q = _floats(rotation, 4)
    if q is None:
        return None
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(n - 1.0) < 0.5 * ROTATION_TOL:
        return None
    x, y, z, w = x / n, y / n, z / n, w / n
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array([
        [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw), t[0]],
        [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw), t[1]],
        [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2, t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ])


def _moved_covariance(c: FloatArray, d: FloatArray) -> FloatArray:
    """``K c Kᵀ`` with ``K = [[I, hat(d)], [0, I]]``: a (rho, phi) covariance of a pose with the
    same position and attitude errors at a pose displaced by ``d`` (rho = dp + t x phi)."""
    h = _se3.hat(d)
    a, b, q = c[..., :3, :3], c[..., :3, 3:], c[..., 3:, 3:]
    hq = h @ q
    hb = h @ np.swapaxes(b, -1, -2)
    out = np.empty(np.broadcast_shapes(c.shape, h.shape[:-2] + (6, 6)))
    out[..., :3, :3] = a + hb + np.swapaxes(hb, -1, -2) + hq @ np.swapaxes(h, -1, -2)
    out[..., :3, 3:] = b + hq
    out[..., 3:, :3] = np.swapaxes(b + hq, -1, -2)
    out[..., 3:, 3:] = q
    return out


def _lerp(a: FloatArray, b: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The translation step from sample a to b and the position a fraction ``s`` along it."""
    step = b[..., :3, 3] - a[..., :3, 3]
    pos = a[..., :3, 3] + s[..., None] * step
    return step, pos


def _slerp(
    a: FloatArray, b: FloatArray, phi: FloatArray, s: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The one slerp: matrices a fraction ``s`` from ``a`` to ``b`` (rotation ``C_a Exp(s phi)``
    with ``phi = Log(C_aᵀ C_b)``, translation linear). Returns them with the translation step
    and position the rate needs."""
    step, pos = _lerp(a, b, s)
    rot = a[..., :3, :3] @ _se3.so3_exp(s[..., None] * phi)
    batch = rot.shape[:-2]
    if pos.shape[:-1] != batch:
        batch = np.broadcast_shapes(batch, pos.shape[:-1])
    out = np.empty(batch + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = pos
    out[..., 3, :3] = 0.0
    out[..., 3, 3] = 1.0
    return out, step, pos


def _slerp_rate(
    ca: FloatArray, phi: FloatArray, step: FloatArray, pos: FloatArray, dt: FloatArray
) -> FloatArray:
    """The one slerp rate: the left tangent rate of the linear + slerp interpolant,
    ``w = C_a phi / dt``, ``v = step / dt``, ``(v - w x pos, w)``."""
    h = dt[..., None]
    w = np.einsum("...ij,...j->...i", ca, phi) / h
    v = step / h
    out: FloatArray = np.concatenate(np.broadcast_arrays(v - _se3.cross(w, pos), w), axis=-1)
    return out


def _deferred_rate(
    ca: FloatArray, phi: FloatArray, step: FloatArray, pos: FloatArray, dt: FloatArray
) -> Callable[[], FloatArray]:
    """:func:`_slerp_rate`, computed only when it is read."""
    return lambda: _slerp_rate(ca, phi, step, pos, np.asarray(dt, dtype=np.float64))


def _check_rotation_matrix(c: FloatArray, name: str) -> FloatArray:
    """Check orthonormality and handedness; return the nearest rotation matrices."""
    if _rotation_off(c, name) <= _ORTHONORMAL:
        # orthonormal to rounding already: the nearest rotation is the matrix itself (to the
        # last bits), and SciPy's projection costs ~0.3 ms for one matrix
        return np.array(c, dtype=np.float64)
    return _nearest_rotation(c)


def _rotation_off(c: FloatArray, name: str) -> float:
    """max |R^T R - I| over the stack ``c``, after refusing matrices that are not rotations
    (not orthonormal to ROTATION_TOL, or reflections)."""
    off = float(np.abs(np.swapaxes(c, -1, -2) @ c - _EYE3).max(initial=0.0))
    if off > ROTATION_TOL:
        raise NotOnManifoldError(
            f"{name} is not orthonormal: max |R^T R - I| = {off:.3g} (tolerance {ROTATION_TOL:g})"
        )
    det = np.linalg.det(c)
    if (det < 0).any():
        raise NotOnManifoldError(f"{name} has determinant {float(det.min()):.3g}: a reflection")
    return off


def _nearest_rotation(c: FloatArray) -> FloatArray:
    out: FloatArray = Rotation.from_matrix(c.reshape(-1, 3, 3)).as_matrix().reshape(c.shape)
    return out


_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_BOTTOM_ROW.setflags(write=False)


#: |R^T R - I| below which a rotation matrix is kept as it is (a few ulps of 1)
_ORTHONORMAL = 1e-14
