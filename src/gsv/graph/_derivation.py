"""Derivations: a path through a GSV, evaluated by composing its hops.

Covariance propagation (first order, every relationship type). A path of hops with factors
``F_i`` (the edge's value, or its inverse for a hop walked backward) has prefix products
``P_i = F_1 @ ... @ F_i``. With ``(Ja_k, Jb_k)`` the Jacobians of ``P_{k-1} @ F_k`` with respect
to its two operands and ``D_i`` the identity (forward hop) or the inverse's Jacobian (backward
hop), the Jacobian of the result with respect to edge ``i``'s stored perturbation is::

    J_i = Ja_n ... Ja_{i+1} · Jb_i · D_i

For ``Transform`` (left perturbation) that is ``+Ad(P_{i-1})`` for a forward hop and
``-Ad(P_i)`` for a backward hop. The derived covariance is ``Σ = J Σ_joint Jᵀ``, where
``Σ_joint`` holds each edge's covariance on its diagonal and the GSV's dependencies
(cross-covariances ``E[ξ_a ξ_bᵀ]`` between edges, for their stored directions) off it.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    BatchShapeError,
    CallbackError,
    CovarianceError,
    InvalidArgumentError,
    NonFiniteError,
    TimelineRangeError,
    TimeRequiredError,
    UnknownEdgeError,
)
from ..relations import Relationship
from ..timelines import as_times
from ._edge import Hop
from ._methods import check_fourth_order, fourth_order_path, joint_covariance, monte_carlo_path

if TYPE_CHECKING:
    from ._gsv import GSV

DependencyTable = Mapping[tuple[int, int], FloatArray]


def evaluate_hops(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    t: Any,
    deps: DependencyTable,
    predicted: list[np.ndarray[Any, np.dtype[np.bool_]]] | None = None,
    hop_times: tuple[float | None, ...] | None = None,
    method: str = "first",
    samples: int = 100_000,
    seed: Any = None,
    validate_joint: bool = False,
) -> Relationship:
    """Compose the hops at time ``t`` with first-order covariance propagation (see module doc).
    Where an edge answered from a prediction, its mask is appended to ``predicted``.

    A result that is not finite is unknown where unknown inputs explain it, and otherwise a
    :class:`~gsv.NonFiniteError` naming the path (an overflow, or a user type's hook returning
    NaN or inf) — also when numpy's floating-point warnings are errors."""
    mark = 0 if predicted is None else len(predicted)
    args = (cls, hops, t, deps, predicted, hop_times, method, samples, seed, validate_joint)
    try:
        return _evaluate_hops(*args)
    except (RuntimeWarning, FloatingPointError):
        # numpy's overflow/invalid warnings raised as errors: evaluate again quietly and say
        # what went wrong in gsv's terms
        if predicted is not None:
            del predicted[mark:]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return _evaluate_hops(*args)


