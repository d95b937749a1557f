"""Collecting candidate paths from an enumeration: up to a bound, and whether that was all."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from ..graph import Hop

__all__ = ["take"]


def take(
    paths: Iterable[Any],
    max_paths: int,
    check: Callable[[Any], tuple[Hop, ...]] = tuple,
) -> tuple[list[tuple[Hop, ...]], bool]:
    """The first ``max_paths`` paths of ``paths`` (each passed through ``check``), and True when
    the enumeration ended before the bound (every path was seen; False when it stopped at
    ``max_paths``, whether or not more paths exist)."""
    out: list[tuple[Hop, ...]] = []
    for p in paths:
        out.append(check(p))
        if len(out) == max_paths:
            return out, False
    return out, True
