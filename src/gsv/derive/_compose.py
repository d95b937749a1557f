"""Composing a path: the derived value at the query's times, with its covariance and rate.

:func:`evaluate_hops` samples the hops (:mod:`._sampling`), composes their factors into prefix
products (:mod:`._jacobians`), propagates the covariance with the path's dependencies
(:mod:`._covariance`) and the rate, and gives the result the batch shape the times ask for. A
result that is not finite is unknown where unknown inputs explain it, and otherwise a
:class:`~gsv.NonFiniteError` naming the path.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from .._arrays import BoolArray, FloatArray, mv
from ..errors import CallbackError, NonFiniteError
from ..graph import DependencyTable, Hop
from ..relations import Relationship
from ._covariance import (
    check_joint,
    covariance,
    negative_variances,
    other_method,
    path_dependencies,
)
from ._jacobians import batch_of, factors_and_prefix, path_jacobians, path_rate
from ._sampling import query_shape, sample_hops

__all__ = ["describe", "evaluate_hops"]

#: A rate computed only when it is read.
LazyRate = Callable[[], FloatArray]


def evaluate_hops(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    t: Any,
    deps: DependencyTable,
    predicted: list[BoolArray] | None = None,
    hop_times: tuple[float | None, ...] | None = None,
    method: str = "first",
    samples: int = 100_000,
    seed: Any = None,
    validate_joint: bool = False,
    pairs: list[tuple[int, int, FloatArray]] | None = None,
) -> Relationship:
    """Compose the hops at time ``t`` (or at ``hop_times``, one per hop) with first-order
    covariance propagation, or ``method``'s. Where an edge answered from a prediction, its mask
    is appended to ``predicted``. ``pairs``: the hops' dependencies when the caller knows them
    (:func:`path_dependencies` of constant dependencies between distinct edges, at one time),
    else found here.

    A result that is not finite is unknown where unknown inputs explain it, and otherwise a
    :class:`~gsv.NonFiniteError` naming the path (an overflow, or a user type's hook returning
    NaN or inf) — also when numpy's floating-point warnings are errors."""
    mark = 0 if predicted is None else len(predicted)
    args = (cls, hops, t, deps, predicted, hop_times, method, samples, seed, validate_joint,
            pairs)
    try:
        return _evaluate(*args)
    except (RuntimeWarning, FloatingPointError):
        # numpy's overflow/invalid warnings raised as errors: evaluate again quietly and say
        # what went wrong in gsv's terms
        if predicted is not None:
            del predicted[mark:]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return _evaluate(*args)


def _evaluate(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    t: Any,
    deps: DependencyTable,
    predicted: list[BoolArray] | None,
    hop_times: tuple[float | None, ...] | None,
    method: str,
    samples: int,
    seed: Any,
    validate_joint: bool,
    pairs: list[tuple[int, int, FloatArray]] | None,
) -> Relationship:
    if not hops:
        return cls.identity(query_shape(t, hop_times))
    stored = sample_hops(cls, hops, t, hop_times, predicted)
    factors, prefix = factors_and_prefix(cls, hops, stored)
    result = prefix[-1]
    nd = len(cls.param_shape)
    if result.shape[result.ndim - nd :] != cls.param_shape or result.ndim < nd:
        raise CallbackError(
            f"{cls.__name__}.compose_params returned parameters of shape {result.shape} along "
            f"{describe(hops)}; expected (..., {', '.join(map(str, cls.param_shape))})"
        )
    pair_deps = path_dependencies(hops, deps, stored, t, hop_times) if pairs is None else pairs
    if validate_joint and pair_deps:
        check_joint(cls, hops, stored, pair_deps)
    cov, rate = _first_order(cls, hops, stored, factors, prefix, pair_deps, result)
    if validate_joint and pair_deps:
        bad = negative_variances(cov)
        if bad is not None:  # at times the spot check did not examine: examine those
            check_joint(cls, hops, stored, pair_deps, times=bad)
    if method != "first":
        cov = other_method(cls, hops, stored, pair_deps, result, method, samples, seed)
    return _assemble(cls, hops, stored, factors, result, cov, rate, query_shape(t, hop_times))


