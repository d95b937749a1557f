"""Link: connectivity and data rate between two nodes of a network."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .._arrays import FloatArray
from ..errors import ArgumentTypeError, CovarianceError, InvalidValueError
from ._base import Relationship
from ._checks import as_float_array, broadcast_batch, check_finite, plain_float
from ._core import RelationshipCore
from ._scalar import scalar_std, variance_from


class LinkCore(RelationshipCore["Link"]):
    """The core of :class:`Link`: bottleneck composition, one-way inverse unknown."""

    param_shape = (2,)
    dof = 1
    default_interpolation: ClassVar[str] = "hold"
    default_utility_doc: ClassVar[str] = "highest data rate (bit/s)"
    paths_agree: ClassVar[bool] = False  # each route has its own bottleneck

    def default_utility(self, value: Relationship) -> FloatArray:
        """The data rate (bit/s) per time; ``-inf`` where unknown."""
        rate = value._params[..., 0]
        out: FloatArray = np.where(np.isnan(rate), -np.inf, rate)
        return out

    def uncertainty_terms(
        self, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """``[("rate", std, "bit/s")]``."""
        return [("rate", scalar_std(covariance), "bit/s")]

    def interpolate_params(self, a: FloatArray, b: FloatArray, s: FloatArray) -> FloatArray:
        """Hold: the earlier sample ``a`` for ``s < 1``, ``b`` at ``s >= 1``."""
        w = s.reshape(s.shape + (1,))
        out: FloatArray = np.where(w >= 1.0, b, a)
        return out

    def interpolation_derivative(
        self, a: FloatArray, b: FloatArray, s: FloatArray, dt: FloatArray
    ) -> FloatArray:
        """A held value does not change: zero."""
        return np.zeros(np.broadcast_shapes(a.shape[:-1], b.shape[:-1], s.shape) + (1,))

    def hermite_params(
        self,
        a: FloatArray,
        b: FloatArray,
        ra: FloatArray,
        rb: FloatArray,
        s: FloatArray,
        dt: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Links do not blend: Hermite interpolation holds too."""
        return self.interpolate_params(a, b, s), self.interpolation_derivative(a, b, s, dt)

    def identity_params(self) -> FloatArray:
        return np.array([np.inf, 1.0])

    def compose_params(self, a: FloatArray, b: FloatArray) -> FloatArray:
        rate = np.minimum(a[..., 0], b[..., 0])
        sym = a[..., 1] * b[..., 1]
        return np.stack([rate, sym], axis=-1)

    def inverse_params(self, a: FloatArray) -> FloatArray:
        out: FloatArray = np.where(a[..., 1:2] == 1.0, a, np.nan)
        return out

    def perturb(self, p: FloatArray, delta: FloatArray) -> FloatArray:
        rate = p[..., 0] + delta[..., 0]
        return np.stack([rate, np.broadcast_to(p[..., 1], rate.shape)], axis=-1)

    def difference(self, p: FloatArray, q: FloatArray) -> FloatArray:
        d: FloatArray = (q[..., 0] - p[..., 0])[..., None]
        return np.where(np.isinf(q[..., :1]) & np.isinf(p[..., :1]), 0.0, d)

    def compose_jacobians(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The bottleneck's: 1 for the slower operand, 0 for the other. On an exact tie of
        rates (where the minimum has no derivative) the first operand's; ``Link @ Link``
        then takes the tied operand with the larger variance instead (see
        :meth:`Link._compose_with`), which needs the covariances this hook does not see."""
        first = (a[..., 0] <= b[..., 0]).astype(float)[..., None, None]
        return first, 1.0 - first

    def inverse_jacobian(self, a: FloatArray) -> FloatArray:
        out: FloatArray = np.where(a[..., 1] == 1.0, 1.0, np.nan)[..., None, None]
        return out

    def check_params(self, p: FloatArray) -> FloatArray:
        if np.any(p[..., 0] < 0):
            raise InvalidValueError(f"Link rate must be >= 0; got {float(np.min(p[..., 0])):.6g}")
        if np.any((p[..., 1] != 0.0) & (p[..., 1] != 1.0)):
            raise InvalidValueError("Link symmetric flag must be 0.0 or 1.0")
        return p


class Link(Relationship):
    """A batch of communication links ``L_A_B``: can A reach B, and at what data rate.

    - Composing takes the bottleneck: ``(L_A_B @ L_B_C).rate == min(rates)``; a rate of 0 means
      not connected, so any known link composed with a disconnected one is disconnected.
    - A one-way link has no inverse: ``.inv()`` is *unknown* (``known == False``) unless the link
      was declared ``symmetric=True``; composing with unknown gives unknown (a disconnected
      link too: gsv does not reason past an unknown value, which scores ``-inf`` anyway).
    - The identity (a node to itself) has unlimited rate (``inf``) and is symmetric.
    - The variance is the rate's (bit/s)²; at a bottleneck it is the limiting link's (first
      order); where rates tie exactly, the larger of the tied links' variances, whatever the
      operand order. Give it as ``variance=`` or ``std=`` (bit/s), never both.
    - Domain defaults: a derivation's default utility is its data rate (the fastest route wins,
      unknown is ``-inf``); a sampled timeline of links *holds* each sample until the next one
      (a link is up or down, never half up), and the core's ``interpolate_params`` itself holds
      the earlier sample, so every interpolated value keeps the invariants.

    Invariants: rate finite and >= 0 for constructed links; variance >= 0; read-only arrays.
    Parameters are ``(rate, symmetric)``, symmetric being 0.0 or 1.0.
    """

    core: ClassVar[LinkCore] = LinkCore()
    __slots__ = ()

    def __init__(
        self, rate: Any, variance: Any = None, symmetric: Any = False, *, std: Any = None
    ) -> None:
        v_in = variance_from(variance, std, "Link", "bit/s")
        one, v1 = plain_float(rate), plain_float(v_in)
        if (one is not None and one >= 0.0 and v1 is not None and v1 >= 0.0
                and (symmetric is True or symmetric is False)):  # one plain link (fast lane)
            p1 = np.array([one, 1.0 if symmetric else 0.0])
            p1.flags.writeable = False
            c1 = None
            if v1:
                c1 = np.array([[v1]])
                c1.flags.writeable = False
            self._params, self._cov, self._known, self._rate = p1, c1, True, None
            return
        r = as_float_array(rate, "Link rate")
        check_finite(r, "Link rate")
        var = as_float_array(v_in, "Link variance")
        check_finite(var, "Link variance")
        sym_in = np.asarray(symmetric)
        if sym_in.dtype.kind not in "biuf" or (
            sym_in.dtype.kind != "b" and np.any((sym_in != 0) & (sym_in != 1))
        ):
            raise ArgumentTypeError(
                f"Link symmetric must be True or False (or an array of them); got {symmetric!r}"
            )
        sym = sym_in.astype(bool).astype(np.float64)
        batch = broadcast_batch(r.shape, var.shape, "Link rate and variance")
        batch = broadcast_batch(batch, sym.shape, "Link rate and symmetric flag")
        if np.any(var < 0):
            raise CovarianceError(f"Link variance must be >= 0; got {float(np.min(var)):.6g}")
        p = np.stack([np.broadcast_to(r, batch), np.broadcast_to(sym, batch)], axis=-1)
        self.core.check_params(p)
        cov = None if not np.any(var) else np.array(np.broadcast_to(var, batch))[..., None, None]
        p.flags.writeable = False
        if cov is not None:
            cov.flags.writeable = False
        self._params = p
        self._cov = cov
        self._known = True
        self._rate = None

    def _compose_with(
        self, other: Relationship
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """``@`` with the bottleneck's Jacobians. On an exact tie of rates, where the minimum
        has no derivative, the tied operand with the larger variance is the bottleneck (then,
        on a tie of variances too, the one whose rate falls faster: the bottleneck just after),
        so that the result does not depend on operand order (``(x @ y).inv()`` equals
        ``y.inv() @ x.inv()``) and states the larger uncertainty: the variance of the minimum
        of two tied rates is below the larger variance (for independent Gaussian rates it is
        1 - 1/pi times the mean of the two variances)."""
        core = self.core
        a, b = self._params, other._params
        p = core.checked_compose(a, b)
        ca, cb = self._cov, other._cov
        with_rate = self._rate_src is not None and other._rate_src is not None
        if ca is None and cb is None and not with_rate:
            return p, None, None
        ja, jb = core.checked_compose_jacobians(a, b)
        ra = self._rate if with_rate else None
        rb = other._rate if with_rate else None
        tie = a[..., 0] == b[..., 0]
        if tie.any():
            va = np.zeros(()) if ca is None else ca[..., 0, 0]
            vb = np.zeros(()) if cb is None else cb[..., 0, 0]
            second = vb > va
            if ra is not None and rb is not None:
                second = second | ((vb == va) & (rb[..., 0] < ra[..., 0]))
            # there b is the bottleneck: the Jacobians of b @ a (the bottleneck commutes)
            swap = (tie & second)[..., None, None]
            ja, jb = np.where(swap, jb, ja), np.where(swap, ja, jb)
        cov: FloatArray | None = None
        rate: FloatArray | None = None
        if ca is not None or cb is not None:
            cov = np.zeros(p.shape[:-1] + (1, 1))
            if ca is not None:
                cov = cov + ja * ca * ja
            if cb is not None:
                cov = cov + jb * cb * jb
        if ra is not None and rb is not None:
            rate = ja[..., 0] * ra + jb[..., 0] * rb
        return p, cov, rate

    @classmethod
    def disconnected(cls, shape: tuple[int, ...] = ()) -> Link:
        """No connection at all (rate 0), exactly known."""
        p = np.zeros(tuple(shape) + (2,))
        return cls._new(p, None)

    @property
    def rate(self) -> FloatArray:
        """Data rate, shape (...); 0 = not connected, NaN = unknown."""
        return self._params[..., 0]

    @property
    def variance(self) -> FloatArray:
        """Variance of the rate, shape (...)."""
        return self.covariance[..., 0, 0]

    @property
    def symmetric(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """True where the link works both ways (its inverse is itself)."""
        out: np.ndarray[Any, np.dtype[np.bool_]] = self._params[..., 1] == 1.0
        return out

    @property
    def connected(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """True where known and the rate is above 0."""
        out: np.ndarray[Any, np.dtype[np.bool_]] = np.nan_to_num(self._params[..., 0]) > 0
        return out

    def _repr_body(self) -> str:
        if self.single:
            if not self.is_known:
                return "unknown"
            kind = "symmetric" if bool(self.symmetric) else "one-way"
            return f"rate={float(self.rate):.6g}, variance={float(self.variance):.6g}, {kind}"
        return super()._repr_body()