def _evaluate_hops(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    t: Any,
    deps: DependencyTable,
    predicted: list[np.ndarray[Any, np.dtype[np.bool_]]] | None = None,
    hop_times: tuple[float | None, ...] | None = None,
    method: str = "first",
    samples: int = 100_000,
    seed: Any = None,
    validate_joint: bool = False,
) -> Relationship:
    n = len(hops)
    if n == 0:
        return cls.identity(_query_shape(t, hop_times))
    if hop_times is None and t is not None and np.ndim(t) == 0:
        sampled = _sample_one_time(cls, hops, t)
    elif hop_times is None:
        sampled = [h.edge.sample(t) for h in hops]
    else:
        sampled = [h.edge.sample(ht) for h, ht in zip(hops, hop_times, strict=True)]
    stored = [s for s, _ in sampled]
    if predicted is not None:
        for _, p in sampled:
            if p is not None:
                predicted.append(p)
    factors = [
        s._params
        if h.forward
        else (
            h.edge.inverse_constant()._params
            if h.edge.is_constant
            else cls.core.inverse_params(s._params)
        )
        for h, s in zip(hops, stored, strict=True)
    ]
    known = all(s._known for s in stored)
    prefix = [factors[0]]
    for k in range(1, n):
        prefix.append(cls.core.compose_params(prefix[-1], factors[k]))
    result = prefix[-1]
    nd = len(cls.param_shape)
    if result.shape[result.ndim - nd :] != cls.param_shape or result.ndim < nd:
        raise CallbackError(
            f"{cls.__name__}.compose_params returned parameters of shape {result.shape} along "
            f"{_describe(hops)}; expected (..., {', '.join(map(str, cls.param_shape))})"
        )
    pair_deps = _path_dependencies(hops, deps, stored, t, hop_times)
    if validate_joint and pair_deps:
        _check_joint(cls, hops, stored, pair_deps)
    cov: FloatArray | None = None
    rate: FloatArray | None = None
    need_cov = bool(pair_deps) or any(s._cov is not None for s in stored)
    # Rates: constant edges are constant in time (zero rate); a time-varying edge without a rate
    # leaves the derived rate untracked.
    need_rate = any(s._rate_src is not None for s in stored) and all(
        s._rate_src is not None or h.edge.is_constant for h, s in zip(hops, stored, strict=True)
    )
    lazy_rate: Callable[[], FloatArray] | None = None
    if need_rate and not need_cov and cls.core.left_jacobian_is_identity:
        # the rate is computed only if it is read
        def lazy_rate() -> FloatArray:
            return _path_rate(cls, hops, stored, factors, prefix)
    elif need_cov or need_rate:
        jac = _path_jacobians(cls, hops, stored, factors, prefix)
        if need_cov:
            cov = _covariance(cls, jac, stored, pair_deps, result)
        if need_rate:
            batch_shape = _batch(cls, result)

            def lazy_rate() -> FloatArray:
                total: FloatArray = np.zeros(batch_shape + (cls.dof,))
                for j, s in zip(jac, stored, strict=True):
                    r = s._rate
                    if r is not None:
                        total = total + _mv(j, r)
                return total
    if method != "first":
        cov = _other_method(cls, hops, stored, pair_deps, result, method, samples, seed)
    # An array of times always gives that batch axis, even where every edge is constant.
    target = _query_shape(t, hop_times)
    have = _batch(cls, result)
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
    # (a sum is non-finite when any entry is; a finite sum that overflows is checked in full)
    finite = math.isfinite(result.sum()) and (cov is None or math.isfinite(cov.sum()))
    if not known or not finite:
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
            return cls.core.new(result if n > 1 or spread else np.array(result), cov, True,
                            rate if lazy_rate is None else lazy_rate)
        out = cls.core.new(np.array(result), cov, False, rate if lazy_rate is None else lazy_rate())
        return out.core.mark_unknown(out, mask)
    return cls.core.new(result if n > 1 or spread else np.array(result), cov, True,
                    rate if lazy_rate is None else lazy_rate)


def _describe(hops: tuple[Hop, ...]) -> str:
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
        f"composing {_describe(hops)} ({cls.__name__}) gave non-finite {what}{at} from known, "
        "finite edge values: an overflow, or a relationship type's compose_params / Jacobians "
        "returning NaN or inf. A derived value is never reported known with NaN or inf inside."
    )


def _query_shape(t: Any, hop_times: tuple[float | None, ...] | None) -> tuple[int, ...]:
    """The batch shape the query's times ask for: ``()`` for a scalar time or ``t=None``."""
    if hop_times is None:
        if isinstance(t, np.ndarray):
            return tuple(t.shape)
        return () if t is None else tuple(np.shape(t))
    shapes = [np.shape(ht) for ht in hop_times if ht is not None]
    return tuple(np.broadcast_shapes(*shapes)) if shapes else ()


def _broadcast_rate(
    f: Callable[[], FloatArray], shape: tuple[int, ...]
) -> Callable[[], FloatArray]:
    def rate() -> FloatArray:
        out: FloatArray = np.array(np.broadcast_to(f(), shape))
        return out

    return rate


