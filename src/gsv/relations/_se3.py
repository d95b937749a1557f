"""SE(3) helpers on plain arrays: hat, adjoint, exp and log in the (rho, phi) tangent order.

A tangent vector is xi = (rho, phi): translation part first, rotation vector second.
``exp(xi) = [[Exp(phi), J_l(phi) rho], [0, 1]]`` where ``J_l`` is SO(3)'s left Jacobian.
SO(3)'s Exp/Log come from ``scipy.spatial.transform.Rotation``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray

_SMALL = 1e-5
#: read-only 3x3 identity (added to every left Jacobian)
_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


def hat(v: FloatArray) -> FloatArray:
    """Skew matrix of (..., 3) vectors: ``hat(a) @ b == cross(a, b)``."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0, 1] = -z
    out[..., 0, 2] = y
    out[..., 1, 0] = z
    out[..., 1, 2] = -x
    out[..., 2, 0] = -y
    out[..., 2, 1] = x
    return out


def adjoint(m: FloatArray) -> FloatArray:
    """Ad(T) = [[C, t^ C], [0, C]] for (..., 4, 4) matrices; (..., 6, 6)."""
    c = m[..., :3, :3]
    t = m[..., :3, 3]
    out = np.zeros(m.shape[:-2] + (6, 6))
    out[..., :3, :3] = c
    out[..., 3:, 3:] = c
    out[..., :3, 3:] = hat(t) @ c
    return out


def inverse(m: FloatArray) -> FloatArray:
    """Closed-form inverse of (..., 4, 4) rigid transforms."""
    out = np.zeros(m.shape)
    rt = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    # (matmul, not einsum: einsum's parsing costs ~10x the arithmetic for one 4x4)
    out[..., :3, 3:] = -(rt @ m[..., :3, 3:])
    out[..., 3, 3] = 1.0
    return out


def so3_exp(phi: FloatArray) -> FloatArray:
    flat = phi.reshape(-1, 3)
    if not flat.flags.writeable:  # SciPy's from_rotvec refuses read-only buffers (1.17)
        flat = flat.copy()
    mats: FloatArray = Rotation.from_rotvec(flat).as_matrix()
    return mats.reshape(phi.shape[:-1] + (3, 3))


def so3_log(c: FloatArray) -> FloatArray:
    """Rotation vectors of (..., 3, 3) rotation matrices. The matrices are products of rotations
    gsv checked on the way in, orthonormal to round-off, so SciPy's orthonormalization is
    skipped (``assume_valid``: 0.8 µs a matrix instead of 3.4, 41 µs a call instead of 250)."""
    flat = c.reshape(-1, 3, 3)
    vec: FloatArray = Rotation.from_matrix(flat, assume_valid=True).as_rotvec()
    return vec.reshape(c.shape[:-2] + (3,))


def left_jacobian(phi: FloatArray) -> FloatArray:
    """SO(3) left Jacobian J_l(phi), (..., 3, 3)."""
    a, b = _jacobian_coefficients(phi, inverse=False)
    k = hat(phi)
    out: FloatArray = _EYE3 + a[..., None] * k + b[..., None] * (k @ k)
    return out


def left_jacobian_inverse(phi: FloatArray) -> FloatArray:
    """Inverse of SO(3)'s left Jacobian, (..., 3, 3)."""
    _, c = _jacobian_coefficients(phi, inverse=True)
    k = hat(phi)
    out: FloatArray = _EYE3 - 0.5 * k + c[..., None] * (k @ k)
    return out


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross products of (..., 3) vectors (component arithmetic: cheaper than ``np.cross``;
    one pair in Python floats, the same products and differences)."""
    if a.shape == (3,) and b.shape == (3,):
        x0, x1, x2 = a.tolist()
        y0, y1, y2 = b.tolist()
        return np.array([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0])
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


#: Below this angle the coefficients of hat(phi)² are their series (to theta⁶: below 1e-17 of
#: their value there), where the closed forms cancel: (theta - sin theta) / theta³ and
#: 1/theta² - 1 / (2 theta tan(theta / 2)) lose about eps / theta² of their value (1e-5 at
#: theta = 1e-5, the old switch: SE(3) exp was off by 2.4e-6 m at 1e6 m of translation).
_SERIES = 0.05


def _jacobian_coefficients(phi: FloatArray, inverse: bool) -> tuple[FloatArray, FloatArray]:
    """The coefficients of ``hat(phi)`` and ``hat(phi)²`` in J_l(phi) (``a``, ``b``) or in its
    inverse (``-1/2``, ``c``), shape (..., 1): ``a = 2 sin²(theta/2) / theta²`` (no
    cancellation; its series below ``_SMALL``), ``b`` and ``c`` their series below
    ``_SERIES``."""
    theta = np.sqrt(np.einsum("...i,...i->...", phi, phi))[..., None]
    t2 = theta * theta
    series = theta < _SERIES
    ts = np.where(series, 1.0, theta)
    if inverse:
        c = np.where(
            series,
            1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 / 1209600.0)),
            1.0 / ts**2 - 1.0 / (2.0 * ts * np.tan(0.5 * ts)),
        )
        return np.full_like(theta, -0.5), c
    small = theta < _SMALL
    th = np.where(small, 1.0, theta)
    half = np.sin(0.5 * th) / th
    a = np.where(small, 0.5 - t2 / 24.0, 2.0 * half * half)
    b = np.where(series, 1.0 / 6.0 - t2 * (1.0 / 120.0 - t2 * (1.0 / 5040.0 - t2 / 362880.0)),
                 (ts - np.sin(ts)) / ts**3)
    return a, b


def _apply(phi: FloatArray, v: FloatArray, inverse: bool) -> FloatArray:
    """J_l(phi) v (or J_l(phi)⁻¹ v) without forming the matrices:
    ``v + a (phi × v) + b (phi × (phi × v))``."""
    a, b = _jacobian_coefficients(phi, inverse)
    pv = cross(phi, v)
    out: FloatArray = v + a * pv + b * cross(phi, pv)
    return out


def exp(xi: FloatArray) -> FloatArray:
    """SE(3) exponential of (..., 6) tangent vectors (rho, phi); (..., 4, 4)."""
    rho, phi = xi[..., :3], xi[..., 3:]
    out = np.zeros(xi.shape[:-1] + (4, 4))
    out[..., :3, :3] = so3_exp(phi)
    out[..., :3, 3] = _apply(phi, rho, inverse=False)
    out[..., 3, 3] = 1.0
    return out


def log(m: FloatArray) -> FloatArray:
    """SE(3) logarithm of (..., 4, 4) transforms; (..., 6) tangent vectors (rho, phi)."""
    phi = so3_log(m[..., :3, :3])
    rho = _apply(phi, m[..., :3, 3], inverse=True)
    return np.concatenate([rho, phi], axis=-1)
