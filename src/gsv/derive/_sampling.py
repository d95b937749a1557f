"""Sampling a path's edges at the query's times: one time, a batch, or a time per hop."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import BoolArray
from ..errors import TimelineRangeError, TimeRequiredError
from ..graph import Hop
from ..relations import Relationship
from ..timelines import checked_interpolation

__all__ = ["edge_span", "in_context", "latest_common_time", "query_shape", "sample_hops"]


def in_context(exc: TimelineRangeError, frm: Any, to: Any) -> TimelineRangeError:
    """``exc`` (a hop's timeline without data at the query time) saying which lookup it broke,
    as tf2 names the frames: the same class, timeline, coverage and times."""
    prefix = f"looking up {frm!r}→{to!r}: "
    if str(exc).startswith(prefix):
        return exc
    return type(exc)(prefix + str(exc), timeline=exc.timeline, coverage=exc.coverage,
                     times=exc.times)


def sample_hops(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    t: Any,
    hop_times: tuple[Any, ...] | None,
    predicted: list[BoolArray] | None,
) -> list[Relationship]:
    """Each hop's stored value (its edge's direction) at ``t``, or at its own time in
    ``hop_times``; where an edge answered from a prediction, its mask is appended to
    ``predicted``."""
    if hop_times is None and t is not None and np.ndim(t) == 0:
        sampled = _sample_one_time(cls, hops, t)
    elif hop_times is None:
        sampled = [h.edge.sample(t) for h in hops]
    else:
        sampled = [h.edge.sample(ht) for h, ht in zip(hops, hop_times, strict=True)]
    if predicted is not None:
        for _, p in sampled:
            if p is not None:
                predicted.append(p)
    return [s for s, _ in sampled]


def _sample_one_time(
    cls: type[Relationship], hops: tuple[Hop, ...], t: Any
) -> list[tuple[Relationship, Any]]:
    """Sample every hop at one time; linearly interpolated edges are interpolated together in
    one vectorized call (identical arithmetic to a batch of times)."""
    tt = t if isinstance(t, np.ndarray) else np.asarray(t, dtype=np.float64)
    out: list[Any] = [None] * len(hops)
    parts: list[tuple[Any, ...]] = []
    where: list[tuple[int, Any]] = []
    for k, h in enumerate(hops):
        src = getattr(h.edge, "source", None)
        get = getattr(src, "_linear_parts", None)
        pieces = get(tt) if get is not None else None
        if pieces is None or getattr(src, "relation_type", None) is not cls:
            out[k] = h.edge.sample(t)
        else:
            parts.append(pieces[:5])
            where.append((k, pieces[5]))
    if parts:
        for (k, cov), (p, r) in zip(where, cls.core.interpolate_many(parts), strict=True):
            if cls.core.user_type:
                p = checked_interpolation(cls, p, np.shape(tt))
            out[k] = (cls.core.new(p, cov, True, r), None)
    return out


def query_shape(t: Any, hop_times: tuple[float | None, ...] | None) -> tuple[int, ...]:
    """The batch shape the query's times ask for: ``()`` for a scalar time or ``t=None``."""
    if hop_times is None:
        if isinstance(t, np.ndarray):
            return tuple(t.shape)
        return () if t is None else tuple(np.shape(t))
    shapes = [np.shape(ht) for ht in hop_times if ht is not None]
    return tuple(np.broadcast_shapes(*shapes)) if shapes else ()


def edge_span(edge: Any) -> tuple[float, float] | None:
    """(first, last) time an edge has data; None for a constant edge."""
    src = edge.source
    if isinstance(src, Relationship):
        return None
    lo, hi = src.coverage
    return float(lo), float(hi)


def latest_common_time(hops: tuple[Hop, ...]) -> float | None:
    """The latest time every time-varying edge of ``hops`` has data (None: all constant).
    An edge whose coverage has no end (a Kepler orbit, a constant timeline without ``end``)
    bounds nothing; when no edge has an end there is no latest time: TimeRequiredError."""
    spans = [s for s in (edge_span(h.edge) for h in hops) if s is not None]
    if not spans:
        return None
    lo = max(s[0] for s in spans)
    ends = [s[1] for s in spans if np.isfinite(s[1])]
    if not ends:
        labels = ", ".join(h.edge.label() for h in hops if edge_span(h.edge) is not None)
        raise TimeRequiredError(
            f"the path's time-varying edges ({labels}) have data without end, so there is no "
            "latest time to answer at; pass t="
        )
    hi = min(ends)
    if hi < lo:
        raise TimelineRangeError(
            "the edges of this path have no time in common: their data spans do not overlap "
            f"(latest start {lo!r} > earliest end {hi!r})"
        )
    return hi