def across_times(
    first: Derivation, t_first: Any, second: Derivation, t_second: Any
) -> Relationship:
    """``first`` (ending where ``second`` starts) at ``t_first`` composed with ``second`` at
    ``t_second``, as one walk with per-hop times: shared edges and dependencies between the two
    halves are accounted for (see :func:`_path_dependencies` for the rule across times)."""
    try:
        np.broadcast_shapes(np.shape(t_first), np.shape(t_second))
    except ValueError:
        raise BatchShapeError(
            f"time travel: the two times must broadcast together; got shapes "
            f"{np.shape(t_first)} and {np.shape(t_second)}"
        ) from None
    gsv = first.gsv
    hops = first.hops + second.hops
    for h in hops:
        if h.edge.gsv is None:
            raise UnknownEdgeError(
                f"edge {h.edge.label()} was removed from its GSV during the query"
            )
    times = (t_first,) * len(first.hops) + (t_second,) * len(second.hops)
    table = gsv._dependency_table()
    value = evaluate_hops(gsv.relation_type, hops, None, table, None, times,
                          validate_joint=bool(table))
    # the batch of both times, also when one half (or both) is the identity
    target = tuple(np.broadcast_shapes(value.shape, np.shape(t_first), np.shape(t_second)))
    return value if value.shape == target else value.broadcast_to(target)


def edge_span(edge: Any) -> tuple[float, float] | None:
    """(first, last) time an edge has data; None for a constant edge."""
    src = edge.source
    if isinstance(src, Relationship):
        return None
    lo, hi = src.coverage
    return float(lo), float(hi)


def latest_common_time(hops: tuple[Hop, ...]) -> float | None:
    spans = [s for s in (edge_span(h.edge) for h in hops) if s is not None]
    if not spans:
        return None
    lo = max(s[0] for s in spans)
    hi = min(s[1] for s in spans)
    if hi < lo:
        raise TimelineRangeError(
            "the edges of this path have no time in common: their data spans do not overlap "
            f"(latest start {lo!r} > earliest end {hi!r})"
        )
    return hi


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
            out[k] = (cls.core.new(p, cov, True, r), None)
    return out


def _path_dependencies(
    hops: tuple[Hop, ...],
    deps: DependencyTable,
    stored: list[Relationship] | None = None,
    t: Any = None,
    hop_times: tuple[Any, ...] | None = None,
) -> list[tuple[int, int, FloatArray]]:
    """Cross-covariances between the hops' edges: (i, j, C_ij) with i < j (hop indices). An edge
    walked twice (a closed walk comparing two derivations) is perfectly correlated with itself:
    its block is its own covariance.

    With per-hop times (``hop_times``: latest data per edge, time travel) a constant edge is one
    random variable at every time, but a time-varying edge's values at two *different* times are
    separate estimates, taken as independent; a dependency between two edges is their
    cross-covariance at one time, so it applies when either edge is constant (at the other's
    time) or when both are evaluated at the same time, and is dropped between two time-varying
    edges evaluated at different times."""
    ids = [h.edge.id for h in hops]
    repeated = len(set(ids)) < len(ids)
    if not deps and not repeated:
        return []
    out: list[tuple[int, int, FloatArray]] = []
    for i in range(len(ids)):
        for j in range(i + 1, len(ids)):
            a, b = ids[i], ids[j]
            same: Any = True
            ti = tj = t
            if hop_times is not None:
                ti, tj = hop_times[i], hop_times[j]
                ci, cj = hops[i].edge.is_constant, hops[j].edge.is_constant
                same = True if (ci or cj) else _same_times(ti, tj)
                if same is False:
                    continue
                ti = tj = tj if ci else ti
            if a == b:
                own = None if stored is None else stored[i]._cov
                c = own
            elif a < b:
                c = _resolve(deps.get((a, b)), ti, hops[i], hops[j])
            else:
                c = _resolve(deps.get((b, a)), ti, hops[i], hops[j])
                c = None if c is None else np.swapaxes(c, -1, -2)
            if c is not None:
                if same is not True:  # equal at some times of a batch only
                    c = np.where(same[..., None, None], c, 0.0)
                out.append((i, j, c))
    return out


def _same_times(ti: Any, tj: Any) -> Any:
    """True, False, or a boolean array: where two hops' times are equal."""
    if ti is None or tj is None:
        return ti is None and tj is None
    eq = np.equal(ti, tj)
    if bool(np.all(eq)):
        return True
    if not bool(np.any(eq)):
        return False
    return eq


