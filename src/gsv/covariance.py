"""Named conversions between gsv's ``Transform`` covariance convention and other libraries'.

gsv: 6x6 over ``xi = (rho, phi)``, translation first, **left** perturbation
``T = Exp(xi) T_mean`` (the perturbation lives in the reference frame A of ``T_A_B``).

- GTSAM ``Pose3``: right perturbation ``T = T_mean Exp(xi)``, ``(omega, v)`` order —
  :func:`to_gtsam`, :func:`from_gtsam`;
- manif ``SE3``: right perturbation, ``(rho, theta)`` — :func:`to_manif`, :func:`from_manif`;
- pytransform3d ``uncertainty`` ("globally uncertain"): left perturbation, ``(omega, v)`` —
  :func:`to_pytransform3d`, :func:`from_pytransform3d`;
- ROS ``PoseWithCovariance``: translation additive in the parent frame, rotation about the fixed
  axes, ``(x, y, z, rotX, rotY, rotZ)`` — :func:`to_ros_pose_covariance`,
  :func:`from_ros_pose_covariance`.

Nothing converts silently: every function names the convention it converts to or from. All take
a ``Transform`` (its mean) and covariances with the same batch shape, ``(..., 6, 6)``. Bad input
raises a :class:`gsv.GSVError`: ``ArgumentTypeError`` when the mean is not a ``Transform``,
``ShapeError`` / ``BatchShapeError`` for shapes, ``NonFiniteError`` for NaN or inf.

The right perturbation relates to the left one by the adjoint: ``T_mean Exp(xi_r) =
Exp(Ad(T_mean) xi_r) T_mean``, so ``Σ_left = Ad Σ_right Adᵀ``. ROS's parameters are
``dt = rho + phi x t`` and ``phi``: ``xi = M (dt, phi)`` with ``M = [[I, t^], [0, I]]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._arrays import FloatArray
from .errors import ArgumentTypeError, BatchShapeError, ShapeError
from .relations import Transform, _se3
from .relations._checks import (
    as_float_array,
    check_finite,
    check_spd,
    check_trailing,
    fmt_shape,
)

__all__ = [
    "from_gtsam",
    "from_manif",
    "from_pytransform3d",
    "from_right",
    "from_ros_pose_covariance",
    "swap_order",
    "to_gtsam",
    "to_manif",
    "to_pytransform3d",
    "to_right",
    "to_ros_pose_covariance",
]

_SWAP = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])


def _cov(c: Any) -> FloatArray:
    """A 6x6 covariance (or a batch of them): finite, symmetric, positive semi-definite
    (CovarianceError otherwise, as the constructors say)."""
    arr = as_float_array(c, "covariance")
    check_trailing(arr, (6, 6), "covariance")
    check_finite(arr, "covariance", relationship=False)
    with np.errstate(over="ignore", invalid="ignore"):
        check_spd(arr, "covariance")
    return arr


def _mean(T: Any, cov: FloatArray, fn: str) -> Transform:
    """Check that ``T`` is a Transform whose batch shape broadcasts with the covariance's."""
    if not isinstance(T, Transform):
        raise ArgumentTypeError(
            f"{fn}: the first argument must be the gsv.Transform whose covariance this is (its "
            f"mean); got {type(T).__name__}"
        )
    cbatch = cov.shape[:-2]
    try:
        np.broadcast_shapes(T.shape, cbatch)
    except ValueError:
        raise BatchShapeError(
            f"{fn}: the Transform's batch shape {fmt_shape(T.shape)} and the covariance's "
            f"{fmt_shape(cbatch)} do not broadcast together"
        ) from None
    return T


def _sandwich(m: FloatArray, c: FloatArray) -> FloatArray:
    out: FloatArray = m @ c @ np.swapaxes(m, -1, -2)
    return out


def swap_order(cov: Any) -> FloatArray:
    """Swap the blocks ``(rho, phi) <-> (phi, rho)`` (translation-first <-> rotation-first)."""
    return _sandwich(_SWAP, _cov(cov))


