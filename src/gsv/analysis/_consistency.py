"""Loop consistency: residuals of cycles (or of two derivations of one relationship) with their
Mahalanobis distance under the propagated covariance, and a ranking of the edges most likely at
fault. Cycles come from the graph's spanning forest (:class:`gsv.graph.SpanningForest`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import chdtrc

from .._arrays import FloatArray
from ..derive import Derivation, DerivationQueries, check_derivation, format_value
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..graph import Edge, Graph, GraphView, Hop, SpanningForest
from ..relations import Relationship, RelationshipCore
from ..relations._checks import scaled_pinv, scaled_rank
from ..timelines import as_times
from ._alpha import check_alpha

__all__ = [
    "ConsistencyReport",
    "Residual",
    "compare",
    "consistency_report",
    "fundamental_cycles",
    "loop_residual",
]


@dataclass
class Residual:
    """How far a closed loop (or two derivations of one relationship) is from agreeing."""

    hops: tuple[Hop, ...]
    residual: FloatArray  # tangent vector (..., d); zero for perfect agreement
    covariance: FloatArray  # its propagated covariance (..., d, d)
    mahalanobis2: FloatArray  # squared Mahalanobis distance
    dof: int
    p_value: FloatArray
    relation_type: type[Relationship] | None = None

    @property
    def edges(self) -> tuple[Edge, ...]:
        out: list[Edge] = []
        for h in self.hops:
            if h.edge not in out:
                out.append(h.edge)
        return tuple(out)

    def consistent(self, alpha: float = 0.01) -> NDArray[np.bool_]:
        """Where the p-value is at least ``alpha`` (a significance level, 0 < alpha < 1)."""
        alpha = check_alpha(alpha)
        out: NDArray[np.bool_] = np.asarray(self.p_value >= alpha)
        return out

    def __str__(self) -> str:
        m2 = np.ravel(self.mahalanobis2)
        pv = np.ravel(self.p_value)
        loop = ", ".join(repr(h) for h in self.hops)
        if not m2.size:
            return f"no times, over {loop}"
        sigma = ""
        cls = self.relation_type
        if cls is not None:
            ident = np.broadcast_to(cls.core.identity_params(), self.covariance.shape[:-2]
                                    + cls.param_shape)
            sigma = f", residual σ {format_value(cls, ident, self.covariance)}"
        return (f"d² = {float(m2[0]):.3g} (dof {self.dof}, p = {float(pv[0]):.3g}{sigma}) "
                f"over {loop}")


def chi2_sf(x: Any, dof: int) -> Any:
    """``scipy.stats.chi2.sf(x, dof)`` for ``dof >= 1``, value for value (1 below the support,
    nan for nan), from the function it evaluates, ``scipy.special.chdtrc``: scipy.stats costs
    more than a second to import, scipy.special is loaded already (scipy.spatial uses it)."""
    return chdtrc(dof, np.maximum(x, 0.0))


#: A residual beyond this (times the values' scale, at least 1) outside the range of its
#: covariance is a disagreement of exactly known directions.
EXACT_ATOL = 1e-12


def unexplained(cls: type[Relationship], r: FloatArray, cov: FloatArray, cov_pinv: FloatArray,
                params: FloatArray) -> Any:
    """Where residuals ``r`` lie outside the range of their covariance ``cov`` (``cov_pinv``
    its pseudo-inverse) beyond round-off at the values' scale (``params``): no uncertainty
    explains them, a certain disagreement. For a curved type (its own ``difference``: a pose)
    only when at least half of the residual lies there: the second order of the other errors
    leaks a little outside their first-order range."""
    outside = r - (cov @ (cov_pinv @ r[..., None]))[..., 0]
    scale = max(1.0, float(np.max(np.abs(params)))) if params.size else 1.0
    tol: Any = EXACT_ATOL * scale
    if type(cls.core).difference is not RelationshipCore.difference:
        tol = np.maximum(tol, 0.5 * np.linalg.norm(r, axis=-1))
    return np.linalg.norm(outside, axis=-1) > tol


def check_paths_agree(cls: type[Relationship], what: str) -> None:
    """Refuse ``what`` (fusion, a loop check) for a type whose paths are different routes,
    not estimates of one relationship (``core.paths_agree`` False: Link, Traversability)."""
    if not cls.core.paths_agree:
        raise InvalidArgumentError(
            f"{what}: {cls.__name__} relationships are route qualities: each derivation is a "
            f"different route with its own value ({cls.core.default_utility_doc} chooses "
            "among them), not an estimate of one relationship, so derivations are not fused "
            "and loops need not close; choose with g.relationship(...) or rank with "
            "g.derivations(..., n=...) instead"
        )


def loop_residual(gsv: GraphView, start: str, hops: tuple[Hop, ...], t: Any = None) -> Residual:
    """Residual of a closed walk ``start`` → ... → ``start`` (identity expected)."""
    check_paths_agree(gsv.relation_type, "a loop's residual")
    d = Derivation(gsv, start, start, hops, None if t is None else as_times(t, "loop"))
    v = d.value
    cls = gsv.relation_type
    r = cls.core.difference(np.broadcast_to(cls.core.identity_params(), v._params.shape), v._params)
    cov = v.covariance
    # on the unit-diagonal scaling: default tolerances dropped directions of a pose's (ρ, φ)
    # covariance far from its frame's origin (dof 4 of 6, d² 8.9 for 9.8)
    cinv = scaled_pinv(cov)
    rank = int(np.max(scaled_rank(cov))) if np.any(cov) else 0
    m2 = np.einsum("...i,...ij,...j->...", r, cinv, r)
    # a residual no uncertainty explains (outside the range of the covariance: edges exactly
    # known in some direction, disagreeing there) is a certain disagreement, d² = inf (the
    # pseudo-inverse dropped it: 0.5° of exactly known attitudes scored d² 0.25); for a pose,
    # only when at least half of the residual lies there, as in fusion (the second order of
    # the other errors leaks a little outside)
    m2 = np.where(unexplained(cls, r, cov, cinv, v._params), np.inf, m2)
    pv = chi2_sf(m2, max(rank, 1)) if rank else np.where(np.abs(m2) > 0, 0.0, 1.0)
    if rank == 0:
        exact = np.all(np.abs(r) < 1e-9, axis=-1)
        m2 = np.where(exact, 0.0, np.inf)
        pv = np.where(exact, 1.0, 0.0)
    return Residual(hops, r, cov, np.asarray(m2), rank, np.asarray(pv), cls)


def compare(d1: Derivation, d2: Derivation, t: Any = None) -> Residual:
    """Residual between two derivations of one relationship: the loop ``d1`` then ``d2``
    backwards. Shared edges cancel exactly, so only their independent parts count."""
    check_derivation(d1, "compare")
    check_derivation(d2, "compare")
    if d1.gsv is not d2.gsv:
        raise InvalidArgumentError(
            f"compare needs two derivations from one GSV; got {d1.gsv.name!r} and "
            f"{d2.gsv.name!r}"
        )
    if (d1.frm, d1.to) != (d2.frm, d2.to):
        raise InvalidArgumentError(
            f"compare needs derivations of one relationship; got {d1.frm!r}→{d1.to!r} and "
            f"{d2.frm!r}→{d2.to!r}"
        )
    back = tuple(Hop(h.edge, not h.forward) for h in reversed(d2.hops))
    tt = d1.t if t is None else t
    return loop_residual(d1.gsv, d1.frm, d1.hops + back, tt)


def fundamental_cycles(gsv: GraphView, exclude: frozenset[int] = frozenset()) -> list[
    tuple[str, tuple[Hop, ...]]
]:
    """A cycle basis: a breadth-first spanning forest of the graph (leaving out the edges in
    ``exclude``), and one cycle per edge outside it."""
    adj = gsv._adjacency()
    if isinstance(adj, dict):
        # one consistent copy (dict.copy is atomic; the per-node tuples are never mutated), so
        # a topology change in another thread cannot change it under the walk
        adj = adj.copy()
    return SpanningForest.build(adj, exclude).fundamental_cycles(adj, exclude)


@dataclass
class ConsistencyReport:
    """Cycle residuals of a GSV at a time, the inconsistent ones, and the suspected edges."""

    cycles: list[Residual]
    alpha: float
    suspects: list[tuple[Edge, float]]  # edge, inconsistency explained by removing it

    @property
    def inconsistent(self) -> list[Residual]:
        return [c for c in self.cycles if not bool(np.all(c.consistent(self.alpha)))]

    def __str__(self) -> str:
        lines = [f"{len(self.cycles)} independent cycles, {len(self.inconsistent)} inconsistent "
                 f"at alpha = {self.alpha:g}"]
        for c in self.inconsistent:
            lines.append(f"  inconsistent: {c}")
        if self.suspects:
            lines.append("  edges most likely at fault (excess d² removed by dropping the edge):")
            for e, score in self.suspects[:5]:
                lines.append(f"    {score:10.3g}  {e.label()}")
        return "\n".join(lines)


def consistency_report(gsv: Graph, t: Any = None, alpha: float = 0.01) -> ConsistencyReport:
    """Check every independent cycle of the graph at ``t`` and rank suspect edges.

    A cycle is inconsistent when its residual's p-value (chi² of the squared Mahalanobis
    distance) is below ``alpha``. Suspects: for each edge on an inconsistent cycle, the graph is
    checked again without it; the score is how much of the total excess d² (above each cycle's
    degrees of freedom) disappears. The edge whose removal explains the most ranks first.
    """
    if not isinstance(gsv, Graph) or not isinstance(gsv, DerivationQueries):
        raise ArgumentTypeError(
            f"consistency_report takes a GSV; got {type(gsv).__name__}"
        )
    alpha = check_alpha(alpha)
    check_paths_agree(gsv.relation_type, "consistency_report")
    view: GraphView = gsv
    # each walk's residual once: the cycle bases without one suspect edge share most of their
    # cycles with the graph's own (a chord's removal drops its cycle alone), so a report over
    # hundreds of inconsistent loops does not evaluate every loop once per suspect
    seen: dict[tuple[Any, ...], Residual] = {}

    def residual(start: str, hops: tuple[Hop, ...]) -> Residual:
        key = (start, tuple((h.edge.id, h.forward) for h in hops))
        got = seen.get(key)
        if got is None:
            got = seen[key] = loop_residual(view, start, hops, t)
        return got

    cycles = [residual(s, hops) for s, hops in fundamental_cycles(view)]
    report = ConsistencyReport(cycles, alpha, [])
    bad = report.inconsistent
    if not bad:
        return report
    base = _excess(cycles)
    candidates: dict[int, Edge] = {}
    for c in bad:
        for e in c.edges:
            candidates.setdefault(e.id, e)
    scores = []
    for e in candidates.values():
        without = [residual(s, hops)
                   for s, hops in fundamental_cycles(view, frozenset({e.id}))]
        scores.append((e, base - _excess(without)))
    scores.sort(key=lambda x: -x[1])
    report.suspects = scores
    return report


def _excess(cycles: list[Residual]) -> float:
    total = 0.0
    for c in cycles:
        m2 = float(np.mean(np.minimum(c.mahalanobis2, 1e12)))
        total += max(0.0, m2 - c.dof)
    return total


