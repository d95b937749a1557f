"""Interpolation of discrete states by sliding Lagrange or Hermite polynomials.

:class:`LagrangeTimeline` is the timeline of SPICE SPK types 9 (Lagrange) and 13 (Hermite) and
of CCSDS OEM's ``INTERPOLATION = LAGRANGE / HERMITE``: samples ``times (n,)``, ``positions
(n, 3)`` and optionally ``velocities (n, 3)``; at a time ``t`` a window of consecutive samples
is chosen as SPICE's ``SPKR09`` chooses it, and a polynomial through that window answers.

Window (0-based indices; ``w`` samples, ``d = w - 1``): ``low`` is the last sample strictly
before ``t`` (the first sample when ``t == times[0]``), ``high = low + 1``. For an odd ``w``
the window is centred on the nearer of the two (``high`` on a tie), for an even ``w`` it
holds ``low`` as its ``w / 2``-th sample; in both cases it is then shifted to lie inside the
data: ``first = clip(centre - d // 2, 0, n - w)``.

- ``method="lagrange"`` (SPK type 9): ``w = degree + 1``; the position is the Lagrange
  interpolant of the positions; the velocity is the interpolant of the velocity samples when
  they are given (as SPICE does), else the derivative of the position interpolant.
- ``method="hermite"`` (SPK type 13, OEM HERMITE): ``w = (degree + 1) // 2`` samples with
  positions and velocities define a polynomial of degree ``2 w - 1``; the velocity is its
  derivative.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._arrays import FloatArray
from ..errors import ArgumentTypeError, InvalidArgumentError, ShapeError
from ..relations import Relationship, Transform
from ..relations._checks import as_float_array, check_covariance, check_finite
from ._analytic import _fixed_rotation
from ._timeline import (
    Extrapolation,
    Timeline,
    as_times,
    check_number,
    frozen,
    spread,
)

Method = Literal["lagrange", "hermite"]
IntArray = NDArray[np.int64]

__all__ = ["LagrangeTimeline", "window_starts"]


def window_starts(times: FloatArray, tt: FloatArray, size: int) -> IntArray:
    """First sample index of the ``size``-sample window SPICE's ``SPKR09`` uses at each time.

    ``times (n,)`` strictly increasing, ``tt`` any shape inside ``[times[0], times[-1]]``,
    ``1 <= size <= n``. Returns int64 indices of ``tt``'s shape (see the module docstring).
    """
    n = times.shape[0]
    if n == 1:
        return np.zeros(tt.shape, dtype=np.int64)
    below = np.searchsorted(times, tt, side="left")  # samples strictly before t
    low = np.clip(below - 1, 0, n - 2)
    deg = size - 1
    if size % 2 == 1:
        high = low + 1
        nearer_low = (below > 0) & (np.abs(tt - times[low]) < np.abs(tt - times[high]))
        centre = np.where((below == 0) | nearer_low, low, high)
    else:
        centre = low
    out: IntArray = np.clip(centre - deg // 2, 0, n - size).astype(np.int64)
    return out


def _node_polynomials(
    nodes: FloatArray, t: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Lagrange basis values ``L_j(t)`` and derivatives over windows ``nodes (w, m)`` (node j
    of the window of each of the m times) at ``t (m,)``; each (w, m).

    Products over ``k != j`` of ``(t - nodes_k)`` are formed from prefix and suffix products
    with their derivatives, so a node equal to ``t`` is exact (no division by ``t - nodes_k``).
    Every step is one pass over the m times (rows are contiguous).
    """
    w, m = nodes.shape
    if m == 1:
        return _one_time_polynomials(nodes[:, 0].tolist(), float(t[0]))
    d = t - nodes
    pre_v = np.empty((w, m))
    pre_d = np.empty((w, m))
    suf_v = np.empty((w, m))
    suf_d = np.empty((w, m))
    pre_v[0] = 1.0
    pre_d[0] = 0.0
    suf_v[w - 1] = 1.0
    suf_d[w - 1] = 0.0
    for j in range(1, w):
        pre_d[j] = pre_d[j - 1] * d[j - 1] + pre_v[j - 1]
        pre_v[j] = pre_v[j - 1] * d[j - 1]
        k = w - 1 - j
        suf_d[k] = suf_d[k + 1] * d[k + 1] + suf_v[k + 1]
        suf_v[k] = suf_v[k + 1] * d[k + 1]
    den = _denominators(nodes)
    lv: FloatArray = pre_v * suf_v / den
    ld: FloatArray = (pre_d * suf_v + pre_v * suf_d) / den
    return lv, ld