def _to_right(T: Any, cov: Any, fn: str) -> FloatArray:
    c = _cov(cov)
    return _sandwich(_se3.adjoint(_se3.inverse(_mean(T, c, fn).params)), c)


def _from_right(T: Any, cov_right: Any, fn: str) -> FloatArray:
    c = _cov(cov_right)
    return _sandwich(_se3.adjoint(_mean(T, c, fn).params), c)


def to_right(T: Transform, cov: Any) -> FloatArray:
    """gsv's left-perturbation covariance as a right-perturbation one, same (rho, phi) order."""
    return _to_right(T, cov, "to_right")


def from_right(T: Transform, cov_right: Any) -> FloatArray:
    """A right-perturbation covariance ``T = T_mean Exp(xi)`` (rho, phi) as gsv's left one."""
    return _from_right(T, cov_right, "from_right")


def to_gtsam(T: Transform, cov: Any) -> FloatArray:
    """For GTSAM ``Pose3``: right perturbation, ``(omega, v)`` order."""
    return swap_order(_to_right(T, cov, "to_gtsam"))


def from_gtsam(T: Transform, cov_gtsam: Any) -> FloatArray:
    """From GTSAM ``Pose3`` marginals (right perturbation, ``(omega, v)``)."""
    return _from_right(T, swap_order(cov_gtsam), "from_gtsam")


def to_manif(T: Transform, cov: Any) -> FloatArray:
    """For manif ``SE3``: right perturbation, ``(rho, theta)`` order."""
    return _to_right(T, cov, "to_manif")


def from_manif(T: Transform, cov_manif: Any) -> FloatArray:
    """From manif ``SE3`` (right perturbation, ``(rho, theta)``)."""
    return _from_right(T, cov_manif, "from_manif")


def to_pytransform3d(T: Transform, cov: Any) -> FloatArray:
    """For pytransform3d's globally uncertain transforms: the same left perturbation, blocks in
    ``(omega, v)`` order. (The matrix pytransform3d calls ``A2B`` is gsv's ``T_B_A``.)"""
    c = _cov(cov)
    _mean(T, c, "to_pytransform3d")
    return swap_order(c)


def from_pytransform3d(T: Transform, cov_pt: Any) -> FloatArray:
    c = _cov(cov_pt)
    _mean(T, c, "from_pytransform3d")
    return swap_order(c)


def _ros_m(T: Transform) -> FloatArray:
    t = T.translation
    m = np.zeros(T.shape + (6, 6))
    m[..., :3, :3] = np.eye(3)
    m[..., 3:, 3:] = np.eye(3)
    m[..., :3, 3:] = _se3.hat(t)
    return m


def to_ros_pose_covariance(T: Transform, cov: Any) -> FloatArray:
    """The 6x6 covariance of a ROS ``geometry_msgs/PoseWithCovariance`` for ``T_parent_child``:
    position additive in the parent frame, then rotation about the parent's fixed X, Y, Z axes.
    ``.ravel()`` gives the message's 36-element row-major list."""
    c = _cov(cov)
    m = _ros_m(_mean(T, c, "to_ros_pose_covariance"))
    minv = np.array(m)
    minv[..., :3, 3:] *= -1.0
    return _sandwich(minv, c)


def from_ros_pose_covariance(T: Transform, ros_cov: Any) -> FloatArray:
    """gsv's covariance from a ROS ``PoseWithCovariance`` covariance (6x6, or its 36-list)."""
    c = as_float_array(ros_cov, "ROS covariance")
    if c.shape[-1:] == (36,):
        c = c.reshape(c.shape[:-1] + (6, 6))
    if c.shape[-2:] != (6, 6):
        raise ShapeError(
            f"ROS covariance: expected 36 values or (6, 6), got {fmt_shape(c.shape)}"
        )
    check_finite(c, "ROS covariance")
    check_spd(c, "ROS covariance")  # as every to_* function checks its input
    return _sandwich(_ros_m(_mean(T, c, "from_ros_pose_covariance")), c)
