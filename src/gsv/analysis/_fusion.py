"""Fusion: the best linear unbiased combination of several derivations of one relationship, with
the correlation their shared edges and dependencies introduce."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._arrays import FloatArray
from ..derive import Derivation, check_derivation, format_value, linearize
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..graph import Edge, joint_covariance
from ..relations import Relationship
from ..relations._checks import scaled_pinv
from ..timelines import as_times
from ._alpha import check_alpha
from ._consistency import check_paths_agree, chi2_sf

__all__ = ["FUSE_EXACT_ATOL", "Fusion", "fuse"]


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
    #: derivations a GSV's ``fuse`` left out because they have no value at every query time
    #: (fuse at one time, or over the times they share, to include them)
    left_out: int = 0

    @property
    def p_value(self) -> FloatArray:
        out: FloatArray = chi2_sf(self.chi2, max(self.dof, 1))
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
        shown = repr(v) if v.shape == () else f"{cls.__name__} of batch shape {v.shape}"
        out = (f"fusion of {len(self.derivations)} derivations of {first.frm} → {first.to}: "
               f"{shown}; σ {format_value(cls, v.params, v.covariance)}; {agree}")
        if self.left_out:
            out += (f"; {self.left_out} derivation{'s' * (self.left_out != 1)} without a value "
                    "at every time left out (fuse at one time, or over the times they share)")
        return out


def fuse(derivations: list[Derivation], t: Any = None) -> Fusion:
    """Best linear unbiased estimate from derivations of the same relationship, weighting each by
    its information and accounting for the correlation of shared edges and dependencies.

    Works in the tangent space at the most certain derivation's value at each time (first order:
    a batch fuses each time as it would alone); the result
    carries the fused covariance ``(Hᵀ S⁻¹ H)⁻¹``.
    """
    _check_fusable(derivations)
    first = derivations[0]
    if t is not None:
        t = as_times(t, "fuse")
    gsv = first.gsv
    cls = gsv.relation_type
    dof = cls.dof
    lins = [linearize(d, t) for d in derivations]
    # linearized at each time at that time's most certain derivation (a batch fuses exactly as
    # each of its times alone would)
    traces = np.stack([np.trace(x.value.covariance, axis1=-2, axis2=-1) for x in lins])
    best = np.argmin(traces, axis=0)
    params = np.stack([x.value._params for x in lins])  # (m, *batch, *param shape)
    pick = best.reshape((1,) + best.shape + (1,) * (params.ndim - 1 - best.ndim))
    ref_params = np.take_along_axis(params, pick, axis=0)[0]
    edges: list[Edge] = []
    stored: list[Relationship] = []
    for x in lins:
        for e, s in zip(x.edges, x.stored, strict=True):
            if e not in edges:
                edges.append(e)
                stored.append(s)
    m = len(lins)
    batch = lins[0].value.shape
    big_j = np.zeros(batch + (m * dof, len(edges) * dof))
    z = np.zeros(batch + (m * dof,))
    for k, x in enumerate(lins):
        for e, j in zip(x.edges, x.jacobians, strict=True):
            c = edges.index(e)
            big_j[..., k * dof : (k + 1) * dof, c * dof : (c + 1) * dof] = j
        z[..., k * dof : (k + 1) * dof] = cls.core.difference(ref_params, x.value._params)
    cross: list[tuple[int, int, FloatArray]] = []
    for a in range(len(edges)):
        for b in range(a + 1, len(edges)):
            dep = gsv.dependency(edges[a], edges[b], lins[0].t)
            if dep is not None:
                cross.append((a, b, dep))
    joint = joint_covariance(dof, [s.covariance for s in stored], cross)
    s_mat = big_j @ joint @ np.swapaxes(big_j, -1, -2)
    # (pseudo-)inverses on the unit-diagonal scaling: a pose's (ρ, φ) covariances far from
    # its frame's origin have condition numbers near 1e14, and default tolerances lost whole
    # directions (two 25 m / 20 m lander fixes 1 737 km from the Moon's centre fused to 2e6 m)
    s_inv = scaled_pinv(s_mat)
    # H = [I; I; …] (m blocks): Hᵀ S⁻¹ sums S⁻¹'s block rows, Hᵀ S⁻¹ H all its blocks
    ht_s_inv = s_inv.reshape(batch + (m, dof, m * dof)).sum(axis=-3)  # (..., d, m·d)
    info = ht_s_inv.reshape(batch + (dof, m, dof)).sum(axis=-2)
    p = scaled_pinv(0.5 * (info + np.swapaxes(info, -1, -2)))
    gain = p @ ht_s_inv  # (..., d, m·d)
    delta = (gain @ z[..., None])[..., 0]
    fused_params = cls.core.perturb(ref_params, delta)
    p_sym: FloatArray = np.asarray(0.5 * (p + np.swapaxes(p, -1, -2)), dtype=np.float64)
    fused = cls.core.new(np.array(fused_params), p_sym, True)
    resid = z - np.tile(delta, m)  # z - H δ
    chi = np.einsum("...i,...ij,...j->...", resid, s_inv, resid)
    # Disagreement where the derivations are exactly known (outside the range of S) has no
    # finite Mahalanobis distance: chi² = inf, p = 0. (Without this, pinv would give 0.)
    outside = resid - (s_mat @ (s_inv @ resid[..., None]))[..., 0]
    scale = max(1.0, float(np.max(np.abs(ref_params)))) if ref_params.size else 1.0
    exact_miss = np.linalg.norm(outside, axis=-1) > FUSE_EXACT_ATOL * scale
    chi = np.where(exact_miss, np.inf, chi)
    weights = [gain[..., :, k * dof : (k + 1) * dof] for k in range(m)]
    return Fusion(fused, list(derivations), weights, chi, (m - 1) * dof)


def _check_fusable(derivations: Any) -> None:
    """A non-empty list of Derivations of one relationship from one GSV."""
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
        check_derivation(d, "fuse")
    first = derivations[0]
    check_paths_agree(first.gsv.relation_type, "fuse")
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
