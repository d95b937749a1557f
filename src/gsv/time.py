"""Time helpers: UTC ISO-8601 strings and astropy times to and from TDB seconds past J2000.

gsv's space examples count time as TDB seconds past J2000 TDB (SPICE's "ephemeris time", ET).
These helpers convert with pyerfa (the IAU SOFA library, as astropy uses it), an optional extra:
``pip install graph-state-variables[time]``. The core of gsv does not need them.

UTC after the last leap second of pyerfa's table (and before 1960, where UTC is not defined
by leap seconds) is converted as SPICE's ``str2et`` and astropy convert it: with the table's
last (first) offset, no further leap seconds assumed; pyerfa's "dubious year" warning for such
dates is not passed on.

Precision: a float64 ET resolves about 0.1 µs at 30 years from J2000 (ET ~ ±9.5e8 s; one unit in
the last place is 1.2e-7 s), and about 1 ns within a day of J2000. TDB − TT is computed at the
geocentre (the ~1.7 ms periodic term; topocentric terms, below 2 µs, are left out).

    >>> et = from_iso("2000-01-01T11:58:55.816Z")   # J2000 TDB, written in UTC (to 1 ms)
    >>> abs(et) < 1e-3
    True
    >>> to_iso(0.0, digits=3)
    '2000-01-01T11:58:55.816Z'
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentTypeError, InvalidArgumentError, InvalidTimeError
from .timelines._timeline import as_times

__all__ = ["J2000_JD", "from_astropy", "from_iso", "to_astropy", "to_iso"]

#: Julian date of J2000.0 (2000-01-01T12:00:00 TDB).
J2000_JD = 2451545.0
_DAY = 86400.0
_ISO = re.compile(
    r"^\s*(\d{4})-(\d{2})-(\d{2})[T ](\d{2}):(\d{2}):(\d{2}(?:\.\d*)?)\s*"
    r"(Z|UTC|\+00:00|TDB)?\s*$"
)


def _erfa() -> Any:
    try:
        import erfa
    except ModuleNotFoundError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError(
            "gsv.time needs pyerfa: pip install 'graph-state-variables[time]' (or pyerfa)"
        ) from None
    return erfa


def _parse(s: str) -> tuple[int, int, int, int, int, float, bool]:
    """The calendar fields of ``s`` and whether it is a TDB time (``... TDB``)."""
    m = _ISO.match(s)
    if not m:
        raise InvalidTimeError(
            f"not an ISO-8601 time: {s!r}; expected 'YYYY-MM-DDTHH:MM:SS[.fff][Z]' (UTC) or "
            "'YYYY-MM-DDTHH:MM:SS[.fff] TDB'"
        )
    y, mo, d, h, mi = (int(m.group(i)) for i in range(1, 6))
    return y, mo, d, h, mi, float(m.group(6)), m.group(7) == "TDB"


def _utc_jd_to_et(u1: NDArray[np.float64], u2: NDArray[np.float64]) -> NDArray[np.float64]:
    erfa = _erfa()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*dubious year", category=erfa.ErfaWarning)
        a1, a2 = erfa.utctai(u1, u2)
    t1, t2 = erfa.taitt(a1, a2)
    dtr = erfa.dtdb(t1, t2, 0.0, 0.0, 0.0, 0.0)
    b1, b2 = erfa.tttdb(t1, t2, dtr)
    out: NDArray[np.float64] = ((b1 - J2000_JD) + b2) * _DAY
    return out


def from_iso(s: str | Any) -> float | NDArray[np.float64]:
    """TDB seconds past J2000 from an ISO-8601 string (or an array of them): UTC (``Z``,
    ``UTC`` or no suffix; leap seconds, ``23:59:60``, are accepted) or, as SPICE's
    ``str2et`` reads it, a TDB calendar time (``2001-06-21T12:00:00 TDB``)."""
    erfa = _erfa()
    strings = np.asarray(s, dtype=object)
    flat = [_parse(str(x)) for x in strings.ravel()]
    tdb = np.array([f[6] for f in flat], dtype=bool)
    fields = [np.array([f[k] for f in flat]) for k in range(6)]
    et = np.empty(len(flat))
    for scale, rows in (("UTC", ~tdb), ("TDB", tdb)):
        if not rows.any():
            continue
        try:
            d1, d2 = _dtf2d(erfa, scale, [f[rows] for f in fields])
        except (erfa.ErfaError, erfa.ErfaWarning) as exc:
            bad = _first_refused(erfa, scale, strings.ravel()[rows], fields, rows)
            raise InvalidTimeError(f"invalid {scale} time {bad!r}: {exc} (a second of 60 "
                                   "exists only in a UTC leap second)" if "end of day"
                                   in str(exc) else f"invalid {scale} time {bad!r}: {exc}"
                                   ) from None
        et[rows] = (_utc_jd_to_et(d1, d2) if scale == "UTC"
                    else ((d1 - J2000_JD) + d2) * _DAY)
    out = et.reshape(strings.shape)
    return float(out) if out.ndim == 0 else out


def _dtf2d(erfa: Any, scale: str, fields: list[Any]) -> tuple[Any, Any]:
    """pyerfa's dtf2d, raising its warning when it says a second 60 is not in a leap second
    ("time is after end of day"); its "dubious year" (UTC outside the leap-second table)
    is not passed on. (One warning may name both, for an array: it is read, not filtered.)"""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", erfa.ErfaWarning)
        d1, d2 = erfa.dtf2d(scale, *fields)
    for w in caught:
        if "end of day" in str(w.message):
            raise erfa.ErfaWarning(str(w.message))
    return d1, d2


def _first_refused(erfa: Any, scale: str, strings: Any, fields: list[Any], rows: Any) -> Any:
    """The first of ``strings`` (the times of ``rows``) that pyerfa refuses alone (the error
    path only: a message names the bad time, not the whole array)."""
    for k, text in enumerate(strings):
        try:
            _dtf2d(erfa, scale, [f[rows][k] for f in fields])
        except (erfa.ErfaError, erfa.ErfaWarning):
            return str(text)
    return str(strings[0]) if len(strings) else ""


def to_iso(et: Any, digits: int = 6) -> str | NDArray[np.str_]:
    """UTC ISO-8601 strings (``...Z``) from TDB seconds past J2000 (scalar or array)."""
    if isinstance(digits, bool) or not isinstance(digits, int | np.integer):
        raise ArgumentTypeError(
            f"to_iso: digits must be an integer (decimals of the seconds); got "
            f"{type(digits).__name__} {digits!r}"
        )
    if not 0 <= int(digits) <= 9:
        raise InvalidArgumentError(
            f"to_iso: digits must be in [0, 9] (decimals of the seconds); got {digits}"
        )
    digits = int(digits)
    erfa = _erfa()
    e = as_times(et, "to_iso")
    b1 = np.full(e.shape, J2000_JD)
    b2 = e / _DAY
    # TDB -> TT needs TDB-TT, evaluated (to well under a ns) at TT ~ TDB
    dtr = erfa.dtdb(b1, b2, 0.0, 0.0, 0.0, 0.0)
    t1, t2 = erfa.tdbtt(b1, b2, dtr)
    a1, a2 = erfa.tttai(t1, t2)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*dubious year",
                                    category=erfa.ErfaWarning)
            u1, u2 = erfa.taiutc(a1, a2)
            iy, im, iday, ihmsf = erfa.d2dtf("UTC", digits, u1, u2)
    except erfa.ErfaError as exc:  # a date the calendar cannot write (|ET| ~ 1e14 s and more)
        raise InvalidTimeError(f"to_iso: {_fmt_et(e)} (TDB seconds past J2000): no UTC "
                               f"calendar date ({exc})") from None
    h, mi, sec, frac = ihmsf["h"], ihmsf["m"], ihmsf["s"], ihmsf["f"]
    out = np.array(
        [
            f"{y:04d}-{mo:02d}-{d:02d}T{hh:02d}:{mm:02d}:{ss:02d}"
            + (f".{ff:0{digits}d}" if digits > 0 else "")
            + "Z"
            for y, mo, d, hh, mm, ss, ff in zip(
                np.ravel(iy), np.ravel(im), np.ravel(iday), np.ravel(h), np.ravel(mi),
                np.ravel(sec), np.ravel(frac), strict=True,
            )
        ]
    ).reshape(e.shape)
    return str(out) if out.ndim == 0 else out


def _fmt_et(e: NDArray[np.float64]) -> str:
    """``e`` for a message: the time, or the range of an array of times."""
    flat = np.ravel(e)
    if flat.size == 1:
        return repr(float(flat[0]))
    return f"times from {float(flat.min())!r} to {float(flat.max())!r}" if flat.size else "()"


def from_astropy(time: Any) -> float | NDArray[np.float64]:
    """TDB seconds past J2000 from an ``astropy.time.Time`` (any scale)."""
    if not all(hasattr(time, a) for a in ("tdb", "jd1", "jd2")):
        raise ArgumentTypeError(
            f"from_astropy takes an astropy.time.Time; got {type(time).__name__}"
        )
    tdb = time.tdb
    et = ((tdb.jd1 - J2000_JD) + tdb.jd2) * _DAY
    return float(et) if np.ndim(et) == 0 else np.asarray(et, dtype=np.float64)


def to_astropy(et: Any) -> Any:
    """An ``astropy.time.Time`` in the TDB scale from TDB seconds past J2000."""
    from astropy.time import Time

    e = as_times(et, "to_astropy")
    return Time(np.full(e.shape, J2000_JD), e / _DAY, format="jd", scale="tdb")
