"""Using uncertainty: budgets, fusion of derivations, and loop consistency.

All three work on the *linearization* of derivations: each derivation's Jacobians ``J_i`` with
respect to the stored perturbation of every edge it uses, and the joint covariance of those edges
(their covariances and the GSV's dependencies), exactly as first-order propagation does.

- :func:`budget`: the derived covariance split into one term per edge (``J_i Σ_i J_iᵀ``) and one
  per dependency (``J_i C_ij J_jᵀ + transpose``); the terms add up to the derived covariance.
- :func:`fuse`: the best linear unbiased combination of several derivations of the same
  relationship, with the correlation their shared edges and dependencies introduce.
- :func:`compare` and :func:`consistency_report`: residuals of cycles (or of two derivations of
  one relationship) with their Mahalanobis distance under the propagated covariance, and a ranking
  of the edges most likely at fault.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2

from .._arrays import FloatArray
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..relations import Relationship
from ..timelines import as_times
from ._derivation import Derivation, _path_jacobians
from ._edge import Edge, Hop

if TYPE_CHECKING:
    from ._gsv import GSV



@dataclass
class Linearization:
    """Jacobians of a derivation's value with respect to its edges' stored perturbations."""

    value: Relationship
    edges: list[Edge]
    jacobians: list[FloatArray]  # one (..., d, d) per entry of ``edges`` (summed when repeated)
    stored: list[Relationship]
    t: Any = None


def linearize(d: Derivation, t: Any = None) -> Linearization:
    gsv = d.gsv
    cls = gsv.relation_type
    tt = d.t if t is None else as_times(t, "linearize")
    value = d.evaluate(tt)
    if not d.hops:
        return Linearization(value, [], [], [], tt)
    stored = [h.edge.value_at(tt) for h in d.hops]
    factors = [
        s._params if h.forward else cls.core.inverse_params(s._params)
        for h, s in zip(d.hops, stored, strict=True)
    ]
    prefix = [factors[0]]
    for f in factors[1:]:
        prefix.append(cls.core.compose_params(prefix[-1], f))
    jac = _path_jacobians(cls, d.hops, stored, factors, prefix)
    edges: list[Edge] = []
    jacs: list[FloatArray] = []
    st: list[Relationship] = []
    for h, j, s in zip(d.hops, jac, stored, strict=True):
        if h.edge in edges:
            k = edges.index(h.edge)
            jacs[k] = jacs[k] + j
        else:
            edges.append(h.edge)
            jacs.append(j)
            st.append(s)
    return Linearization(value, edges, jacs, st, tt)


def _joint(gsv: GSV, edges: list[Edge], stored: list[Relationship], t: Any) -> FloatArray:
    d = gsv.relation_type.dof
    n = len(edges)
    batch = np.broadcast_shapes(*(s.shape for s in stored)) if stored else ()
    joint = np.zeros(batch + (n * d, n * d))
    for i, s in enumerate(stored):
        joint[..., i * d : (i + 1) * d, i * d : (i + 1) * d] = s.covariance
    for i in range(n):
        for j in range(i + 1, n):
            c = gsv.dependency(edges[i], edges[j], t)
            if c is not None:
                joint[..., i * d : (i + 1) * d, j * d : (j + 1) * d] = c
                joint[..., j * d : (j + 1) * d, i * d : (i + 1) * d] = np.swapaxes(c, -1, -2)
    return joint


# ---------------------------------------------------------------------- printing in units

#: A printed quantity whose variance is below this fraction of the total's is numerically zero.
ZERO_RTOL = 1e-12

#: How many times of a batch a printout reads (evenly spaced); their variances are averaged.
_PRINT_TIMES = 64

Terms = list[tuple[str, float, str]]


def variances_in_units(
    cls: type[Relationship], params: FloatArray, cov: FloatArray
) -> list[tuple[str, float, str]]:
    """``(quantity, variance, unit)`` of a value (or a covariance contribution) through the
    type's :meth:`~gsv.RelationshipCore.uncertainty_terms`, averaged over a batch (at most
    ``_PRINT_TIMES`` evenly spaced times). Only PSD covariances go in (the variances of a
    type's quantities are read linearly from its covariance, then square-rooted)."""
    nd = len(cls.param_shape)
    batch = params.shape[: params.ndim - nd]
    cbatch = cov.shape[:-2]
    shape = tuple(np.broadcast_shapes(batch, cbatch))
    p = np.broadcast_to(params, shape + cls.param_shape).reshape((-1,) + cls.param_shape)
    c = np.broadcast_to(cov, shape + cov.shape[-2:]).reshape((-1,) + cov.shape[-2:])
    n = p.shape[0]
    if n == 0:
        return []
    pick = np.unique(np.linspace(0, n - 1, min(n, _PRINT_TIMES)).astype(np.int64))
    names: list[tuple[str, str]] | None = None
    total: list[float] = []
    for k in pick:
        if not np.all(np.isfinite(c[k])):
            continue
        terms = cls.core.uncertainty_terms(np.asarray(p[k]), np.asarray(c[k]))
        if names is None:
            names = [(q, u) for q, _, u in terms]
            total = [0.0] * len(terms)
        if len(terms) != len(total):
            continue
        for i, (_, std, _) in enumerate(terms):
            total[i] += float(std) ** 2
    if names is None:
        return []
    m = float(len(pick))
    return [(q, v / m, u) for (q, u), v in zip(names, total, strict=True)]


def _fmt_std(name: str, var: float, unit: str, signed: bool = False) -> str:
    sign = ("+" if var >= 0 else "-") if signed else ""
    return f"{name} {sign}{np.sqrt(abs(var)):.4g}{' ' + unit if unit else ''}"


def _fmt_terms(
    rows: list[tuple[str, float, str]], totals: list[tuple[str, float, str]], signed: bool = False
) -> str:
    """The quantities of ``rows`` that are not numerically zero relative to ``totals``."""
    out = []
    for (name, var, unit), (_, tot, _) in zip(rows, totals, strict=False):
        if abs(var) <= ZERO_RTOL * abs(tot) or var == 0.0:
            continue
        out.append(_fmt_std(name, var, unit, signed))
    return ", ".join(out)


def _fmt_value(cls: type[Relationship], params: FloatArray, cov: FloatArray) -> str:
    """σ of each quantity of a value, in the type's units, numerically zero ones left out."""
    rows = variances_in_units(cls, params, cov)
    biggest = max((abs(v) for _, v, _ in rows), default=0.0)
    shown = [r for r in rows if abs(r[1]) > ZERO_RTOL * biggest and r[1] != 0.0]
    return ", ".join(_fmt_std(*r) for r in shown) or "exactly known"


# ---------------------------------------------------------------------- budget


@dataclass
class BudgetTerm:
    """One contribution to a derived covariance: an edge's own uncertainty, or a dependency."""

    kind: str  # "edge" or "dependency"
    edges: tuple[Edge, ...]
    covariance: FloatArray
    trace: float
    fraction: float

    @property
    def label(self) -> str:
        return " & ".join(e.label() for e in self.edges)


@dataclass
class Budget:
    """The terms of a derived covariance, largest trace first; they add up to ``covariance``."""

    derivation: Derivation
    covariance: FloatArray
    terms: list[BudgetTerm] = field(default_factory=list)
    #: parameters of the derived value at the budget's time (for printing in its units)
    value_params: FloatArray | None = None

    def __str__(self) -> str:
        """Each term in the derived value's units (the type's ``uncertainty_terms``): an edge's
        standard deviation; a dependency's ``±√|variance it adds or removes|``. Terms and
        quantities that are numerically zero relative to the total are not printed."""
        d = self.derivation
        cls = d.gsv.relation_type
        params = self.value_params if self.value_params is not None else d.value.params
        totals = variances_in_units(cls, params, self.covariance)
        trace = float(np.mean(np.trace(self.covariance, axis1=-2, axis2=-1)))
        lines = [f"uncertainty budget of {' → '.join(d.path)} "
                 f"(σ {_fmt_value(cls, params, self.covariance)}):"]
        own = {t.edges[0]: t.covariance for t in self.terms if t.kind == "edge"}
        hidden = 0
        for term in self.terms:
            if abs(term.trace) <= ZERO_RTOL * abs(trace):
                hidden += 1
                continue
            if term.kind == "edge":
                rows = variances_in_units(cls, params, term.covariance)
                text = _fmt_terms(rows, totals)
            else:
                # a dependency term is indefinite; with its two edges' terms it is PSD, and the
                # variances read from a covariance are linear in it
                zero = np.zeros_like(term.covariance)
                a = own.get(term.edges[0], zero)
                b = own.get(term.edges[1], zero)
                both = variances_in_units(cls, params, a + b + term.covariance)
                va = variances_in_units(cls, params, a)
                vb = variances_in_units(cls, params, b)
                rows = [(q, x - y - z, u) for (q, x, u), (_, y, _), (_, z, _)
                        in zip(both, va, vb, strict=True)]
                text = _fmt_terms(rows, totals, signed=True)
            if not text:
                hidden += 1
                continue
            lines.append(f"  {term.fraction * 100:7.1f}%  {term.kind:10s} {term.label}: {text}")
        if hidden:
            lines.append(f"  ({hidden} term{'s' if hidden > 1 else ''} numerically zero, "
                         "not shown)")
        return "\n".join(lines)


def budget(d: Derivation, t: Any = None) -> Budget:
    """Split ``d``'s derived covariance at ``t`` into per-edge and per-dependency terms."""
    _check_derivation(d, "budget")
    lin = linearize(d, t)
    cov = lin.value.covariance
    total = float(np.mean(np.trace(cov, axis1=-2, axis2=-1)))
    terms: list[BudgetTerm] = []
    for e, j, s in zip(lin.edges, lin.jacobians, lin.stored, strict=True):
        if s._cov is None:
            continue
        c = j @ s._cov @ np.swapaxes(j, -1, -2)
        terms.append(_term("edge", (e,), c, total))
    for a in range(len(lin.edges)):
        for b in range(a + 1, len(lin.edges)):
            dep = d.gsv.dependency(lin.edges[a], lin.edges[b], lin.t)
            if dep is None:
                continue
            c = lin.jacobians[a] @ dep @ np.swapaxes(lin.jacobians[b], -1, -2)
            terms.append(_term("dependency", (lin.edges[a], lin.edges[b]),
                               c + np.swapaxes(c, -1, -2), total))
    terms.sort(key=lambda x: -abs(x.trace))
    return Budget(d, cov, terms, lin.value.params)


def _term(kind: str, edges: tuple[Edge, ...], c: FloatArray, total: float) -> BudgetTerm:
    tr = float(np.mean(np.trace(c, axis1=-2, axis2=-1)))
    return BudgetTerm(kind, edges, c, tr, tr / total if total else 0.0)


# ---------------------------------------------------------------------- fusion


#: A residual of fused derivations beyond this (times the values' scale, at least 1) where their
#: covariance is zero is a disagreement of exactly known estimates: chi² = inf.
FUSE_EXACT_ATOL = 1e-12


@dataclass
class Fusion:
    """The fused estimate of one relationship from several derivations.

    ``chi2`` (per time) says how well they agree: chi²-distributed with ``dof`` degrees of
    freedom when they are consistent; ``inf`` when derivations that are exactly known (in some
    direction) disagree there, so that ``p_value`` is 0 and :meth:`consistent` False. The fused
    value is then the most certain derivation's, moved by the uncertain ones only."""

    value: Relationship
    derivations: list[Derivation]
    weights: list[FloatArray]  # (..., d, d) gain applied to each derivation's residual
    chi2: FloatArray  # consistency of the derivations with one another
    dof: int

    @property
    def p_value(self) -> FloatArray:
        out: FloatArray = chi2.sf(self.chi2, max(self.dof, 1))
        return out

    def consistent(self, alpha: float = 0.01) -> NDArray[np.bool_]:
        """Where the derivations agree at significance ``alpha`` (p-value >= alpha); False
        where exactly known derivations disagree."""
        alpha = check_alpha(alpha)
        out: NDArray[np.bool_] = np.asarray(self.p_value >= alpha)
        return out

    def __str__(self) -> str:
        """The fused value's σ in its type's units and how well the derivations agree."""
        v = self.value
        first = self.derivations[0]
        cls = type(v)
        chi = np.ravel(self.chi2)
        pv = np.ravel(self.p_value)
        where = "" if chi.size <= 1 else f" (first of {chi.size} times)"
        agree = (f"χ² = {float(chi[0]):.4g} (dof {self.dof}, p = {float(pv[0]):.3g}){where}"
                 if chi.size else "no times")
        return (f"fusion of {len(self.derivations)} derivations of {first.frm} → {first.to}: "
                f"σ {_fmt_value(cls, v.params, v.covariance)}; {agree}")


def fuse(derivations: list[Derivation], t: Any = None) -> Fusion:
    """Best linear unbiased estimate from derivations of the same relationship, weighting each by
    its information and accounting for the correlation of shared edges and dependencies.

    Works in the tangent space at the most certain derivation's value (first order); the result
    carries the fused covariance ``(Hᵀ S⁻¹ H)⁻¹``.
    """
    given: Any = derivations
    if not isinstance(given, (list, tuple)):
        raise ArgumentTypeError(
            "fuse takes a list of Derivations (e.g. g.derivations(frm, to, n=4)); got "
            f"{type(given).__name__}"
        )
    if len(derivations) < 1:
        raise InvalidArgumentError(
            "fuse needs at least one derivation (a list of Derivations of one relationship); "
            "got an empty list"
        )
    for d in derivations:
        _check_derivation(d, "fuse")
    first = derivations[0]
    for d in derivations[1:]:
        if d.gsv is not first.gsv:
            raise InvalidArgumentError(
                "fuse combines derivations of one relationship from one GSV; got derivations "
                f"from {first.gsv.name!r} ({first.gsv.relation_type.__name__}) and "
                f"{d.gsv.name!r} ({d.gsv.relation_type.__name__})"
            )
        if (d.frm, d.to) != (first.frm, first.to):
            raise InvalidArgumentError(
                "fuse combines derivations of one relationship from one GSV; got "
                f"{first.frm!r}→{first.to!r} and {d.frm!r}→{d.to!r}"
            )
    if t is not None:
        t = as_times(t, "fuse")
    gsv = first.gsv
    cls = gsv.relation_type
    dof = cls.dof
    lins = [linearize(d, t) for d in derivations]
    traces = [float(np.mean(np.trace(x.value.covariance, axis1=-2, axis2=-1))) for x in lins]
    ref = lins[int(np.argmin(traces))].value
    edges: list[Edge] = []
    stored: list[Relationship] = []
    for x in lins:
        for e, s in zip(x.edges, x.stored, strict=True):
            if e not in edges:
                edges.append(e)
                stored.append(s)
    m = len(lins)
    batch = ref.shape
    big_j = np.zeros(batch + (m * dof, len(edges) * dof))
    z = np.zeros(batch + (m * dof,))
    for k, x in enumerate(lins):
        for e, j in zip(x.edges, x.jacobians, strict=True):
            c = edges.index(e)
            big_j[..., k * dof : (k + 1) * dof, c * dof : (c + 1) * dof] = j
        z[..., k * dof : (k + 1) * dof] = cls.core.difference(ref._params, x.value._params)
    joint = _joint(gsv, edges, stored, lins[0].t)
    s_mat = big_j @ joint @ np.swapaxes(big_j, -1, -2)
    s_inv = np.linalg.pinv(s_mat, hermitian=True)
    h = np.tile(np.eye(dof), (m, 1))
    info = h.T @ s_inv @ h
    p = np.linalg.pinv(info, hermitian=True)
    gain = p @ h.T @ s_inv  # (..., d, m·d)
    delta = (gain @ z[..., None])[..., 0]
    fused_params = cls.core.perturb(ref._params, delta)
    p_sym: FloatArray = np.asarray(0.5 * (p + np.swapaxes(p, -1, -2)), dtype=np.float64)
    fused = cls.core.new(np.array(fused_params), p_sym, True)
    resid = z - (h @ delta[..., None])[..., 0]
    chi = np.einsum("...i,...ij,...j->...", resid, s_inv, resid)
    # Disagreement where the derivations are exactly known (outside the range of S) has no
    # finite Mahalanobis distance: chi² = inf, p = 0. (Without this, pinv would give 0.)
    outside = resid - (s_mat @ (s_inv @ resid[..., None]))[..., 0]
    scale = max(1.0, float(np.max(np.abs(ref._params)))) if ref._params.size else 1.0
    exact_miss = np.linalg.norm(outside, axis=-1) > FUSE_EXACT_ATOL * scale
    chi = np.where(exact_miss, np.inf, chi)
    weights = [gain[..., :, k * dof : (k + 1) * dof] for k in range(m)]
    return Fusion(fused, list(derivations), weights, chi, (m - 1) * dof)


# ---------------------------------------------------------------------- consistency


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
            sigma = f", residual σ {_fmt_value(cls, ident, self.covariance)}"
        return (f"d² = {float(m2[0]):.3g} (dof {self.dof}, p = {float(pv[0]):.3g}{sigma}) "
                f"over {loop}")


def loop_residual(gsv: GSV, start: str, hops: tuple[Hop, ...], t: Any = None) -> Residual:
    """Residual of a closed walk ``start`` → ... → ``start`` (identity expected)."""
    d = Derivation(gsv, start, start, hops, None if t is None else as_times(t, "loop"))
    v = d.value
    cls = gsv.relation_type
    r = cls.core.difference(np.broadcast_to(cls.core.identity_params(), v._params.shape), v._params)
    cov = v.covariance
    cinv = np.linalg.pinv(cov, hermitian=True)
    rank = int(np.max(np.linalg.matrix_rank(cov, hermitian=True))) if np.any(cov) else 0
    m2 = np.einsum("...i,...ij,...j->...", r, cinv, r)
    pv = chi2.sf(m2, max(rank, 1)) if rank else np.where(np.abs(m2) > 0, 0.0, 1.0)
    if rank == 0:
        exact = np.all(np.abs(r) < 1e-9, axis=-1)
        m2 = np.where(exact, 0.0, np.inf)
        pv = np.where(exact, 1.0, 0.0)
    return Residual(hops, r, cov, np.asarray(m2), rank, np.asarray(pv), cls)


def compare(d1: Derivation, d2: Derivation, t: Any = None) -> Residual:
    """Residual between two derivations of one relationship: the loop ``d1`` then ``d2``
    backwards. Shared edges cancel exactly, so only their independent parts count."""
    _check_derivation(d1, "compare")
    _check_derivation(d2, "compare")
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


def fundamental_cycles(gsv: GSV, exclude: frozenset[int] = frozenset()) -> list[
    tuple[str, tuple[Hop, ...]]
]:
    """A cycle basis: a breadth-first spanning forest, and one cycle per edge outside it."""
    adj = gsv._adjacency()
    if isinstance(adj, dict):
        # one consistent copy (dict.copy is atomic; the per-node tuples are never mutated), so
        # a topology change in another thread cannot change it under the walk
        adj = adj.copy()
    parent: dict[str, tuple[str, Hop] | None] = {}
    depth: dict[str, int] = {}
    tree_edges: set[int] = set()
    for root in adj:
        if root in parent:
            continue
        parent[root] = None
        depth[root] = 0
        queue = deque([root])
        while queue:
            u = queue.popleft()
            for e, v, fwd in adj[u]:
                if e.id in exclude or v in parent:
                    continue
                parent[v] = (u, Hop(e, fwd))
                depth[v] = depth[u] + 1
                tree_edges.add(e.id)
                queue.append(v)
    cycles = []
    seen: set[int] = set()
    for u in adj:
        for e, v, fwd in adj[u]:
            if e.id in exclude or e.id in tree_edges or e.id in seen:
                continue
            seen.add(e.id)
            # walk u → ... → v in the tree, then the edge back v → u
            up_u: list[Hop] = []  # hops from u up to the common ancestor
            down_v: list[Hop] = []  # hops from the ancestor down to v
            a, b = u, v
            while depth[a] > depth[b]:
                pa = parent[a]
                assert pa is not None
                up_u.append(Hop(pa[1].edge, not pa[1].forward))
                a = pa[0]
            while depth[b] > depth[a]:
                pb = parent[b]
                assert pb is not None
                down_v.append(pb[1])
                b = pb[0]
            while a != b:
                pa, pb = parent[a], parent[b]
                assert pa is not None and pb is not None
                up_u.append(Hop(pa[1].edge, not pa[1].forward))
                down_v.append(pb[1])
                a, b = pa[0], pb[0]
            closing = Hop(e, not fwd)  # from v back to u
            cycles.append((u, (*up_u, *reversed(down_v), closing)))
    return cycles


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


def consistency_report(gsv: GSV, t: Any = None, alpha: float = 0.01) -> ConsistencyReport:
    """Check every independent cycle of the graph at ``t`` and rank suspect edges.

    A cycle is inconsistent when its residual's p-value (chi² of the squared Mahalanobis
    distance) is below ``alpha``. Suspects: for each edge on an inconsistent cycle, the graph is
    checked again without it; the score is how much of the total excess d² (above each cycle's
    degrees of freedom) disappears. The edge whose removal explains the most ranks first.
    """
    from ._gsv import GSV

    if not isinstance(gsv, GSV):
        raise ArgumentTypeError(
            f"consistency_report takes a GSV; got {type(gsv).__name__}"
        )
    alpha = check_alpha(alpha)
    cycles = [loop_residual(gsv, s, hops, t) for s, hops in fundamental_cycles(gsv)]
    report = ConsistencyReport(cycles, alpha, [])
    bad = report.inconsistent
    if not bad:
        return report
    base = _excess(cycles)
    candidates: list[Edge] = []
    for c in bad:
        for e in c.edges:
            if e not in candidates:
                candidates.append(e)
    scores = []
    for e in candidates:
        without = [loop_residual(gsv, s, hops, t)
                   for s, hops in fundamental_cycles(gsv, frozenset({e.id}))]
        scores.append((e, base - _excess(without)))
    scores.sort(key=lambda x: -x[1])
    report.suspects = scores
    return report


def check_alpha(alpha: Any) -> float:
    """A significance level: a real number strictly between 0 and 1."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.integer, np.floating)):
        raise ArgumentTypeError(
            f"alpha must be a number between 0 and 1 (a significance level, e.g. 0.01); got "
            f"{type(alpha).__name__} {alpha!r}"
        )
    if not 0.0 < float(alpha) < 1.0:
        raise InvalidArgumentError(
            f"alpha must be between 0 and 1, exclusive (a significance level, e.g. 0.01); got "
            f"{alpha!r}"
        )
    return float(alpha)


def _check_derivation(d: Any, what: str) -> None:
    if not isinstance(d, Derivation):
        raise ArgumentTypeError(
            f"{what} takes Derivations (from g.derivation or g.derivations); got "
            f"{type(d).__name__}"
        )


def _excess(cycles: list[Residual]) -> float:
    total = 0.0
    for c in cycles:
        m2 = float(np.mean(np.minimum(c.mahalanobis2, 1e12)))
        total += max(0.0, m2 - c.dof)
    return total
