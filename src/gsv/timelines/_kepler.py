"""Keplerian conics: two-body motion, exact in position and velocity, for every conic type.

Propagation uses universal variables (Stumpff functions), so ellipses, parabolas and hyperbolas
share one vectorized solver: Newton iterations on the universal Kepler equation, for all query
times at once. Elliptic time offsets are first reduced modulo the period.

Elements follow SPICE's ``conics``: ``(rp, ecc, inc, lnode, argp, m0, t0, mu)`` — periapsis
distance, eccentricity, inclination, longitude of the ascending node, argument of periapsis, mean
anomaly at epoch ``t0``, gravitational parameter (radians, metres and seconds, or any consistent
units).

Uncertainty: ``state_covariance=`` is an orbit-determination covariance of B's position and
velocity relative to A at the epoch (6×6, metres and m/s, order ``(x, y, z, vx, vy, vz)``). It is
propagated with the two-body state transition matrix ``Φ(t) = ∂(r, v)(t)/∂(r0, v0)``, obtained by
differentiating the universal-variable propagation itself (complex step: exact to rounding),
vectorized over the query times: ``Σ(t) = Φ(t) Σ0 Φ(t)ᵀ``. Its position block becomes the
``Transform``'s translation covariance (ρ; a conic's rotation is exactly known, so the φ block
is zero); the full 6×6 is :meth:`KeplerConic.state_covariance_at`. ``covariance=`` instead is a
constant ``(ρ, φ)`` Transform covariance, the same at every time; its φ rows and columns must be
zero (a conic's axes are A's axes exactly).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import CovarianceError, InvalidArgumentError, InvalidValueError
from ..relations import Transform
from ..relations._checks import as_float_array, check_covariance, check_finite, check_trailing
from ._timeline import (
    Extrapolation,
    WindowedTimeline,
    as_time,
    as_times,
    check_number,
    frozen,
    spread,
)

ComplexArray = np.ndarray[Any, np.dtype[np.complex128]]


def stumpff(z: Any) -> tuple[Any, Any]:
    """Stumpff functions C(z), S(z), with series near z = 0 (real or complex ``z``; the branch
    follows the real part)."""
    c = np.empty_like(z)
    s = np.empty_like(z)
    zr = np.real(z)
    pos = zr > 1e-6
    neg = zr < -1e-6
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
    r, v, _, _ = _propagate(r0, v0, mu, dt)
    return r, v


def _propagate(
    r0: FloatArray, v0: FloatArray, mu: float, dt: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``propagate``, also returning the universal anomaly and the number of periods removed."""
    rn = float(np.linalg.norm(r0))
    vn2 = float(v0 @ v0)
    sqmu = np.sqrt(mu)
    alpha = 2.0 / rn - vn2 / mu  # 1/a
    rv = float(r0 @ v0)
    dt = np.asarray(dt, dtype=np.float64)
    periods = np.zeros(dt.shape)
    if alpha > 1e-12:  # ellipse: reduce modulo the period
        period = 2 * np.pi / np.sqrt(mu * alpha**3)
        periods = np.round(dt / period)
        dt = dt - period * periods
        chi = sqmu * dt * alpha
    elif alpha < -1e-12:  # hyperbola (Vallado's starting value, far from the epoch)
        a = 1.0 / alpha
        sgn = np.where(dt >= 0, 1.0, -1.0)
        arg = (-2 * mu * alpha * dt) / (rv + sgn * np.sqrt(-mu * a) * (1 - rn * alpha))
        chi = sgn * np.sqrt(-a) * np.log(np.maximum(arg, 1e-300))
        # near the epoch Vallado's log is of a vanishing number (3e13 m off at 1e-20 s): there
        # the first-order anomaly chi = sqrt(mu) dt / r0 is the right start
        near = np.abs(dt) * sqmu / rn * np.sqrt(-alpha) < 0.5
        chi = np.where(near, sqmu * dt / rn, chi)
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
    return r_vec, v_vec, chi, periods


