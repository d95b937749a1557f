"""Checks of what user callbacks return (accept, utility, screen, priority): one bool, one
number, or one per time of a batch; anything unusable raises :class:`gsv.CallbackError`."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import CallbackError
from ..graph import show

__all__ = ["bool_result", "number_result", "per_time_result"]


def bool_result(r: Any, who: str, about: Any) -> bool:
    """What ``accept`` or ``screen`` returned, as a bool; NaN, None, numbers other than 0 and 1
    and arrays of more than one value are refused."""
    if isinstance(r, bool | np.bool_):
        return bool(r)
    if isinstance(r, int | np.integer) and r in (0, 1):
        return bool(r)
    if isinstance(r, np.ndarray) and r.dtype == np.bool_ and r.size == 1:
        return bool(r.reshape(()))
    raise CallbackError(
        f"{who} must return True or False; it returned {show(r)} for {about!r}"
    )


def number_result(r: Any, who: str, about: Any, *, lower_first: bool = False) -> float:
    """What ``utility`` (higher is better: -inf ranks a derivation last) or ``priority``
    (``lower_first``: the lowest is extended first, +inf last) returned, as one float; None,
    NaN, strings and arrays of more than one value are refused."""
    order, last = ("lower is extended first", "inf") if lower_first else (
        "higher is better", "-inf")
    if r is None or isinstance(r, str | bytes):
        raise CallbackError(
            f"{who} must return a number ({order}; {last} ranks last); it returned "
            f"{show(r)} for {about!r}"
        )
    try:
        arr = np.asarray(r, dtype=np.float64)
    except (TypeError, ValueError):
        raise CallbackError(
            f"{who} must return a number; it returned {show(r)} for {about!r}"
        ) from None
    if arr.size != 1:
        raise CallbackError(
            f"{who} must return one number per derivation; got an array of shape {arr.shape} "
            f"for {about!r} (reduce it over the batch, e.g. with np.mean, or use per_time=True)"
        )
    val = float(arr.reshape(()))
    if np.isnan(val):
        raise CallbackError(
            f"{who} returned NaN for {about!r}; return {last} for it to rank last ({order})"
        )
    return val


def per_time_result(
    r: Any, who: str, shape: tuple[int, ...], about: Any, *, number: bool
) -> np.ndarray[Any, Any]:
    """A per-time callback result (a scalar, or an array broadcasting to the batch ``shape``
    without changing it) as an array of ``shape``: floats without NaN, or bools."""
    if r is None or isinstance(r, str | bytes):
        raise CallbackError(f"{who} returned {show(r)} for {about!r}")
    try:
        arr = np.asarray(r)
    except (TypeError, ValueError):
        raise CallbackError(f"{who} returned {show(r)} for {about!r}") from None
    try:
        ok_shape = np.broadcast_shapes(arr.shape, shape) == shape
    except ValueError:
        ok_shape = False
    if not ok_shape:
        raise CallbackError(
            f"{who} returned an array of shape {arr.shape}; expected one value, or one per time "
            f"(shape {shape}), for {about!r}"
        )
    if number:
        if arr.dtype.kind not in "biuf":
            raise CallbackError(f"{who} must return numbers; it returned {show(r)}")
        out = np.broadcast_to(arr.astype(np.float64, copy=False), shape)
        if np.any(np.isnan(out)):
            raise CallbackError(
                f"{who} returned NaN for {about!r}; return -inf to rank a value last"
            )
        return out
    if arr.dtype == np.bool_ or (arr.dtype.kind in "iu" and np.all((arr == 0) | (arr == 1))):
        return np.broadcast_to(arr.astype(bool, copy=False), shape)
    raise CallbackError(
        f"{who} must return True or False (or one per time); it returned {show(r)} for "
        f"{about!r}"
    )


