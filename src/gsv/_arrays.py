"""Array type aliases and tiny batched helpers shared by every layer (the bottom of the house).

Nothing here knows about relationships, timelines or graphs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoolArray", "FloatArray", "IntArray", "mv"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


def mv(m: FloatArray, v: FloatArray) -> FloatArray:
    """Batched matrix-vector product: ``(..., n, k) x (..., k) -> (..., n)``."""
    out: FloatArray = (m @ v[..., None])[..., 0]
    return out
