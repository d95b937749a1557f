"""Keplerian conics: two-body motion, exact in position and velocity, for every conic type.

Propagation uses universal variables (Stumpff functions), so ellipses, parabolas and hyperbolas
share one vectorized solver: Newton iterations on the universal Kepler equation, for all query
times at once. Elliptic time offsets are first reduced modulo the period.

Elements follow SPICE's ``conics``: ``(rp, ecc, inc, lnode, argp, m0, t0, mu)`` — periapsis
distance, eccentricity, inclination, longitude of the ascending node, argument of periapsis, mean
anomaly at epoch ``t0``, gravitational parameter (radians, metres and seconds, or any consistent
units).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InvalidValueError
from ..relations import Transform
from ..relations._checks import as_float_array, check_finite, check_trailing
from ._timeline import Extrapolation, FloatArray, WindowedTimeline, as_times


def stumpff(z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Stumpff functions C(z), S(z), with series near z = 0."""
    c = np.empty_like(z)
    s = np.empty_like(z)
    pos = z > 1e-6
    neg = z < -1e-6
    mid = ~(pos | neg)
    sz = np.sqrt(z[pos])
    c[pos] = (1 - np.cos(sz)) / z[pos]
    s[pos] = (sz - np.sin(sz)) / sz**3
    sn = np.sqrt(-z[neg])
    c[neg] = (np.cosh(sn) - 1) / -z[neg]
    s[neg] = (np.sinh(sn) - sn) / sn**3
    zm = z[mid]
    c[mid] = 0.5 - zm / 24 + zm**2 / 720
    s[mid] = 1 / 6 - zm / 120 + zm**2 / 5040
    return c, s