#: How many times of a large batch the joint-covariance check examines.
_JOINT_CHECK_TIMES = 64


def _check_joint(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    pair_deps: list[tuple[int, int, FloatArray]],
) -> None:
    """The joint covariance of the path's edges with its dependencies must be PSD; otherwise
    name the dependency whose removal restores it."""
    ids = [h.edge.id for h in hops]
    cross = [(i, j, c) for i, j, c in pair_deps if ids[i] != ids[j]]
    if not cross:
        return
    batch = np.broadcast_shapes(*(s.shape for s in stored), *(c.shape[:-2] for *_, c in cross))
    n_t = int(np.prod(batch))
    if n_t > _JOINT_CHECK_TIMES:
        # spot-check a bounded number of evenly spaced times of a large batch
        pick = np.unique(np.linspace(0, n_t - 1, _JOINT_CHECK_TIMES).astype(np.int64))
        stored = [s.broadcast_to(batch).__getitem__(np.unravel_index(pick, batch))
                  if s.shape else s for s in stored]
        cross = [(i, j, np.broadcast_to(c, batch + c.shape[-2:])[np.unravel_index(pick, batch)]
                  if c.ndim > 2 else c) for i, j, c in cross]

    def smallest(deps: list[tuple[int, int, FloatArray]], fast: bool = False) -> float:
        """Smallest eigenvalue relative to the largest (>= -1e-9: PSD). With ``fast``, a
        Cholesky factorization with a 1e-9 relative jitter answers "PSD" cheaply when it can.
        (A repeated edge enters as an independent copy: that does not change PSD-ness.)"""
        joint = joint_covariance(cls, hops, stored, deps)
        n_d = joint.shape[-1]
        if fast:
            diag = np.diagonal(joint, axis1=-2, axis2=-1)
            jitter = 1e-9 * np.max(np.abs(diag), axis=-1, keepdims=True) + 1e-300
            try:
                np.linalg.cholesky(joint + jitter[..., None] * np.eye(n_d))
                return 0.0
            except np.linalg.LinAlgError:
                pass
        eig = np.linalg.eigvalsh(joint)
        scale = np.maximum(np.abs(eig[..., -1]), 1e-300)
        return float(np.min(eig[..., 0] / scale))

    if smallest(cross, fast=True) >= -1e-9:
        return
    culprits = [
        f"{hops[i].edge.label()} & {hops[j].edge.label()}"
        for k, (i, j, _) in enumerate(cross)
        if smallest(cross[:k] + cross[k + 1 :]) >= -1e-9
    ]
    involved = ", ".join(f"{hops[i].edge.label()} & {hops[j].edge.label()}" for i, j, _ in cross)
    named = ("; removing any one of these restores it: " + ", ".join(culprits)) if culprits else ""
    raise CovarianceError(
        "the joint covariance of this derivation's edges with their dependencies is not "
        f"positive semi-definite (dependencies on the path: {involved}){named}. Dependencies "
        "set one at a time are only checked pair by pair; set a correlated group with "
        "set_dependencies to check it as a whole."
    )


def _resolve(c: Any, t: Any, hi: Hop, hj: Hop) -> FloatArray | None:
    """A dependency's value at ``t`` (constant, or a MatrixTimeline)."""
    if c is None or isinstance(c, np.ndarray):
        return c
    if t is None:
        raise TimeRequiredError(
            f"t=None, but the dependency between {hi.edge.label()} and {hj.edge.label()} is "
            "time-varying; pass t="
        )
    out: FloatArray = c.at(t)
    return out


def _batch(cls: type[Relationship], p: FloatArray) -> tuple[int, ...]:
    return tuple(p.shape[: p.ndim - len(cls.param_shape)])


def _mv(m: FloatArray, v: FloatArray) -> FloatArray:
    out: FloatArray = (m @ v[..., None])[..., 0]
    return out