def _first_order(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    factors: list[FloatArray],
    prefix: list[FloatArray],
    pair_deps: list[tuple[int, int, FloatArray]],
    result: FloatArray,
) -> tuple[FloatArray | None, LazyRate | None]:
    """The first-order covariance (None when every input is exact) and the rate, computed only
    when read (None when not tracked: constant edges have rate zero; a time-varying edge without
    a rate leaves the derived rate untracked)."""
    need_cov = bool(pair_deps) or any(s._cov is not None for s in stored)
    need_rate = any(s._rate_src is not None for s in stored) and all(
        s._rate_src is not None or h.edge.is_constant for h, s in zip(hops, stored, strict=True)
    )
    if need_rate and not need_cov and cls.core.left_jacobian_is_identity:
        def transported() -> FloatArray:
            return path_rate(cls, hops, stored, factors, prefix)

        return None, transported
    if not (need_cov or need_rate):
        return None, None
    jac = path_jacobians(cls, hops, stored, factors, prefix)
    cov = covariance(cls, jac, stored, pair_deps, result) if need_cov else None
    if not need_rate:
        return cov, None
    batch_shape = batch_of(cls, result)

    def rate() -> FloatArray:
        total: FloatArray = np.zeros(batch_shape + (cls.dof,))
        for j, s in zip(jac, stored, strict=True):
            r = s._rate
            if r is not None:
                total = total + mv(j, r)
        return total

    return cov, rate


def _assemble(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    factors: list[FloatArray],
    result: FloatArray,
    cov: FloatArray | None,
    lazy_rate: LazyRate | None,
    target: tuple[int, ...],
) -> Relationship:
    """The derived value at the batch shape the query's times ask for (an array of times always
    gives that batch axis, even where every edge is constant), unknown where unknown inputs
    make it so; NonFiniteError for NaN or inf they do not explain."""
    nd = len(cls.param_shape)
    have = batch_of(cls, result)
    spread = False
    if have != target:
        target = np.broadcast_shapes(have, target)
        if have != target:
            result = np.broadcast_to(result, target + cls.param_shape)
            spread = True
            if cov is not None:
                cov = np.broadcast_to(cov, target + (cls.dof, cls.dof))
            if lazy_rate is not None:
                lazy_rate = _broadcast_rate(lazy_rate, target + (cls.dof,))
    known = all(s._known for s in stored)
    # (a sum is non-finite when any entry is; a finite sum that overflows is checked in full)
    finite = math.isfinite(result.sum()) and (cov is None or math.isfinite(cov.sum()))
    owned = result if len(hops) > 1 or spread else np.array(result)
    if known and finite:
        return cls.core.new(owned, cov, True, lazy_rate)
    mask = np.zeros(result.shape[: result.ndim - nd], dtype=bool)
    for s in stored:
        mask = mask | ~s.known
    axes = tuple(range(-nd, 0))
    for f in factors:
        mask = mask | np.any(np.isnan(f), axis=axes)
    # NaN or inf that unknown inputs do not explain: an overflow, or a user type's hook
    bad = ~np.all(np.isfinite(result), axis=axes)
    if cov is not None:
        bad = bad | ~np.all(np.isfinite(cov), axis=(-2, -1))
    bad = bad & ~mask
    if np.any(bad):
        raise _non_finite(cls, hops, bad, result, cov)
    if known and not np.any(mask):
        return cls.core.new(owned, cov, True, lazy_rate)
    out = cls.core.new(np.array(result), cov, False, None if lazy_rate is None else lazy_rate())
    return out.core.mark_unknown(out, mask)


def describe(hops: tuple[Hop, ...]) -> str:
    """The path of ``hops`` for messages (frozen runs by their hops)."""
    return "the path " + ", ".join(
        repr(h) if hasattr(h.edge, "frm") else h.edge.label() for h in hops
    )


def _non_finite(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    bad: np.ndarray[Any, np.dtype[np.bool_]],
    result: FloatArray,
    cov: FloatArray | None,
) -> NonFiniteError:
    where = np.argwhere(bad)[0] if bad.ndim else ()
    at = f" at batch index {tuple(int(i) for i in where)}" if bad.ndim else ""
    p_bad = not bool(np.all(np.isfinite(result[tuple(where)])))
    what = "parameters" if p_bad else "covariance"
    return NonFiniteError(
        f"composing {describe(hops)} ({cls.__name__}) gave non-finite {what}{at} from known, "
        "finite edge values: an overflow, or a relationship type's compose_params / Jacobians "
        "returning NaN or inf. A derived value is never reported known with NaN or inf inside."
    )


def _broadcast_rate(
    f: Callable[[], FloatArray], shape: tuple[int, ...]
) -> Callable[[], FloatArray]:
    def rate() -> FloatArray:
        out: FloatArray = np.array(np.broadcast_to(f(), shape))
        return out

    return rate