def _one_time_polynomials(x: list[float], t: float) -> tuple[FloatArray, FloatArray]:
    """:func:`_node_polynomials` of one window at one time, in Python floats: the same
    products, sums and quotients in the same order (a single-time query does w² array
    operations on one-element arrays otherwise)."""
    w = len(x)
    d = [t - xj for xj in x]
    pre_v, pre_d = [1.0] * w, [0.0] * w
    suf_v, suf_d = [1.0] * w, [0.0] * w
    for j in range(1, w):
        pre_d[j] = pre_d[j - 1] * d[j - 1] + pre_v[j - 1]
        pre_v[j] = pre_v[j - 1] * d[j - 1]
        k = w - 1 - j
        suf_d[k] = suf_d[k + 1] * d[k + 1] + suf_v[k + 1]
        suf_v[k] = suf_v[k + 1] * d[k + 1]
    lv, ld = [0.0] * w, [0.0] * w
    for j in range(w):
        den = 1.0
        for k in range(w):
            den *= x[j] - x[k] if k != j else 1.0
        lv[j] = pre_v[j] * suf_v[j] / den
        ld[j] = (pre_d[j] * suf_v[j] + pre_v[j] * suf_d[j]) / den
    return np.array(lv)[:, None], np.array(ld)[:, None]


def _node_differences(nodes: FloatArray) -> FloatArray:
    """``x_j - x_k`` over each window ``nodes (w, m)``, (w, w, m), 1 where ``k == j``."""
    w = nodes.shape[0]
    diff: FloatArray = nodes[:, None, :] - nodes[None, :, :]
    diff[np.arange(w), np.arange(w)] = 1.0
    return diff


def _denominators(nodes: FloatArray) -> FloatArray:
    """``prod_{k != j} (x_j - x_k)`` over each window, (w, m): one product along ``k`` (in
    order, as a loop over ``k`` would multiply) instead of w² passes over the m times."""
    out: FloatArray = np.prod(_node_differences(nodes), axis=1)
    return out