def propagate(
    r0: FloatArray, v0: FloatArray, mu: float, dt: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Two-body state after ``dt`` (...) from (r0, v0) (3,): positions and velocities (..., 3)."""
    rn = float(np.linalg.norm(r0))
    vn2 = float(v0 @ v0)
    sqmu = np.sqrt(mu)
    alpha = 2.0 / rn - vn2 / mu  # 1/a
    rv = float(r0 @ v0)
    dt = np.asarray(dt, dtype=np.float64)
    if alpha > 1e-12:  # ellipse: reduce modulo the period
        period = 2 * np.pi / np.sqrt(mu * alpha**3)
        dt = dt - period * np.round(dt / period)
        chi = sqmu * dt * alpha
    elif alpha < -1e-12:  # hyperbola (Vallado's starting value)
        a = 1.0 / alpha
        sgn = np.where(dt >= 0, 1.0, -1.0)
        arg = (-2 * mu * alpha * dt) / (rv + sgn * np.sqrt(-mu * a) * (1 - rn * alpha))
        chi = sgn * np.sqrt(-a) * np.log(np.maximum(arg, 1e-300))
    else:  # parabola
        h = np.linalg.norm(np.cross(r0, v0))
        p = h**2 / mu
        s_ = 0.5 * np.arctan2(1.0, 3 * np.sqrt(mu / p**3) * dt)
        w = np.arctan(np.cbrt(np.tan(s_)))
        chi = np.sqrt(p) * 2 / np.tan(2 * w)
    chi = np.where(dt == 0, 0.0, chi)
    # Newton on the universal Kepler equation. Each time stops on its own: once its step is
    # below tolerance it is frozen, so a time gets the same iterations alone and in a batch.
    active = np.ones(dt.shape, dtype=bool)
    for _ in range(60):
        z = alpha * chi**2
        c, s = stumpff(z)
        r = chi**2 * c + rv / sqmu * chi * (1 - z * s) + rn * (1 - z * c)
        f = rv / sqmu * chi**2 * c + (1 - alpha * rn) * chi**3 * s + rn * chi - sqmu * dt
        step = f / r
        new = chi - step
        chi = np.where(active, new, chi)
        active = active & ~(np.abs(step) <= 1e-13 * np.maximum(1.0, np.abs(new)))
        if not np.any(active):
            break
    z = alpha * chi**2
    c, s = stumpff(z)
    f = 1 - chi**2 / rn * c
    g = dt - chi**3 / sqmu * s
    r_vec = f[..., None] * r0 + g[..., None] * v0
    r = np.linalg.norm(r_vec, axis=-1)
    fdot = sqmu / (r * rn) * (alpha * chi**3 * s - chi)
    gdot = 1 - chi**2 / r * c
    v_vec = fdot[..., None] * r0 + gdot[..., None] * v0
    return r_vec, v_vec


def state_from_elements(elts: FloatArray) -> tuple[FloatArray, FloatArray, float, float]:
    """(r, v) at epoch from SPICE-style elements (elliptic or hyperbolic); returns r, v, t0, mu."""
    rp, ecc, inc, lnode, argp, m0, t0, mu = (float(x) for x in elts)
    if rp <= 0 or ecc < 0 or mu <= 0:
        raise InvalidValueError(
            f"conic elements need rp > 0, ecc >= 0 and mu > 0; got rp={rp}, ecc={ecc}, mu={mu}"
        )
    if abs(ecc - 1.0) < 1e-12:
        raise InvalidValueError(
            "a parabolic conic has no mean anomaly of the elliptic or hyperbolic kind; build it "
            "with KeplerConic.from_state(position, velocity, epoch, mu)"
        )
    a = rp / (1 - ecc)
    p = rp * (1 + ecc)
    if ecc < 1:
        big_e = m0 + ecc * np.sin(m0)
        for _ in range(60):
            big_e -= (big_e - ecc * np.sin(big_e) - m0) / (1 - ecc * np.cos(big_e))
        half = big_e / 2
        nu = 2 * np.arctan2(np.sqrt(1 + ecc) * np.sin(half), np.sqrt(1 - ecc) * np.cos(half))
    else:
        h = np.arcsinh(m0 / ecc)
        for _ in range(100):
            h -= (ecc * np.sinh(h) - h - m0) / (ecc * np.cosh(h) - 1)
        nu = 2 * np.arctan(np.sqrt((ecc + 1) / (ecc - 1)) * np.tanh(h / 2))
    del a
    r_pf = p / (1 + ecc * np.cos(nu)) * np.array([np.cos(nu), np.sin(nu), 0.0])
    v_pf = np.sqrt(mu / p) * np.array([-np.sin(nu), ecc + np.cos(nu), 0.0])
    cO, sO, ci, si, cw, sw = (np.cos(lnode), np.sin(lnode), np.cos(inc), np.sin(inc),
                              np.cos(argp), np.sin(argp))
    rot = np.array([
        [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
        [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
        [sw * si, cw * si, ci],
    ])
    return rot @ r_pf, rot @ v_pf, t0, mu


class KeplerConic(WindowedTimeline):
    """Two-body motion of B about A as a ``Transform`` timeline: the translation is B's position
    relative to A, the rate its velocity, the rotation the identity (B's axes parallel to A's).
    Exact in value and rate at every time (universal-variable propagation)."""

    def __init__(
        self,
        position: Any,
        velocity: Any,
        epoch: float,
        mu: float,
        *,
        start: float = -np.inf,
        end: float = np.inf,
        covariance: Any = None,
        name: str = "conic",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        super().__init__(Transform, name=name, extrapolation=extrapolation)
        r = as_float_array(position, "position")
        v = as_float_array(velocity, "velocity")
        for arr, what in ((r, "position"), (v, "velocity")):
            check_trailing(arr, (3,), what)
            check_finite(arr, what)
            if arr.ndim != 1:
                raise InvalidValueError(f"{name}: expected one {what}, shape (3,)")
        if not (np.isfinite(mu) and mu > 0):
            raise InvalidValueError(f"{name}: mu must be positive; got {mu!r}")
        if np.linalg.norm(r) == 0 or np.linalg.norm(np.cross(r, v)) == 0:
            raise InvalidValueError(f"{name}: a rectilinear or zero-radius state is not a conic")
        self.position = r
        self.velocity = v
        self.epoch = float(as_times(epoch, f"{name} epoch"))
        self.mu = float(mu)
        self._set_window(start, end)
        self._covariance = None
        if covariance is not None:
            self._covariance = Transform.identity().with_covariance(covariance)._cov

    @classmethod
    def from_state(
        cls, position: Any, velocity: Any, epoch: float, mu: float, **kwargs: Any
    ) -> KeplerConic:
        return cls(position, velocity, epoch, mu, **kwargs)

    @classmethod
    def from_elements(cls, elements: Any, **kwargs: Any) -> KeplerConic:
        """From SPICE-style ``(rp, ecc, inc, lnode, argp, m0, t0, mu)`` (not parabolic)."""
        e = as_float_array(elements, "conic elements")
        if e.shape != (8,):
            raise InvalidValueError(
                f"conic elements: expected (rp, ecc, inc, lnode, argp, m0, t0, mu), got shape "
                f"{e.shape}"
            )
        check_finite(e, "conic elements")
        r, v, t0, mu = state_from_elements(e)
        return cls(r, v, t0, mu, **kwargs)

    def _inside(self, tt: FloatArray) -> Transform:
        r, v = propagate(self.position, self.velocity, self.mu, tt - self.epoch)
        m = np.zeros(tt.shape + (4, 4))
        m[..., :3, :3] = np.eye(3)
        m[..., :3, 3] = r
        m[..., 3, 3] = 1.0
        cov = None if self._covariance is None else np.array(
            np.broadcast_to(self._covariance, tt.shape + (6, 6))
        )
        return Transform._new(m, cov, True, np.concatenate([v, np.zeros_like(v)], axis=-1))