def state_transition(r0: FloatArray, v0: FloatArray, mu: float, dt: FloatArray) -> FloatArray:
    """The two-body state transition matrix ``Φ = ∂(r, v)(t0 + dt) / ∂(r0, v0)``, (..., 6, 6).

    Complex-step differentiation of the universal-variable propagation: the six perturbed
    initial states ``x0 + i h e_j`` are propagated together (Newton's iterations continued in
    complex arithmetic from the converged real anomaly), and ``Φ[:, j] = Im(x(t)) / h``; no
    subtraction, so the result is exact to rounding for any ``h`` small enough."""
    dt = np.asarray(dt, dtype=np.float64)
    _, _, chi_real, periods = _propagate(r0, v0, mu, dt)
    x0 = np.concatenate([r0, v0])
    h = 1e-20 * np.maximum(np.abs(x0), 1.0)
    xc: ComplexArray = x0[None, :] + 1j * np.diag(h)  # (6, 6): row j perturbs component j
    extra = (1,) * dt.ndim
    rc = xc[:, :3].reshape((6, *extra, 3))
    vc = xc[:, 3:].reshape((6, *extra, 3))
    rn = np.sqrt(np.sum(rc * rc, axis=-1))
    vn2 = np.sum(vc * vc, axis=-1)
    rv = np.sum(rc * vc, axis=-1)
    sqmu = np.sqrt(mu)
    alpha = 2.0 / rn - vn2 / mu
    dtc: Any = dt + 0j
    if float(np.real(alpha).flat[0]) > 1e-12:  # the same periods removed as the real solution
        dtc = dt - periods * (2 * np.pi / np.sqrt(mu * alpha**3))
    chi: ComplexArray = chi_real + 0j * alpha
    for _ in range(3):  # from the converged real anomaly: the imaginary part in one step
        z = alpha * chi**2
        c, s = stumpff(z)
        r = chi**2 * c + rv / sqmu * chi * (1 - z * s) + rn * (1 - z * c)
        f = rv / sqmu * chi**2 * c + (1 - alpha * rn) * chi**3 * s + rn * chi - sqmu * dtc
        chi = chi - f / r
    z = alpha * chi**2
    c, s = stumpff(z)
    f = 1 - chi**2 / rn * c
    g = dtc - chi**3 / sqmu * s
    r_vec = f[..., None] * rc + g[..., None] * vc
    r = np.sqrt(np.sum(r_vec * r_vec, axis=-1))
    fdot = sqmu / (r * rn) * (alpha * chi**3 * s - chi)
    gdot = 1 - chi**2 / r * c
    v_vec = fdot[..., None] * rc + gdot[..., None] * vc
    state = np.concatenate([r_vec, v_vec], axis=-1)  # (6, ..., 6): [perturbation j, ..., i]
    phi: FloatArray = np.moveaxis(np.imag(state) / h.reshape((6, *extra, 1)), 0, -1)
    return phi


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
        state_covariance: Any = None,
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
        mu_f = check_number(mu, f"{name}: mu (gravitational parameter, m^3/s^2)")
        if not mu_f > 0:
            raise InvalidValueError(f"{name}: mu must be positive; got {mu!r}")
        if np.linalg.norm(r) == 0 or np.linalg.norm(np.cross(r, v)) == 0:
            raise InvalidValueError(f"{name}: a rectilinear or zero-radius state is not a conic")
        epoch_f = as_time(epoch, f"{name} epoch")
        self._set_window(start, end)
        if covariance is not None and state_covariance is not None:
            raise InvalidArgumentError(
                f"{name}: give covariance= (a constant (rho, phi) Transform covariance) or "
                "state_covariance= (a position/velocity covariance at the epoch), not both"
            )
        cov = None
        if covariance is not None:
            cov = Transform.identity().with_covariance(covariance)._cov
            assert cov is not None or np.all(np.asarray(covariance) == 0)
            if cov is not None and np.any(cov[3:, :] != 0) | np.any(cov[:, 3:] != 0):
                raise CovarianceError(
                    f"{name}: covariance= is a constant Transform covariance over (rho, phi); a "
                    "conic's rotation is exactly known (B's axes are A's), so its phi rows and "
                    "columns must be zero. For an orbit-determination covariance of position "
                    "and velocity (m, m/s) pass state_covariance=, which is propagated in time"
                )
        state_cov = None
        if state_covariance is not None:
            state_cov = check_covariance(
                state_covariance, 6, (), f"{name}: state_covariance (position m, velocity m/s)"
            )
            if state_cov is None:
                state_cov = np.zeros((6, 6))
        self.position = frozen(r)
        self.velocity = frozen(v)
        self.epoch = epoch_f
        self.mu = mu_f
        self._covariance = None if cov is None else frozen(cov)
        self._state_covariance = None if state_cov is None else frozen(state_cov)

    @property
    def state_covariance(self) -> FloatArray | None:
        """The position/velocity covariance at the epoch (6×6, m and m/s), if given."""
        return self._state_covariance

    def state_covariance_at(self, t: Any) -> FloatArray:
        """The propagated position/velocity covariance ``Φ(t) Σ0 Φ(t)ᵀ`` (..., 6, 6) at ``t``
        (zero when none was given)."""
        tt = as_times(t, f"{self.name}.state_covariance_at")
        self._query(tt)  # the coverage policy, as at()
        return self._propagated(np.clip(tt, *self.coverage) if self.extrapolation == "hold"
                                else tt)

    def _propagated(self, tt: FloatArray) -> FloatArray:
        if self._state_covariance is None:
            return np.zeros(tt.shape + (6, 6))
        phi = state_transition(self.position, self.velocity, self.mu, tt - self.epoch)
        out: FloatArray = phi @ self._state_covariance @ np.swapaxes(phi, -1, -2)
        return 0.5 * (out + np.swapaxes(out, -1, -2))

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
        cov = None if self._covariance is None else spread(self._covariance, tt.shape)
        if self._state_covariance is not None:
            # T = Exp((rho, 0)) T̄ with an identity rotation: rho is the position error exactly
            cov = np.zeros(tt.shape + (6, 6))
            cov[..., :3, :3] = self._propagated(tt)[..., :3, :3]
        return Transform.core.new(m, cov, True, np.concatenate([v, np.zeros_like(v)], axis=-1))