def _hermite_weights(
    nodes: FloatArray, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Weights of the Hermite interpolant ``sum_j a_j p_j + b_j v_j`` and of its derivative.

    ``a_j = (1 - 2 c_j (t - x_j)) L_j^2``, ``b_j = (t - x_j) L_j^2`` with
    ``c_j = L_j'(x_j) = sum_{k != j} 1 / (x_j - x_k)``. Returns ``a, b, a', b'``, each (w, m).
    """
    w = nodes.shape[0]
    lv, ld = _node_polynomials(nodes, t)
    inv = 1.0 / _node_differences(nodes)
    inv[np.arange(w), np.arange(w)] = 0.0
    c = np.sum(inv, axis=1)  # sum_{k != j} 1 / (x_j - x_k)
    dt = t - nodes
    l2 = lv * lv
    g = 1.0 - 2.0 * c * dt
    a = g * l2
    b = dt * l2
    da = -2.0 * c * l2 + g * 2.0 * lv * ld
    db = l2 + 2.0 * dt * lv * ld
    return a, b, da, db


def _combine(weights: FloatArray, rows: list[FloatArray]) -> FloatArray:
    """``sum_j weights[j, :, None] * rows[j]`` over the window."""
    out: FloatArray = weights[0][:, None] * rows[0]
    for j in range(1, len(rows)):
        out += weights[j][:, None] * rows[j]
    return out


class LagrangeTimeline(Timeline):
    """``T_A_B(t)``: a fixed ``rotation`` and a translation interpolated from discrete samples,
    windowed as SPICE SPK types 9 and 13 (see the module docstring).

    Parameters
    ----------
    times : array (n,)
        Sample times, strictly increasing (seconds). Coverage is ``[times[0], times[-1]]``.
    positions, velocities : arrays (n, 3)
        Positions and (optional; required for ``method="hermite"``) their time derivatives,
        in the file's units; ``position_scale`` multiplies both (e.g. 1000 for km to m).
    degree : int >= 1
        Polynomial degree: the window holds ``degree + 1`` samples (Lagrange) or
        ``(degree + 1) // 2`` samples (Hermite, degree ``2 w - 1``).
    covariance : None, (6, 6), or ``(cov_times (m,), covs (m, 6, 6))``
        Tangent covariance (``(ρ, φ)``, SI units, not scaled): one for all times, or epochs
        interpolated linearly in time and held before the first / after the last.
    start, end : float, optional
        A narrower coverage inside ``[times[0], times[-1]]`` (a CCSDS segment's useable window);
        the samples outside it still serve the windows near its ends.
    """

    def __init__(
        self,
        times: Any,
        positions: Any,
        *,
        velocities: Any = None,
        degree: int,
        method: Method = "lagrange",
        rotation: Any = None,
        covariance: Any = None,
        position_scale: float = 1.0,
        start: float | None = None,
        end: float | None = None,
        name: str = "lagrange",
        extrapolation: Extrapolation = "raise",
    ) -> None:
        super().__init__(Transform, name=name, extrapolation=extrapolation)
        if not isinstance(method, str) or method not in ("lagrange", "hermite"):
            raise InvalidArgumentError(
                f"{name}: method must be 'lagrange' or 'hermite'; got {method!r}"
            )
        if isinstance(degree, bool | np.bool_) or not isinstance(degree, int | np.integer):
            raise ArgumentTypeError(
                f"{name}: degree must be an integer; got {type(degree).__name__} {degree!r}"
            )
        deg = int(degree)
        if deg < 1:
            raise InvalidArgumentError(
                f"{name}: degree must be at least 1 (1 is linear); got {deg}"
            )
        tt = as_times(times, f"{name}: times")
        if tt.ndim != 1 or tt.shape[0] < 1:
            raise ShapeError(f"{name}: expected times of shape (n,) with n >= 1, got {tt.shape}")
        n = tt.shape[0]
        bad = np.flatnonzero(np.diff(tt) <= 0)
        if bad.size:
            i = int(bad[0])
            raise InvalidArgumentError(
                f"{name}: times must increase strictly; times[{i + 1}] = {float(tt[i + 1])!r} "
                f"does not follow times[{i}] = {float(tt[i])!r}"
            )
        pos = _vectors(positions, n, "positions", name)
        vel = None if velocities is None else _vectors(velocities, n, "velocities", name)
        if method == "hermite":
            if vel is None:
                raise InvalidArgumentError(
                    f"{name}: method='hermite' interpolates positions and velocities; pass "
                    "velocities= (n, 3), or use method='lagrange'"
                )
            size = max(1, (deg + 1) // 2)
        else:
            size = deg + 1
        if n < size:
            raise InvalidArgumentError(
                f"{name}: degree {deg} ({method}) needs windows of {size} samples; got only "
                f"{n} sample{'s' if n != 1 else ''} (lower the degree or give more samples)"
            )
        scale = check_number(position_scale, f"{name}: position_scale")
        if scale == 0:
            raise InvalidArgumentError(f"{name}: position_scale must be nonzero; got 0")
        self.times = tt  # as_times: a new read-only array
        self.positions = frozen(pos * scale)
        self.velocities = None if vel is None else frozen(vel * scale)
        self.degree = deg
        self.method: Method = method
        self.window = size
        self.position_scale = scale
        self._rotation = _fixed_rotation(rotation)
        self._cov, self._cov_times, self._covs = _covariance(covariance, name)
        lo = float(tt[0]) if start is None else check_number(start, f"{name}: start")
        hi = float(tt[-1]) if end is None else check_number(end, f"{name}: end")
        if not float(tt[0]) <= lo <= hi <= float(tt[-1]):
            raise InvalidArgumentError(
                f"{name}: the coverage [start, end] = [{lo!r}, {hi!r}] must be ordered and lie "
                f"within the samples' span [{float(tt[0])!r}, {float(tt[-1])!r}]"
            )
        self._span = (lo, hi)

    @property
    def coverage(self) -> tuple[float, float]:
        return self._span

    def _uniform_covariance(self) -> tuple[FloatArray | None] | None:
        return None if self._covs is not None else (self._cov,)

    def _inside(self, tt: FloatArray) -> Relationship:
        shape = tt.shape
        t = np.ravel(tt)
        first = window_starts(self.times, t, self.window)
        at = [first + j for j in range(self.window)]  # the window's samples, one gather each
        nodes = np.stack([self.times[i] for i in at])  # (w, m)
        pw = [self.positions[i] for i in at]
        if self.method == "hermite":
            assert self.velocities is not None
            vw = [self.velocities[i] for i in at]
            a, b, da, db = _hermite_weights(nodes, t)
            x = _combine(a, pw) + _combine(b, vw)
            v = _combine(da, pw) + _combine(db, vw)
        else:
            lv, ld = _node_polynomials(nodes, t)
            x = _combine(lv, pw)
            if self.velocities is not None:
                v = _combine(lv, [self.velocities[i] for i in at])
            else:
                v = _combine(ld, pw)
        x = x.reshape(shape + (3,))
        v = v.reshape(shape + (3,))
        m = np.zeros(shape + (4, 4))
        m[..., :3, :3] = np.eye(3) if self._rotation is None else self._rotation
        m[..., :3, 3] = x
        m[..., 3, 3] = 1.0
        rate = np.concatenate([v, np.zeros_like(v)], axis=-1)  # fixed rotation: w = 0
        return Transform.core.new(m, self._covariance_at(tt), True, rate)

    def _covariance_at(self, tt: FloatArray) -> FloatArray | None:
        if self._covs is None:
            return None if self._cov is None else spread(self._cov, tt.shape)
        ct = self._cov_times
        assert ct is not None
        if ct.shape[0] == 1:
            return spread(self._covs[0], tt.shape)
        j = np.clip(np.searchsorted(ct, tt, side="right") - 1, 0, ct.shape[0] - 2)
        s = np.clip((tt - ct[j]) / (ct[j + 1] - ct[j]), 0.0, 1.0)[..., None, None]
        out: FloatArray = (1.0 - s) * self._covs[j] + s * self._covs[j + 1]
        return out


def _vectors(a: Any, n: int, what: str, name: str) -> FloatArray:
    arr = as_float_array(a, f"{name}: {what}")
    if arr.shape != (n, 3):
        raise ShapeError(f"{name}: expected {what} of shape ({n}, 3) (one per time), "
                         f"got {arr.shape}")
    check_finite(arr, f"{name}: {what}")
    return arr


def _covariance(
    cov: Any, name: str
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """``(constant, epochs, matrices)``: one (6, 6), or epochs (m,) with (m, 6, 6)."""
    if cov is None:
        return None, None, None
    if isinstance(cov, tuple) and len(cov) == 2:
        ct = as_times(cov[0], f"{name}: covariance epochs")
        if ct.ndim != 1 or ct.shape[0] < 1:
            raise ShapeError(f"{name}: expected covariance epochs of shape (m,) with m >= 1, "
                             f"got {ct.shape}")
        if np.any(np.diff(ct) <= 0):
            raise InvalidArgumentError(f"{name}: covariance epochs must increase strictly")
        c = as_float_array(cov[1], f"{name}: covariances")
        if c.shape != (ct.shape[0], 6, 6):
            raise ShapeError(f"{name}: expected covariances of shape ({ct.shape[0]}, 6, 6) "
                             f"(one per epoch), got {c.shape}")
        checked = check_covariance(c, 6, (ct.shape[0],), f"{name}: covariances")
        full = np.zeros(c.shape) if checked is None else checked
        return None, frozen(ct), frozen(full)
    one = check_covariance(cov, 6, (), f"{name}: covariance")
    return (None if one is None else frozen(one)), None, None
