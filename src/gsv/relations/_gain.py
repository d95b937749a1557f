"""Gain: a linear multiplicative relationship whose uncertainty is kept in log form."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import InvalidValueError
from ._checks import FloatArray, as_float_array, check_finite
from ._scalar import AdditiveScalar


class Gain(AdditiveScalar):
    """A batch of linear gains ``G_A_B = level(B) / level(A)`` (amplifier power ratios, antenna
    and path gains, attenuations).

    ``@`` multiplies, ``.inv()`` takes the reciprocal, the identity is 1. Internally the parameter
    is ``ln(gain)`` and the variance is that of ``ln(gain)`` (a log-normal gain): composing
    independent gains adds log-variances, which is exact, not a first-order approximation, and a
    gain can never become negative. ``db`` reads the gain as a power ratio in decibels
    (``10 log10``); beside it, the dB ``Offset`` is the additive view of the same quantity.

    Invariants: gain > 0 and finite, log-variance >= 0; read-only arrays.
    """

    __slots__ = ()

    def __init__(self, gain: Any, log_variance: Any = 0.0) -> None:
        g = as_float_array(gain, "Gain")
        check_finite(g, "Gain")
        if np.any(g <= 0):
            raise InvalidValueError(
                f"a Gain must be > 0 (a linear ratio); got {float(np.min(g)):.6g}; for a loss of "
                "x dB use Gain.from_db(-x)"
            )
        self._set_scalar(np.log(g), log_variance, "ln(Gain)", "Gain log_variance")

    @classmethod
    def from_db(cls, db: Any, db_std: Any = 0.0) -> Gain:
        """From a power ratio in dB and its standard deviation in dB."""
        d = as_float_array(db, "gain in dB")
        s = as_float_array(db_std, "gain std in dB")
        return cls(10.0 ** (d / 10.0), (s / (10.0 / np.log(10.0))) ** 2)

    @property
    def linear(self) -> FloatArray:
        """The gain as a ratio, shape (...)."""
        out: FloatArray = np.exp(self._params[..., 0])
        return out

    @property
    def db(self) -> FloatArray:
        """The gain as a power ratio in dB, shape (...)."""
        out: FloatArray = self._params[..., 0] * (10.0 / np.log(10.0))
        return out

    @property
    def log_variance(self) -> FloatArray:
        """Variance of ln(gain), shape (...)."""
        return self.covariance[..., 0, 0]

    @property
    def db_std(self) -> FloatArray:
        """Standard deviation in dB, shape (...)."""
        out: FloatArray = np.sqrt(self.log_variance) * (10.0 / np.log(10.0))
        return out

    def _repr_body(self) -> str:
        if self.single and self.is_known:
            return f"{float(self.db):.6g} dB ± {float(self.db_std):.3g} dB"
        return super()._repr_body()

