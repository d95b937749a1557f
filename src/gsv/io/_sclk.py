"""Spacecraft clocks: type 1 SCLK kernels (text), encoded ticks to ET and back, vectorized.

A type 1 clock (NAIF's SCLK Required Reading) counts in fields (``SCLK01_MODULI_<n>``); an
*encoded* SCLK is a count of ticks of the least significant field since the start of the
first partition (partitions are the clock's resets, ``SCLK_PARTITION_START/END_<n>``). The
coefficient triples ``SCLK01_COEFFICIENTS_<n>`` (encoded SCLK, parallel time, rate) make the
map piecewise linear: ``t = par_k + rate_k * (ticks - sclk_k) / ticks_per_count`` from the
last triple at or before ``ticks`` (the last one extends to the end of the clock), with
``rate`` in parallel-time seconds per count of the most significant field. Parallel time is
TDB (``SCLK01_TIME_SYSTEM_<n> = 1``, the default) or TDT (2), converted to TDB with the
standard leapseconds kernel's constants (``K = 1.657D-3``, ``EB = 1.671D-2``,
``M = (6.239996, 1.99096871D-7)``), as CSPICE's ``unitim``.

``n`` is the spacecraft id negated (clock -82 of Cassini: variables ``..._82``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import InvalidArgumentError
from ..timelines import as_times
from ._textkernel import TextKernel, read_text_kernel

__all__ = ["SpacecraftClock", "read_sclk"]

_K, _EB, _M0, _M1 = 1.657e-3, 1.671e-2, 6.239996, 1.99096871e-7


def _tdt_to_tdb(t: FloatArray) -> FloatArray:
    m = _M0 + _M1 * t
    e = m + _EB * np.sin(m)
    out: FloatArray = t + _K * np.sin(e)
    return out


def _tdb_to_tdt(t: FloatArray) -> FloatArray:
    x = t
    for _ in range(4):  # a contraction by ~2e-10 per step
        x = t - (_tdt_to_tdb(x) - x)
    return x


class SpacecraftClock:
    """One type 1 spacecraft clock (see the module docstring).

    ``to_et(ticks)`` gives TDB seconds past J2000 for encoded SCLK ticks (SPICE's ``sct2e``);
    ``from_et(et)`` the encoded ticks (``sce2c``, continuous ticks); both vectorized."""

    def __init__(self, kernel: TextKernel, spacecraft: int) -> None:
        n = -spacecraft if spacecraft < 0 else spacecraft
        self.spacecraft = spacecraft
        where = f" (type 1 SCLK of spacecraft {spacecraft})"
        kind = kernel.get(f"SCLK_DATA_TYPE_{n}")
        if kind is None:
            raise kernel.missing(f"SCLK_DATA_TYPE_{n}", f": no clock for spacecraft {spacecraft} "
                                 "in the SCLK kernels")
        if kernel.numbers(f"SCLK_DATA_TYPE_{n}", 1) != [1.0]:
            raise kernel.error(f"SCLK_DATA_TYPE_{n}", f"clock type {kind[0]!r}; supported: 1")
        system = kernel.get(f"SCLK01_TIME_SYSTEM_{n}", [1.0])
        if system not in ([1.0], [2.0]):
            raise kernel.error(f"SCLK01_TIME_SYSTEM_{n}",
                               f"time system {system!r}; expected 1 (TDB) or 2 (TDT)")
        self.tdt = system == [2.0]
        anchor = f"SCLK_DATA_TYPE_{n}"

        def num(name: str, count: int | None = None) -> list[float]:
            return kernel.numbers(name, count, where=where, anchor=anchor)

        nf = num(f"SCLK01_N_FIELDS_{n}", 1)[0]
        if nf != int(nf) or not 1 <= nf <= 10:
            raise kernel.error(f"SCLK01_N_FIELDS_{n}", f"{nf!r} fields; expected 1 to 10")
        moduli = num(f"SCLK01_MODULI_{n}", int(nf))
        if any(m < 1 or m != int(m) for m in moduli):
            raise kernel.error(f"SCLK01_MODULI_{n}", "expected whole numbers >= 1")
        num(f"SCLK01_OFFSETS_{n}", int(nf))
        self.moduli = moduli
        self.ticks_per_count = float(np.prod(moduli[1:])) if nf > 1 else 1.0
        starts = np.array(num(f"SCLK_PARTITION_START_{n}"))
        ends = np.array(num(f"SCLK_PARTITION_END_{n}", len(starts)))
        if np.any(ends < starts):
            raise kernel.error(f"SCLK_PARTITION_END_{n}", "a partition ends before it starts")
        self.partition_starts, self.partition_ends = starts, ends
        #: encoded ticks at the start of each partition
        self.partition_offsets = np.concatenate([[0.0], np.cumsum(ends - starts)])
        name = f"SCLK01_COEFFICIENTS_{n}"
        c = np.array(num(name))
        if c.size == 0 or c.size % 3:
            raise kernel.error(name, f"{c.size} numbers; expected triples (encoded SCLK, "
                                     "parallel time, rate)")
        c = c.reshape(-1, 3)
        if np.any(np.diff(c[:, 0]) <= 0):
            k = int(np.flatnonzero(np.diff(c[:, 0]) <= 0)[0]) + 1
            raise kernel.error(name, f"encoded SCLK of triple {k + 1} ({c[k, 0]!r}) is not "
                                     f"after triple {k}'s ({c[k - 1, 0]!r}): times go backwards")
        if np.any(np.diff(c[:, 1]) < 0):
            raise kernel.error(name, "parallel times go backwards")
        if np.any(c[:, 2] <= 0):
            raise kernel.error(name, "a rate is not positive; expected seconds per count > 0")
        self.sclk, self.parallel, self.rate = c[:, 0].copy(), c[:, 1].copy(), c[:, 2].copy()

    def to_et(self, ticks: Any) -> FloatArray:
        """TDB seconds past J2000 at encoded SCLK ``ticks`` (``sct2e``)."""
        tk = as_times(ticks, "SpacecraftClock.to_et")
        k = np.clip(np.searchsorted(self.sclk, tk, side="right") - 1, 0, len(self.sclk) - 1)
        par = self.parallel[k] + self.rate[k] * (tk - self.sclk[k]) / self.ticks_per_count
        out: FloatArray = _tdt_to_tdb(par) if self.tdt else par
        return out

    def from_et(self, et: Any) -> FloatArray:
        """Encoded SCLK ticks at TDB seconds past J2000 ``et`` (``sce2c``: continuous)."""
        par = as_times(et, "SpacecraftClock.from_et")
        if self.tdt:
            par = _tdb_to_tdt(par)
        k = np.clip(np.searchsorted(self.parallel, par, side="right") - 1, 0,
                    len(self.parallel) - 1)
        out: FloatArray = self.sclk[k] + (par - self.parallel[k]) * self.ticks_per_count / \
            self.rate[k]
        return out


def read_sclk(paths: Any, spacecraft: int) -> SpacecraftClock:
    """The type 1 clock of ``spacecraft`` (a NAIF id, e.g. -82) from SCLK text kernels."""
    if isinstance(spacecraft, bool) or not isinstance(spacecraft, int | np.integer):
        raise InvalidArgumentError(f"read_sclk: spacecraft must be a NAIF id (an integer); got "
                                   f"{spacecraft!r}")
    kernel = paths if isinstance(paths, TextKernel) else read_text_kernel(paths)
    return SpacecraftClock(kernel, int(spacecraft))
