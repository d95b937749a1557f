"""CCSDS epochs (``YYYY-MM-DDThh:mm:ss[.d...][Z]`` or ``YYYY-DDDThh:mm:ss``) to and from TDB
seconds past J2000 in a message's ``TIME_SYSTEM``.

TDB and TCB need nothing else (TCB is TDB's linear rescaling, TCG TT's, by the IAU
formulas); TT, TAI, GPS and TCG need pyerfa for TDB − TT (``erfa.dtdb`` at the geocentre,
as :mod:`gsv.time`), UTC also for the leap seconds (``erfa.dat``): the ``time`` extra
(``pip install 'graph-state-variables[time]'``). Epoch strings are parsed into whole days and
seconds of day so that the sum keeps float64's full precision.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..time import J2000_JD

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Time systems read and written (TIME_SYSTEM values).
TIME_SYSTEMS = ("TDB", "TT", "TAI", "UTC", "GPS", "TCB", "TCG")

_TT_TAI = 32.184
_TAI_GPS = 19.0
_DAY = 86400.0
#: IAU 2006 Resolution B3 and IAU 2000 Resolution B1.9: TDB = TCB - L_B (TCB - T0) + TDB0,
#: TT = TCG - L_G (TCG - T0), T0 = JD 2443144.5003725 (1977-01-01T00:00:32.184 TAI), here
#: in seconds past J2000 of the clock's own calendar.
_L_B = 1.550519768e-8
_L_G = 6.969290134e-10
_TDB0 = -6.55e-5
_T0 = (2443144.5003725 - 2451545.0) * 86400.0

EPOCH = re.compile(
    r"^(\d{4})-(?:(\d{2})-(\d{2})|(\d{3}))T(\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)Z?$"
)


class EpochError(ValueError):
    """An epoch string that is not a CCSDS epoch (``index`` says which one)."""

    def __init__(self, index: int, text: str, reason: str) -> None:
        super().__init__(reason)
        self.index = index
        self.text = text


def _days_from_civil(y: IntArray, m: IntArray, d: IntArray) -> IntArray:
    """Days since 1970-01-01 of proleptic Gregorian dates (H. Hinnant's algorithm)."""
    y = y - (m <= 2)
    era = np.floor_divide(y, 400)
    yoe = y - era * 400
    mp = (m + 9) % 12
    doy = (153 * mp + 2) // 5 + d - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    out: IntArray = era * 146097 + doe - 719468
    return out


def _civil_from_days(z: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    z = z + 719468
    era = np.floor_divide(z, 146097)
    doe = z - era * 146097
    yoe = (doe - doe // 1460 + doe // 36524 - doe // 146096) // 365
    y = yoe + era * 400
    doy = doe - (365 * yoe + yoe // 4 - yoe // 100)
    mp = (5 * doy + 2) // 153
    d = doy - (153 * mp + 2) // 5 + 1
    m = np.where(mp < 10, mp + 3, mp - 9)
    return y + (m <= 2), m, d


_J2000_DAYS = 10957  # 2000-01-01 in days since 1970-01-01


def parse_epochs(texts: Sequence[str]) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """Calendar fields ``(day number since 1970, year, month, seconds of day)`` of epochs;
    raises :class:`EpochError` for the first string that is not one."""
    fast = _fixed_width(texts)
    if fast is not None:
        return fast
    n = len(texts)
    y = np.empty(n, dtype=np.int64)
    mo = np.empty(n, dtype=np.int64)
    d = np.empty(n, dtype=np.int64)
    sod = np.empty(n, dtype=np.float64)
    doy = np.zeros(n, dtype=np.int64)
    match = EPOCH.match
    for i, s in enumerate(texts):
        m = match(s)
        if m is None:
            raise EpochError(i, s, f"not a CCSDS epoch: {s!r}; expected YYYY-MM-DDThh:mm:ss[.d] "
                             "or YYYY-DDDThh:mm:ss[.d]")
        yy, mm, dd, ddd, hh, mi, ss = m.groups()
        y[i] = int(yy)
        if ddd is not None:
            doy[i] = int(ddd)
            mo[i] = 1
            d[i] = 1
        else:
            mo[i] = int(mm)
            d[i] = int(dd)
        h, mn, sec = int(hh), int(mi), float(ss)
        if h > 23 or mn > 59 or sec >= 61.0 or (sec >= 60.0 and (h, mn) != (23, 59)):
            raise EpochError(i, s, f"time of day out of range in {s!r}")
        sod[i] = h * 3600.0 + mn * 60.0 + sec
    return _calendar(texts, y, mo, d, doy, sod)


def _calendar(
    texts: Sequence[str], y: IntArray, mo: IntArray, d: IntArray, doy: IntArray,
    sod: FloatArray,
) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    bad = (mo < 1) | (mo > 12) | (d < 1) | (d > 31) | (doy > 366)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise EpochError(i, texts[i], f"date out of range in {texts[i]!r}")
    days = _days_from_civil(y, mo, d) + np.maximum(doy - 1, 0)
    # a day of month past the month's end (2021-02-30) rolls over: refuse it
    yc, mc, dc = _civil_from_days(days)
    wrong = (doy == 0) & ((mc != mo) | (dc != d))
    wrong |= (doy > 0) & (yc != y)
    if np.any(wrong):
        i = int(np.flatnonzero(wrong)[0])
        raise EpochError(i, texts[i], f"no such date: {texts[i]!r}")
    return days, yc, mc, sod


_DIGITS = (0, 1, 2, 3, 5, 6, 8, 9, 11, 12, 14, 15, 17, 18)


def _fixed_width(texts: Sequence[str]) -> tuple[IntArray, IntArray, IntArray, FloatArray] | None:
    """:func:`parse_epochs` for epochs ``YYYY-MM-DDThh:mm:ss[.d...][Z]`` all of one width, read
    as one byte array (no Python work per epoch); None when they are not all of that form or a
    field is out of range (the general path then parses them and names the first bad one)."""
    n = len(texts)
    if n < 64:
        return None
    width = len(texts[0])
    if width < 19 or any(len(t) != width for t in texts):
        return None
    try:
        raw = "".join(texts).encode("ascii")
    except UnicodeEncodeError:
        return None
    b = np.frombuffer(raw, dtype=np.uint8).reshape(n, width).astype(np.int64) - 48
    zulu = bool(texts[0].endswith("Z"))
    end = width - 1 if zulu else width
    digits = list(_DIGITS) + list(range(20, end))
    seps = {4: "-", 7: "-", 10: "T", 13: ":", 16: ":"}
    if end > 19:
        seps[19] = "."
    if zulu:
        seps[width - 1] = "Z"
    if end == 20:  # "ss." with no decimals
        return None
    for col, ch in seps.items():
        if np.any(b[:, col] != ord(ch) - 48):
            return None
    dd = b[:, digits]
    if np.any((dd < 0) | (dd > 9)):
        return None

    def num(cols: range) -> IntArray:
        out = np.zeros(n, dtype=np.int64)
        for c in cols:
            out = out * 10 + b[:, c]
        return out

    y, mo, d = num(range(0, 4)), num(range(5, 7)), num(range(8, 10))
    h, mi, ss = num(range(11, 13)), num(range(14, 16)), num(range(17, 19))
    sec = ss.astype(np.float64)
    if end > 20:
        sec = sec + num(range(20, end)) / 10.0 ** (end - 20)
    if np.any((h > 23) | (mi > 59) | (sec >= 61.0) | ((sec >= 60.0) & ((h != 23) | (mi != 59)))):
        return None
    sod = h * 3600.0 + mi * 60.0 + sec
    try:
        return _calendar(texts, y, mo, d, np.zeros(n, dtype=np.int64), sod)
    except EpochError:
        return None


def _erfa(time_system: str) -> Any:
    try:
        import erfa
    except ModuleNotFoundError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError(
            f"TIME_SYSTEM = {time_system} needs pyerfa: pip install "
            "'graph-state-variables[time]' (or pyerfa); TDB files need nothing"
        ) from None
    return erfa


#: Spacing (s) of the grid on which TDB - TT is evaluated for many epochs and interpolated
#: linearly: its shortest terms (~1 µs, periods of days) then err by < 3e-9 s.
_DTDB_STEP = 1800.0


def _dtdb(erfa: Any, tt: FloatArray) -> FloatArray:
    """TDB - TT at the geocentre (pyerfa's full series; on a grid for many epochs)."""
    if tt.size < 64:
        out: FloatArray = erfa.dtdb(np.full(tt.shape, J2000_JD), tt / _DAY, 0.0, 0.0, 0.0, 0.0)
        return out
    lo, hi = float(np.min(tt)), float(np.max(tt))
    nodes = int((hi - lo) // _DTDB_STEP) + 2
    if tt.size < 4 * nodes:
        out = erfa.dtdb(np.full(tt.shape, J2000_JD), tt / _DAY, 0.0, 0.0, 0.0, 0.0)
        return out
    grid = lo + _DTDB_STEP * np.arange(nodes)
    values = erfa.dtdb(np.full(grid.shape, J2000_JD), grid / _DAY, 0.0, 0.0, 0.0, 0.0)
    out = np.interp(tt, grid, values)
    return out


def _dat(erfa: Any, days: IntArray) -> FloatArray:
    """TAI - UTC at the start of each day (days since 1970)."""
    y, m, d = _civil_from_days(days)
    with warnings.catch_warnings():  # "dubious year": a date past pyerfa's leap table
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        out: FloatArray = erfa.dat(y, m, d, 0.0)
    return out


def _tt_minus_clock(erfa: Any, days: IntArray, time_system: str) -> FloatArray:
    if time_system == "UTC":
        return _dat(erfa, days) + _TT_TAI
    shift = {"TT": 0.0, "TAI": _TT_TAI, "GPS": _TT_TAI + _TAI_GPS}[time_system]
    return np.full(days.shape, shift)


def to_et(texts: Sequence[str], time_system: str) -> FloatArray:
    """TDB seconds past J2000 of CCSDS epoch strings on ``time_system`` (one of
    :data:`TIME_SYSTEMS`). The whole days and the (small) seconds of day are summed last, so
    the result is rounded once."""
    days, _, _, sod = parse_epochs(texts)
    big = (days - _J2000_DAYS).astype(np.float64) * _DAY - 43200.0
    if time_system == "TDB":
        out: FloatArray = big + sod
        return out
    if time_system == "TCB":  # TDB = TCB - L_B (TCB - T0) + TDB0
        out = big + (sod - _L_B * ((big - _T0) + sod) + _TDB0)
        return out
    if time_system not in TIME_SYSTEMS:
        raise ValueError(f"unsupported TIME_SYSTEM {time_system!r}")
    erfa = _erfa(time_system)
    if time_system == "TCG":  # TT = TCG - L_G (TCG - T0)
        tt_sod = sod - _L_G * ((big - _T0) + sod)
        out = big + (tt_sod + _dtdb(erfa, big + tt_sod))
        return out
    # UTC: TAI - UTC of each date (leap seconds); 23:59:60 counts on, continuous in TAI
    tt_sod = sod + _tt_minus_clock(erfa, days, time_system)
    out = big + (tt_sod + _dtdb(erfa, big + tt_sod))
    return out


def from_et(et: FloatArray, time_system: str, digits: int = 9) -> list[str]:
    """CCSDS epoch strings (``YYYY-MM-DDThh:mm:ss.d``, ``digits`` decimals) on
    ``time_system`` of TDB seconds past J2000 (UTC: ``23:59:60.x`` inside a leap second).
    Inverse of :func:`to_et` to the digits written."""
    e = np.ravel(np.asarray(et, dtype=np.float64))
    return _format(*_clock(e, time_system), digits)


def _clock(e: FloatArray, time_system: str) -> tuple[IntArray, FloatArray, FloatArray]:
    """The clock's day (since 1970), seconds of that day and the day's length (86401 s for a
    UTC day ending in a leap second) at TDB seconds past J2000 ``e``."""
    s = e + 43200.0
    day = np.floor(s / _DAY).astype(np.int64)
    sod = s - day * _DAY  # exact: e's fraction of its TDB day
    days = day + _J2000_DAYS
    daylen = np.full(e.shape, _DAY)
    if time_system in ("TCB", "TCG"):
        if time_system == "TCB":  # TCB - TDB = (L_B (TDB - T0) - TDB0) / (1 - L_B)
            ahead = (_L_B * (e - _T0) - _TDB0) / (1.0 - _L_B)
        else:  # TCG - TT = L_G (TT - T0) / (1 - L_G), TT = TDB - (TDB - TT)
            erfa = _erfa(time_system)
            dtdb = _dtdb(erfa, e - _dtdb(erfa, e))
            ahead = _L_G * ((e - dtdb) - _T0) / (1.0 - _L_G) - dtdb
        sod = sod + ahead
        carry = np.floor(sod / _DAY).astype(np.int64)
        days = days + carry
        sod = sod - carry * _DAY
    elif time_system != "TDB":
        erfa = _erfa(time_system)
        # TT = TDB - (TDB - TT), the difference evaluated at TT as to_et evaluates it
        tt_sod = sod - _dtdb(erfa, e - _dtdb(erfa, e))
        # the clock's day is this day or a neighbour (the offsets are < 2 minutes)
        best_days = days.copy()
        best_sod = np.full(e.shape, np.nan)
        for shift in (-1, 0, 1):
            d = days + shift
            c = tt_sod - shift * _DAY - _tt_minus_clock(erfa, d, time_system)
            length = _DAY + (_tt_minus_clock(erfa, d + 1, time_system)
                             - _tt_minus_clock(erfa, d, time_system))
            ok = np.isnan(best_sod) & (c >= 0.0) & (c < length)
            best_days = np.where(ok, d, best_days)
            best_sod = np.where(ok, c, best_sod)
            daylen = np.where(ok, length, daylen)
        days, sod = best_days, best_sod
    return days, sod, daylen


def _format(days: IntArray, sod: FloatArray, daylen: FloatArray, digits: int) -> list[str]:
    scale = 10**digits
    ticks = np.round(sod * scale).astype(np.int64)
    limit = np.round(daylen * scale).astype(np.int64)
    over = ticks >= limit
    days = days + over
    ticks = np.where(over, ticks - limit, ticks)
    y, m, d = _civil_from_days(days)
    whole = ticks // scale
    frac = ticks % scale
    leap = whole >= 86400  # inside a leap second: 23:59:60.x
    hh = np.where(leap, 23, whole // 3600)
    mi = np.where(leap, 59, (whole % 3600) // 60)
    ss = np.where(leap, whole - 86400 + 60, whole % 60)
    dec = [f".{f:0{digits}d}" for f in frac.tolist()] if digits else [""] * len(frac)
    return [
        f"{a:04d}-{b:02d}-{c:02d}T{h:02d}:{n:02d}:{x:02d}{f}"
        for a, b, c, h, n, x, f in zip(y.tolist(), m.tolist(), d.tolist(), hh.tolist(),
                                       mi.tolist(), ss.tolist(), dec, strict=True)
    ]


def round_trip_epochs(et: FloatArray, time_system: str, digits: int = 9) -> list[str]:
    """:func:`from_et` with, for each epoch, the fewest decimals (at most ``digits``) that
    :func:`to_et` reads back as the same float: what a float ET resolves, so no digits of its
    rounding noise are written (``23:59:60`` for the ET of ``23:59:60.000``, not
    ``23:59:59.999999981``)."""
    e = np.ravel(np.asarray(et, dtype=np.float64))
    days, sod, daylen = _clock(e, time_system)
    # candidates: the fewest decimals within one ulp of the ET; then checked by reading back
    tol = np.spacing(np.abs(e))
    need = np.full(e.shape, digits)
    for d in range(digits - 1, -1, -1):
        near = np.abs(np.round(sod * 10.0**d) / 10.0**d - sod) <= tol
        need = np.where(near, d, need)
    out = [""] * e.shape[0]
    todo = np.arange(e.shape[0])
    while todo.size:
        texts: list[str] = [""] * todo.size
        for d in np.unique(need[todo]).tolist():
            at = np.flatnonzero(need[todo] == d)
            i = todo[at]
            for k, text in zip(at.tolist(), _format(days[i], sod[i], daylen[i], d),
                               strict=True):
                texts[k] = text
        done = (need[todo] >= digits) | (to_et(texts, time_system) == e[todo])
        for k in np.flatnonzero(done).tolist():
            out[int(todo[k])] = texts[k]
        todo = todo[~done]
        need[todo] += 1
    return out
