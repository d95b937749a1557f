"""Gain: a linear multiplicative relationship whose uncertainty is kept in log form."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from .._arrays import FloatArray
from ..errors import CovarianceError, InvalidArgumentError, InvalidValueError
from ._checks import as_float_array, check_finite, plain_float
from ._scalar import AdditiveScalar, AdditiveScalarCore, scalar_std

#: dB per neper of power: 10 / ln(10); a dB standard deviation is this times ln's.
DB_PER_LN = 10.0 / np.log(10.0)


class GainCore(AdditiveScalarCore["Gain"]):
    """The core of :class:`Gain`: additive in ln(gain), bounded by the float range."""

    #: ln of the largest finite float: beyond it the linear gain overflows (or underflows to 0).
    param_bound: ClassVar[float] = float(np.log(np.finfo(np.float64).max))

    def uncertainty_terms(
        self, params: FloatArray, covariance: FloatArray
    ) -> list[tuple[str, float, str]]:
        """``[("gain", std in dB, "dB")]``."""
        return [("gain", float(scalar_std(covariance) * DB_PER_LN), "dB")]


class Gain(AdditiveScalar):
    """A batch of linear gains ``G_A_B = level(B) / level(A)`` (amplifier power ratios, antenna
    and path gains, attenuations).

    ``@`` multiplies, ``.inv()`` takes the reciprocal, the identity is 1. Internally the parameter
    is ``ln(gain)`` and the variance is that of ``ln(gain)`` (a log-normal gain): composing
    independent gains adds log-variances, which is exact, not a first-order approximation, and a
    gain can never become negative. ``db`` reads the gain as a power ratio in decibels
    (``10 log10``); beside it, the dB ``Offset`` is the additive view of the same quantity.

    The uncertainty is named for what it is: ``log_variance=`` (the variance of ``ln(gain)``)
    or ``db_std=`` (the standard deviation in dB), never both; neither means exactly known.
    ``variance=`` and ``std=`` are refused, since a "variance of a gain" could mean either.

    Invariants: gain > 0 and finite, log-variance >= 0; read-only arrays.
    """

    core: ClassVar[GainCore] = GainCore()
    __slots__ = ()

    def __init__(
        self,
        gain: Any,
        log_variance: Any = None,
        *,
        db_std: Any = None,
        variance: Any = None,
        std: Any = None,
    ) -> None:
        if variance is not None or std is not None:
            raise InvalidArgumentError(
                "a Gain's uncertainty is log-normal: give log_variance= (the variance of "
                "ln(gain)) or db_std= (dB), not "
                + ("variance=" if variance is not None else "std=")
            )
        one = plain_float(gain)
        if one is not None and one > 0.0:  # one plain ratio (fast lane)
            # (np.log: the array path's logarithm, so both lanes give the same number)
            self._init_log(float(np.log(one)), log_variance, db_std)
            return
        g = as_float_array(gain, "Gain")
        check_finite(g, "Gain")
        if np.any(g <= 0):
            raise InvalidValueError(
                f"a Gain must be > 0 (a linear ratio); got {float(np.min(g)):.6g}; for a loss of "
                "x dB use Gain.from_db(-x)"
            )
        self._init_log(np.log(g), log_variance, db_std)

    def _init_log(self, lg: Any, log_variance: Any, db_std: Any) -> None:
        if db_std is not None:
            if log_variance is not None:
                raise InvalidArgumentError("Gain: give log_variance= or db_std=, not both")
            s = as_float_array(db_std, "Gain db_std")
            check_finite(s, "Gain db_std")
            if np.any(s < 0):
                raise CovarianceError(f"Gain db_std must be >= 0 dB; got {float(np.min(s)):.6g}")
            with np.errstate(over="ignore"):
                log_variance = (s / DB_PER_LN) ** 2
            check_finite(log_variance, "Gain db_std squared (the log-variance)")
        lv = 0.0 if log_variance is None else log_variance
        one = plain_float(lg)
        if one is not None and abs(one) <= self.core.param_bound:  # one plain number
            self._set_scalar(one, lv, "ln(Gain)", "Gain log_variance")
            return
        lga = np.asarray(lg, dtype=np.float64)
        if np.any(np.abs(lga) > self.core.param_bound):
            worst = float(lga.flat[int(np.argmax(np.abs(lga)))])
            raise InvalidValueError(
                f"a Gain must be a finite ratio > 0: {worst * DB_PER_LN:.6g} "
                f"dB is beyond the float range (±{self.core.param_bound * DB_PER_LN:.0f} dB)"
            )
        self._set_scalar(lg, lv, "ln(Gain)", "Gain log_variance")

    @classmethod
    def from_db(cls, db: Any, db_std: Any = 0.0) -> Gain:
        """From a power ratio in dB and its standard deviation in dB."""
        d = as_float_array(db, "gain in dB")
        check_finite(d, "gain in dB")
        obj = object.__new__(cls)
        obj._init_log(d / DB_PER_LN, None, db_std)
        return obj

    @property
    def linear(self) -> FloatArray:
        """The gain as a ratio, shape (...)."""
        out: FloatArray = np.exp(self._params[..., 0])
        return out

    @property
    def db(self) -> FloatArray:
        """The gain as a power ratio in dB, shape (...)."""
        out: FloatArray = self._params[..., 0] * DB_PER_LN
        return out

    @property
    def log_variance(self) -> FloatArray:
        """Variance of ln(gain), shape (...)."""
        return self.covariance[..., 0, 0]

    @property
    def db_std(self) -> FloatArray:
        """Standard deviation in dB, shape (...)."""
        out: FloatArray = np.sqrt(self.log_variance) * DB_PER_LN
        return out

    def _repr_body(self) -> str:
        if self.single and self.is_known:
            return f"{float(self.db):.6g} dB ± {float(self.db_std):.3g} dB"
        return super()._repr_body()

