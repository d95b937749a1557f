"""A timeline of matrices: time-varying dependencies (cross-covariances between edges)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import InvalidTimeError, ShapeError
from ..relations._checks import as_float_array, check_finite
from ._timeline import as_times, frozen, range_error, spread


class MatrixTimeline:
    """Matrices sampled in time, ``matrices[k]`` at ``times[k]``, linearly interpolated
    (``(n, d, d)``; or ``(n,)``: numbers, the 1×1 blocks of a one-dof type such as Offset).

    Used for time-varying dependencies: ``g.set_dependency(e1, e2, MatrixTimeline(t, C))``.
    Outside ``[times[0], times[-1]]`` it raises :class:`~gsv.errors.TimelineRangeError`.
    """

    def __init__(self, times: Any, matrices: Any, *, name: str = "cross-covariance") -> None:
        t = as_times(times, name)
        m = as_float_array(matrices, f"{name} matrices")
        if t.ndim != 1 or len(t) < 1:
            raise ShapeError(f"{name}: expected a 1-D array of times, got shape {t.shape}")
        if m.ndim == 1 and m.shape[0] == len(t):
            m = m.reshape(-1, 1, 1)  # one number per time: the 1x1 blocks of scalar types
        if m.ndim != 3 or m.shape[0] != len(t) or m.shape[1] != m.shape[2]:
            raise ShapeError(
                f"{name}: expected matrices of shape ({len(t)}, d, d) (or ({len(t)},) for a "
                f"type with one degree of freedom, such as Offset), got {m.shape}"
            )
        check_finite(m, f"{name} matrices")
        if np.any(np.diff(t) <= 0):
            raise InvalidTimeError(f"{name}: times must increase strictly")
        self.name = name
        self.times = frozen(t)
        self.matrices = frozen(m)
        self.version = 0

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.matrices.shape[1]), int(self.matrices.shape[2]))

    @property
    def coverage(self) -> tuple[float, float]:
        return float(self.times[0]), float(self.times[-1])

    def at(self, t: Any) -> FloatArray:
        tt = as_times(t, f"{self.name}.at")
        lo, hi = self.coverage
        if np.any(tt < lo) or np.any(tt > hi):
            raise range_error(self.name, tt, (lo, hi))
        n = len(self.times)
        if n == 1:
            return spread(self.matrices[0], tt.shape)
        i = np.clip(np.searchsorted(self.times, tt, side="right") - 1, 0, n - 2)
        s = ((tt - self.times[i]) / (self.times[i + 1] - self.times[i]))[..., None, None]
        out: FloatArray = self.matrices[i] + s * (self.matrices[i + 1] - self.matrices[i])
        return out

    def __repr__(self) -> str:
        lo, hi = self.coverage
        return f"MatrixTimeline({self.name!r}, {len(self.times)} samples, [{lo}, {hi}])"