def _other_method(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    pair_deps: list[tuple[int, int, FloatArray]],
    result: FloatArray,
    method: str,
    samples: int,
    seed: Any,
) -> FloatArray | None:
    if method == "fourth":
        check_fourth_order(cls, pair_deps)
        if not any(s._cov is not None for s in stored):
            return None
        return fourth_order_path(hops, stored)
    check_method(method, samples, seed)
    if not (pair_deps or any(s._cov is not None for s in stored)):
        return None
    return monte_carlo_path(cls, hops, stored, pair_deps, result, int(samples), seed)


METHODS = ("first", "fourth", "monte_carlo")


def check_method(method: Any, samples: Any = 100_000, seed: Any = None) -> None:
    """Validate ``method=``, and for ``"monte_carlo"`` ``samples=`` and ``seed=``, before any
    work is done (InvalidArgumentError / ArgumentTypeError)."""
    if not isinstance(method, str):
        raise ArgumentTypeError(
            f"method must be a string, one of {', '.join(map(repr, METHODS))}; got "
            f"{type(method).__name__} {method!r}"
        )
    if method not in METHODS:
        raise InvalidArgumentError(
            f"method must be one of {', '.join(map(repr, METHODS))}; got {method!r}"
        )
    if method != "monte_carlo":
        return
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)):
        raise ArgumentTypeError(
            f"samples must be an integer >= 2 (how many Monte Carlo draws); got "
            f"{type(samples).__name__} {samples!r}"
        )
    if samples < 2:
        raise InvalidArgumentError(
            f"samples must be an integer >= 2 (how many Monte Carlo draws); got {samples!r}"
        )
    if seed is not None and (isinstance(seed, bool) or not isinstance(
            seed, (int, np.integer, np.random.Generator, np.random.SeedSequence,
                   np.random.BitGenerator))):
        raise ArgumentTypeError(
            "seed must be None, a non-negative integer, a numpy SeedSequence, BitGenerator or "
            f"Generator; got {type(seed).__name__} {seed!r}"
        )
    if isinstance(seed, (int, np.integer)) and seed < 0:
        raise InvalidArgumentError(f"seed must be a non-negative integer; got {seed!r}")


def _path_rate(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    factors: list[FloatArray],
    prefix: list[FloatArray],
) -> FloatArray:
    """Σ_i J_i η_i when d(a@b)/da = I: each hop's rate transported by its prefix."""
    total: FloatArray | None = None
    for i, (h, s) in enumerate(zip(hops, stored, strict=True)):
        if s._rate is None:
            continue
        eta = s._rate if h.forward else cls.core.transport_inverse(s._params, s._rate)
        moved = eta if i == 0 else cls.core.transport(prefix[i - 1], factors[i], eta)
        total = moved if total is None else total + moved
    assert total is not None
    out: FloatArray = np.broadcast_to(total, _batch(cls, prefix[-1]) + (cls.dof,)).copy()
    return out


def _path_jacobians(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    factors: list[FloatArray],
    prefix: list[FloatArray],
) -> list[FloatArray]:
    """J_i: derivative of the path's result with respect to edge i's stored perturbation."""
    n = len(hops)
    d = cls.dof
    ident = cls.core.identity_params()
    jac: list[FloatArray] = [np.empty(0)] * n
    suffix: FloatArray | None = None  # Ja_n ... Ja_{i+1}
    for i in range(n - 1, -1, -1):
        before = prefix[i - 1] if i > 0 else ident
        ja, jb = cls.core.compose_jacobians(before, factors[i])
        ji = jb if hops[i].forward else jb @ cls.core.inverse_jacobian(stored[i]._params)
        if suffix is not None:
            ji = suffix @ ji
        jac[i] = ji
        if not _is_identity(ja, d):
            suffix = ja if suffix is None else suffix @ ja
    return jac


def _covariance(
    cls: type[Relationship],
    jac: list[FloatArray],
    stored: list[Relationship],
    pair_deps: list[tuple[int, int, FloatArray]],
    result: FloatArray,
) -> FloatArray:
    """Σ = J Σ_joint Jᵀ, with the cross blocks of the dependencies."""
    d = cls.dof
    cov = np.zeros(_batch(cls, result) + (d, d))
    for i, s in enumerate(stored):
        if s._cov is not None:
            cov = cov + jac[i] @ s._cov @ np.swapaxes(jac[i], -1, -2)
    for i, j, c in pair_deps:
        term = jac[i] @ c @ np.swapaxes(jac[j], -1, -2)
        cov = cov + term + np.swapaxes(term, -1, -2)
    out: FloatArray = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    return out


