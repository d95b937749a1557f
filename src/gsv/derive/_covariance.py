"""The derived covariance: the path's dependencies, their joint check, ``Σ = J Σ_joint Jᵀ``, and
the other propagation methods (fourth order, Monte Carlo)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    CovarianceError,
    InvalidArgumentError,
    TimeRequiredError,
)
from ..graph import DependencyTable, Hop, joint_covariance
from ..relations import Relationship
from ._jacobians import batch_of
from ._methods import check_fourth_order, fourth_order_path, monte_carlo_path

__all__ = [
    "METHODS",
    "check_joint",
    "check_method",
    "correlated",
    "covariance",
    "data_versions",
    "other_method",
    "path_dependencies",
    "uniform_covariances",
]


def path_dependencies(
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


def data_versions(hops: tuple[Hop, ...]) -> tuple[int, ...]:
    """The data version of each time-varying hop's source."""
    return tuple(h.edge.source.version for h in hops  # type: ignore[union-attr]
                 if not h.edge.is_constant)


def _cross_pairs(
    hops: tuple[Hop, ...], pairs: list[tuple[int, int, FloatArray]]
) -> tuple[list[tuple[int, int, FloatArray]], list[int]]:
    """The dependencies of ``pairs`` between two different edges, and the indices of the hops
    they join (sorted): the only hops whose covariances :func:`check_joint` examines."""
    cross = [(i, j, c) for i, j, c in pairs if hops[i].edge.id != hops[j].edge.id]
    return cross, sorted({i for i, _, _ in cross} | {j for _, j, _ in cross})


def correlated(hops: tuple[Hop, ...], pairs: list[tuple[int, int, FloatArray]]) -> tuple[Hop, ...]:
    """The hops of ``hops`` that a dependency in ``pairs`` joins to another edge: the only ones
    whose covariances :func:`check_joint` examines."""
    return tuple(hops[k] for k in _cross_pairs(hops, pairs)[1])


def uniform_covariances(hops: tuple[Hop, ...]) -> bool:
    """True when every time-varying hop's source answers each time it covers with exactly one
    covariance (:meth:`~gsv.timelines._protocol.TimeSource._uniform_covariance`): then, with
    constant dependencies, the path's joint covariance is the same matrix at every time, and
    its check holds until the graph's version or one of the :func:`data_versions` (read before
    this call) changes."""
    return all(h.edge.source._uniform_covariance() is not None  # type: ignore[union-attr]
               for h in hops if not h.edge.is_constant)


#: How many times of a large batch the joint-covariance check examines.
_JOINT_CHECK_TIMES = 64


def check_joint(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    pair_deps: list[tuple[int, int, FloatArray]],
    times: Any = None,
) -> None:
    """The joint covariance of the path's edges with its dependencies must be PSD; otherwise
    name the dependency whose removal restores it. Of a large batch, evenly spaced times are
    examined, or the flat indices ``times``."""
    cross, keep = _cross_pairs(hops, pair_deps)
    if not cross:
        return
    # only the correlated edges: the others are independent blocks with covariances checked on
    # the way in (and their interpolations, convex combinations, stay PSD), so they cannot make
    # the joint covariance indefinite, and must not hide it by the scale of their eigenvalues
    at = {k: n for n, k in enumerate(keep)}
    hops = tuple(hops[k] for k in keep)
    stored = [stored[k] for k in keep]
    cross = [(at[i], at[j], c) for i, j, c in cross]
    batch = np.broadcast_shapes(*(s.shape for s in stored), *(c.shape[:-2] for *_, c in cross))
    n_t = int(np.prod(batch))
    if n_t > _JOINT_CHECK_TIMES or (times is not None and batch):
        # spot-check a bounded number of evenly spaced times of a large batch (or those given)
        pick = (np.unique(np.linspace(0, n_t - 1, _JOINT_CHECK_TIMES).astype(np.int64))
                if times is None else np.asarray(times, dtype=np.int64))
        stored = [s.broadcast_to(batch).__getitem__(np.unravel_index(pick, batch))
                  if s.shape else s for s in stored]
        cross = [(i, j, np.broadcast_to(c, batch + c.shape[-2:])[np.unravel_index(pick, batch)]
                  if c.ndim > 2 else c) for i, j, c in cross]

    def smallest(deps: list[tuple[int, int, FloatArray]], fast: bool = False) -> float:
        """Smallest eigenvalue relative to the largest (>= -1e-9: PSD). With ``fast``, a
        Cholesky factorization with a 1e-9 relative jitter answers "PSD" cheaply when it can.
        (A repeated edge enters as an independent copy: that does not change PSD-ness.)"""
        joint = joint_covariance(cls.dof, [s.covariance for s in stored], deps)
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
    if len(cross) == 1:
        advice = ("With one dependency on the path, it is the pair's own joint covariance that "
                  "is not PSD at the query time: a time-varying dependency is checked when set "
                  "only at its sample times, against the edges' covariances there")
    else:
        advice = ("Dependencies set one at a time are only checked pair by pair; set a "
                  "correlated group with set_dependencies to check it as a whole")
    raise CovarianceError(
        "the joint covariance of this derivation's edges with their dependencies is not "
        f"positive semi-definite (dependencies on the path: {involved}){named}. {advice}."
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


def negative_variances(cov: FloatArray | None) -> Any:
    """Flat batch indices of a batched covariance with a variance below zero (beyond round-off:
    1e-9 of its largest); None when there are none. The symptom, at any time of a batch, of a
    joint covariance that is not PSD there (the joint check examines only some times)."""
    if cov is None or cov.ndim < 3:
        return None
    d = np.diagonal(cov, axis1=-2, axis2=-1)
    bad = np.any(d < -1e-9 * np.max(np.abs(d), axis=-1, keepdims=True), axis=-1)
    if not bad.any():
        return None
    return np.flatnonzero(bad.reshape(-1))[:_JOINT_CHECK_TIMES]


def covariance(
    cls: type[Relationship],
    jac: list[FloatArray],
    stored: list[Relationship],
    pair_deps: list[tuple[int, int, FloatArray]],
    result: FloatArray,
) -> FloatArray:
    """Σ = J Σ_joint Jᵀ, with the cross blocks of the dependencies."""
    d = cls.dof
    cov = np.zeros(batch_of(cls, result) + (d, d))
    # the same additions in the same order as ``cov = cov + term``; in place where the term
    # already has the sum's shape (no new array per term)
    for i, s in enumerate(stored):
        if s._cov is not None:
            ji = jac[i]
            term = ji @ s._cov @ ji.swapaxes(-1, -2)
            if term.shape == cov.shape:
                cov += term
            else:
                cov = cov + term
    for i, j, c in pair_deps:
        term = jac[i] @ c @ jac[j].swapaxes(-1, -2)
        cov = cov + term + term.swapaxes(-1, -2)
    out: FloatArray = 0.5 * (cov + cov.swapaxes(-1, -2))
    return out


def other_method(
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


