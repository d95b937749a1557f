"""Significance levels."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ArgumentTypeError, InvalidArgumentError

__all__ = ["check_alpha"]


def check_alpha(alpha: Any) -> float:
    """A significance level: a real number strictly between 0 and 1."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.integer, np.floating)):
        raise ArgumentTypeError(
            f"alpha must be a number between 0 and 1 (a significance level, e.g. 0.01); got "
            f"{type(alpha).__name__} {alpha!r}"
        )
    if not 0.0 < float(alpha) < 1.0:
        raise InvalidArgumentError(
            f"alpha must be between 0 and 1, exclusive (a significance level, e.g. 0.01); got "
            f"{alpha!r}"
        )
    return float(alpha)