def _is_identity(j: FloatArray, d: int) -> bool:
    return bool(np.array_equal(j, np.broadcast_to(np.eye(d), j.shape)))


def most_certain(d: Derivation) -> float:
    """The *most certain* utility: minus the trace of the derived covariance (the sum of its
    variances; for ``Transform`` m² and rad² added as numbers), averaged over a batch of times.
    An unknown value scores ``-inf``; an empty batch of times scores 0. It is the default of
    Transform, Offset and Gain GSVs (each type's default is its ``default_utility``)."""
    u = Relationship.core.default_utility(d.value)
    if u.size == 0:
        return 0.0
    if np.any(u == -np.inf):
        return float("-inf")
    return float(np.mean(u))


class Derivation:
    """A path between two nodes of a GSV, and the derived relationship along it at a time.

    ``hops`` are the edges walked (each forward, or backward = inverted), ``path`` the nodes,
    ``value`` the derived relationship at ``t`` with its covariance. ``evaluate(t)`` re-evaluates
    the same path at another time (float or array) without searching the graph again.
    """

    __slots__ = (
        "_plan",
        "_predicted",
        "_value",
        "frm",
        "gsv",
        "hops",
        "stamps",
        "t",
        "to",
        "utility",
    )

    def __init__(
        self,
        gsv: GSV,
        frm: str,
        to: str,
        hops: tuple[Hop, ...],
        t: Any,
        stamps: tuple[float | None, ...] | None = None,
    ) -> None:
        self.gsv = gsv
        self.frm = frm
        self.to = to
        self.hops = hops
        self.t = t
        #: per-hop times when each edge was evaluated at its own time (latest-data queries)
        self.stamps = stamps
        self.utility: float | None = None
        #: (version key, plan), published as one tuple so concurrent readers never pair a
        #: plan with another version's key; None before the first evaluation
        self._plan: tuple[Any, tuple[Hop, ...]] | None = None
        self._value, self._predicted = self._eval(t, stamps)

    def _eval(
        self,
        t: Any,
        stamps: tuple[float | None, ...] | None = None,
        method: str = "first",
        samples: int = 100_000,
        seed: Any = None,
    ) -> tuple[Relationship, np.ndarray[Any, np.dtype[np.bool_]] | bool]:
        if method != "first":
            check_method(method, samples, seed)
        for h in self.hops:
            if h.edge.gsv is None:
                raise UnknownEdgeError(
                    f"derivation {self.frm!r}→{self.to!r} uses edge {h.edge.label()}, which was "
                    "removed from its GSV; query the GSV again for a new derivation"
                )
        if t is not None:
            t = as_times(t, f"derivation {self.frm!r}→{self.to!r}")
        masks: list[np.ndarray[Any, np.dtype[np.bool_]]] = []
        gsv = self.gsv
        # the version first, then the table: a plan compiled from a newer table under an older
        # version is merely rebuilt next time, never a stale plan kept under a newer version
        version = gsv._version_key()
        table = gsv._dependency_table()
        constant = False
        validate = False
        if table:  # the joint covariance needs checking only where dependencies exist
            key = tuple(h.edge.id for h in self.hops)
            constant = all(h.edge.is_constant for h in self.hops) and all(
                isinstance(v, np.ndarray) for v in table.values()
            )
            validate = not (constant and gsv._joint_checked.get(key) == version)
        if method == "first" and stamps is None:
            plan = self._compiled(table, version)
            if t is not None and t.size > CHUNK:
                value = self._eval_chunked(t, table, masks, validate, plan)
            else:
                value = evaluate_hops(gsv.relation_type, plan, t, table, masks, None,
                                      "first", samples, seed, validate)
        else:
            value = evaluate_hops(
                gsv.relation_type, self.hops, t, table, masks, stamps,
                method, samples, seed, validate,
            )
        if constant and validate:
            if len(gsv._joint_checked) > 4096:
                gsv._joint_checked.clear()
            gsv._joint_checked[key] = version
        if not masks:
            return value, False
        out = np.zeros(np.shape(t), dtype=bool)
        for m in masks:
            out = out | m
        return value, out

    @property
    def is_valid(self) -> bool:
        """True while every edge of the path is still in its GSV. Changes elsewhere in the graph
        (other edges, nodes, constituents) and new values of the path's own state variables
        never invalidate a derivation: it reads its edges' sources live at every evaluation."""
        return all(h.edge.gsv is not None for h in self.hops)

    def _compiled(self, table: DependencyTable, key: Any) -> tuple[Hop, ...]:
        """The evaluation plan: runs of consecutive constant edges that no dependency touches are
        pre-composed once (with their covariance) into one factor; other hops stay live. Rebuilt
        when the GSV's version changes (a dependency may have been set on a run's edge)."""
        if not self.gsv.cache:
            return self.hops
        state = self._plan
        if state is not None and state[0] == key:
            return state[1]
        if state is None:
            # the first evaluation (at the query) runs the hops as they are; the plan pays off
            # from the second one on
            self._plan = (("first", key), self.hops)
            return self.hops
        dep_ids = {i for pair in table for i in pair}
        plan: list[Hop] = []
        run: list[Hop] = []
        cls = self.gsv.relation_type

        def flush() -> None:
            if len(run) >= 2:
                value = evaluate_hops(cls, tuple(run), None, {})
                plan.append(Hop(FrozenRun(tuple(run), value), True))  # type: ignore[arg-type]
            else:
                plan.extend(run)
            run.clear()

        for h in self.hops:
            if h.edge.is_constant and h.edge.id not in dep_ids:
                run.append(h)
            else:
                flush()
                plan.append(h)
        flush()
        compiled = tuple(plan)
        self._plan = (key, compiled)
        return compiled

    def _eval_chunked(
        self,
        t: FloatArray,
        table: DependencyTable,
        masks: list[np.ndarray[Any, np.dtype[np.bool_]]],
        validate: bool,
        plan: tuple[Hop, ...],
    ) -> Relationship:
        """Evaluate a large batch of times in chunks of ``CHUNK``: the same vectorized
        computation, with temporaries small enough to stay in cache."""
        cls = self.gsv.relation_type
        flat = t.reshape(-1)
        parts = []
        chunk_masks: list[np.ndarray[Any, np.dtype[np.bool_]]] = []
        deferred = False
        for start in range(0, flat.size, CHUNK):
            sub_t = flat[start : start + CHUNK]
            sub_masks: list[np.ndarray[Any, np.dtype[np.bool_]]] = []
            part = evaluate_hops(cls, plan, sub_t, table, sub_masks, None,
                                 "first", 0, None, validate and start == 0)
            if part._rate_src is not None and not isinstance(part._rate_src, np.ndarray):
                # free the chunk's intermediates now; see below
                part = type(part).core.new(part._params, part._cov, part._known)
                deferred = True
            parts.append(part)
            m = np.zeros(sub_t.shape, dtype=bool)
            for x in sub_masks:
                m = m | x
            chunk_masks.append(m)
        if any(np.any(m) for m in chunk_masks):
            masks.append(np.concatenate(chunk_masks).reshape(t.shape))
        shape = t.shape
        params = np.concatenate([p._params for p in parts]).reshape(shape + cls.param_shape)
        cov = None
        if any(p._cov is not None for p in parts):
            cov = np.concatenate([p.covariance for p in parts]).reshape(shape + (cls.dof, cls.dof))
        rate: Callable[[], FloatArray] | None = None
        if not deferred and all(p._rate_src is not None for p in parts):
            eager = [p._rate_src for p in parts if isinstance(p._rate_src, np.ndarray)]
            rate_all = np.concatenate(eager).reshape(shape + (cls.dof,))
            return cls.core.new(params, cov, all(p._known for p in parts), rate_all)
        if deferred:
            # deferred rates would keep every chunk's intermediates alive: keep only the times,
            # and recompute chunk by chunk if the rate is read (from the edges' current data)
            hops = plan

            def rate() -> FloatArray:
                out = []
                for start in range(0, flat.size, CHUNK):
                    v = evaluate_hops(cls, hops, flat[start : start + CHUNK], table)
                    r = v._rate
                    assert r is not None
                    out.append(r)
                return np.concatenate(out).reshape(shape + (cls.dof,))
        return cls.core.new(params, cov, all(p._known for p in parts), rate)

    @property
    def predicted(self) -> np.ndarray[Any, np.dtype[np.bool_]] | bool:
        """Where the value at the query time came from a prediction (beyond an estimate
        history) on some edge of the path; False when nowhere."""
        return self._predicted

    @property
    def value(self) -> Relationship:
        """The derived relationship ``R_frm_to`` at the query time ``t``."""
        return self._value

    @property
    def path(self) -> tuple[str, ...]:
        """The nodes visited, ``frm`` first and ``to`` last."""
        return (self.frm, *(h.end for h in self.hops))

    @property
    def edges(self) -> tuple[Any, ...]:
        return tuple(h.edge for h in self.hops)

    @property
    def gsvs(self) -> tuple[str, ...]:
        """Names of the basis GSVs each hop's edge came from."""
        return tuple(h.edge.gsv_name for h in self.hops)

    def __len__(self) -> int:
        return len(self.hops)

    def evaluate(
        self,
        t: Any = None,
        *,
        method: str = "first",
        samples: int = 100_000,
        seed: Any = None,
    ) -> Relationship:
        """The derived relationship along the same path at ``t`` (float or array of times).

        ``method`` chooses the covariance propagation: ``"first"`` (default, first order with
        dependencies), ``"fourth"`` (Barfoot's fourth-order SE(3) compounding, independent edges)
        or ``"monte_carlo"`` (``samples`` draws of the edges' joint distribution, ``seed``).

        An array of times of shape ``S`` gives a value of batch shape ``S`` (also on a path of
        constant edges); a scalar time gives ``()``. Arguments are checked first
        (:class:`~gsv.InvalidArgumentError`, :class:`~gsv.ArgumentTypeError`); a fourth-order
        covariance too far from positive semi-definite raises :class:`~gsv.CovarianceError`;
        a result that is not finite without unknown inputs to explain it raises
        :class:`~gsv.NonFiniteError`."""
        return self._eval(t, self.stamps if t is None else None, method, samples, seed)[0]

    def budget(self, t: Any = None) -> Any:
        """The uncertainty budget: each edge's and each dependency's share of the derived
        covariance at ``t`` (default: the query time). See :func:`gsv.graph.budget`."""
        from ._analysis import budget

        return budget(self, t)

    def latest_common_time(self) -> float | None:
        """The latest time at which every edge of the path has data (tf2's ``Time(0)``);
        None for a path of constant edges. Raises TimelineRangeError if the edges' coverages
        do not overlap."""
        return latest_common_time(self.hops)

    def __repr__(self) -> str:
        hops = ", ".join(repr(h) for h in self.hops) or "identity"
        u = "" if self.utility is None else f", utility={self.utility:.6g}"
        return f"Derivation({' → '.join(self.path)}: {hops}{u})"


Utility = Callable[[Derivation], float]

#: Batches of more times than this are evaluated in chunks of this many (cache-sized temporaries).
CHUNK = 8192

_frozen_ids = itertools.count(-1, -1)


class FrozenRun:
    """A run of constant, independent hops composed once; stands in for them in a plan."""

    __slots__ = ("_inv", "hops", "id", "value")

    def __init__(self, hops: tuple[Hop, ...], value: Relationship) -> None:
        self.hops = hops
        self.value = value
        self.id = next(_frozen_ids)
        self._inv: Relationship | None = None

    is_constant = True

    @property
    def gsv(self) -> Any:
        return self.hops[0].edge.gsv

    def sample(self, t: Any) -> tuple[Relationship, None]:
        return self.value, None

    def inverse_constant(self) -> Relationship:
        if self._inv is None:
            self._inv = self.value.inv()
        return self._inv

    def label(self) -> str:
        return "[" + ", ".join(repr(h) for h in self.hops) + "]"
Accept = Callable[[Derivation], bool]
