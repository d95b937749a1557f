"""The linearization of a derivation and its uncertainty budget.

:func:`linearize` gives a derivation's Jacobians ``J_i`` with respect to the stored perturbation
of every edge it uses (summed over repeated edges), exactly as first-order propagation does. A
budget splits the derived covariance into one term per edge (``J_i Σ_i J_iᵀ``) and one per
dependency (``J_i C_ij J_jᵀ + transpose``); the terms add up to the derived covariance. Budgets
and fusions print in the relationship type's units (``uncertainty_terms``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .._arrays import FloatArray
from ..graph import Edge, GraphView, Hop
from ..relations import Relationship
from ..timelines import as_times
from ._jacobians import factors_and_prefix, path_jacobians

__all__ = [
    "Budget",
    "BudgetTerm",
    "Linearizable",
    "Linearization",
    "compute_budget",
    "format_value",
    "linearize",
    "variances_in_units",
]


class Linearizable(Protocol):
    """What linearizing and budgeting read of a derivation."""

    gsv: GraphView
    hops: tuple[Hop, ...]
    t: Any

    @property
    def path(self) -> tuple[str, ...]: ...
    @property
    def value(self) -> Relationship: ...
    def evaluate(self, t: Any = None) -> Relationship: ...


@dataclass
class Linearization:
    """Jacobians of a derivation's value with respect to its edges' stored perturbations."""

    value: Relationship
    edges: list[Edge]
    jacobians: list[FloatArray]  # one (..., d, d) per entry of ``edges`` (summed when repeated)
    stored: list[Relationship]
    t: Any = None


def linearize(d: Linearizable, t: Any = None) -> Linearization:
    gsv = d.gsv
    cls = gsv.relation_type
    tt = d.t if t is None else as_times(t, "linearize")
    value = d.evaluate(tt)
    if not d.hops:
        return Linearization(value, [], [], [], tt)
    stored = [h.edge.value_at(tt) for h in d.hops]
    factors, prefix = factors_and_prefix(cls, d.hops, stored)
    jac = path_jacobians(cls, d.hops, stored, factors, prefix)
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
    rows: list[tuple[str, float, str]], totals: list[tuple[str, float, str]], signed: bool = False,
    shares: dict[str, float] | None = None,
) -> str:
    """The quantities of ``rows`` that are not numerically zero relative to ``totals`` (with
    their share of the quantity's variance, given ``shares``)."""
    out = []
    for (name, var, unit), (_, tot, _) in zip(rows, totals, strict=False):
        if abs(var) <= ZERO_RTOL * abs(tot) or var == 0.0:
            continue
        share = "" if shares is None or name not in shares else f" ({shares[name] * 100:.0f}%)"
        out.append(_fmt_std(name, var, unit, signed) + share)
    return ", ".join(out)


def format_value(cls: type[Relationship], params: FloatArray, cov: FloatArray) -> str:
    """σ of each quantity of a value, in the type's units, numerically zero ones left out."""
    rows = variances_in_units(cls, params, cov)
    biggest = max((abs(v) for _, v, _ in rows), default=0.0)
    shown = [r for r in rows if abs(r[1]) > ZERO_RTOL * biggest and r[1] != 0.0]
    return ", ".join(_fmt_std(*r) for r in shown) or "exactly known"


@dataclass
class BudgetTerm:
    """One contribution to a derived covariance: an edge's own uncertainty, or a dependency.

    ``quantities``: the variance it adds to each quantity the type reports (``(name,
    variance, unit)``: position and attitude for a Transform; negative for a dependency that
    removes some), averaged over a batch; ``shares``: each one's fraction of that quantity's
    total variance; ``fraction``: their mean (each quantity counting once, whatever its unit),
    the term's share of the derived uncertainty, by which terms are ranked."""

    kind: str  # "edge" or "dependency"
    edges: tuple[Edge, ...]
    covariance: FloatArray
    trace: float
    fraction: float
    quantities: list[tuple[str, float, str]] = field(default_factory=list)
    shares: dict[str, float] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return " & ".join(e.label() for e in self.edges)


@dataclass
class Budget:
    """The terms of a derived covariance, largest trace first; they add up to ``covariance``."""

    derivation: Linearizable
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
        lines = [f"uncertainty budget of {' → '.join(map(str, d.path))} "
                 f"(σ {format_value(cls, params, self.covariance)}):"]
        several = len(totals) > 1
        hidden = 0
        for term in self.terms:
            if abs(term.trace) <= ZERO_RTOL * abs(trace):
                hidden += 1
                continue
            text = _fmt_terms(term.quantities, totals, signed=term.kind != "edge",
                              shares=term.shares if several else None)
            if not text:
                hidden += 1
                continue
            lines.append(f"  {term.fraction * 100:7.1f}%  {term.kind:10s} {term.label}: {text}")
        if hidden:
            lines.append(f"  ({hidden} term{'s' if hidden > 1 else ''} numerically zero, "
                         "not shown)")
        return "\n".join(lines)


def compute_budget(d: Linearizable, t: Any = None) -> Budget:
    """Split ``d``'s derived covariance at ``t`` into per-edge and per-dependency terms, each
    measured in the quantities the type reports (a Transform's position of B's origin and its
    attitude, not the trace over ξ = (ρ, φ), whose ρ leaves out the lever arm and whose units
    mix metres and radians), largest share first."""
    lin = linearize(d, t)
    cls = d.gsv.relation_type
    cov = lin.value.covariance
    params = lin.value.params
    totals = variances_in_units(cls, params, cov)
    terms: list[BudgetTerm] = []
    own: dict[int, FloatArray] = {}
    for e, j, s in zip(lin.edges, lin.jacobians, lin.stored, strict=True):
        if s._cov is None:
            continue
        c = j @ s._cov @ np.swapaxes(j, -1, -2)
        own[e.id] = c
        terms.append(_term(cls, params, totals, "edge", (e,), c,
                           variances_in_units(cls, params, c)))
    for a in range(len(lin.edges)):
        for b in range(a + 1, len(lin.edges)):
            ea, eb = lin.edges[a], lin.edges[b]
            dep = d.gsv.dependency(ea, eb, lin.t)
            if dep is None:
                continue
            c = lin.jacobians[a] @ dep @ np.swapaxes(lin.jacobians[b], -1, -2)
            c = c + np.swapaxes(c, -1, -2)
            # a dependency term is indefinite; with its two edges' terms it is PSD, and the
            # variances read from a covariance are linear in it
            zero = np.zeros_like(c)
            ca, cb = own.get(ea.id, zero), own.get(eb.id, zero)
            both = variances_in_units(cls, params, ca + cb + c)
            va = variances_in_units(cls, params, ca)
            vb = variances_in_units(cls, params, cb)
            rows = [(q, x - y - z, u) for (q, x, u), (_, y, _), (_, z, _)
                    in zip(both, va, vb, strict=True)]
            terms.append(_term(cls, params, totals, "dependency", (ea, eb), c, rows))
    terms.sort(key=lambda x: -abs(x.fraction))
    return Budget(d, cov, terms, params)


def _term(
    cls: type[Relationship], params: FloatArray, totals: list[tuple[str, float, str]],
    kind: str, edges: tuple[Edge, ...], c: FloatArray, rows: list[tuple[str, float, str]],
) -> BudgetTerm:
    tr = float(np.mean(np.trace(c, axis1=-2, axis2=-1)))
    shares = {q: v / tot for (q, v, _), (_, tot, _) in zip(rows, totals, strict=False)
              if tot > 0.0}
    fraction = float(np.mean(list(shares.values()))) if shares else 0.0
    return BudgetTerm(kind, edges, c, tr, fraction, rows, shares)


