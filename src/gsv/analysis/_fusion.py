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
from ..relations._checks import scaled_pinv, scaled_rank
from ..timelines import as_times
from ._alpha import check_alpha
from ._consistency import EXACT_ATOL, check_paths_agree, chi2_sf, unexplained

__all__ = ["FUSE_EXACT_ATOL", "Fusion", "fuse"]


#: A residual of fused derivations beyond this (times the values' scale, at least 1) where their
#: covariance is zero is a disagreement of exactly known estimates: chi² = inf.
FUSE_EXACT_ATOL = EXACT_ATOL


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
    # In the type's well-conditioned error coordinates (a pose far from its frame's origin:
    # position and attitude errors, not (rho, phi), whose covariance has condition numbers near
    # 1e14 at 1e6 m): e = C xi for every derivation, so H stays [I; I; ...] and the estimate
    # maps back by C⁻¹ (generalized least squares does not depend on the coordinates).
    coords = cls.core.error_coordinates(ref_params)
    if coords is not None:
        c_inv = np.linalg.inv(coords)
        blocks = np.zeros(batch + (m * dof, m * dof))  # C on the diagonal (batched matmuls)
        for k in range(m):
            blocks[..., k * dof : (k + 1) * dof, k * dof : (k + 1) * dof] = coords
        z = (blocks @ z[..., None])[..., 0]
        s_mat = blocks @ s_mat @ np.swapaxes(blocks, -1, -2)
        s_mat = 0.5 * (s_mat + np.swapaxes(s_mat, -1, -2))
    # Rao's unified least squares: T = S + H U Hᵀ, with U a diagonal of the variances' scale,
    # has an inverse in every direction an exactly known derivation pins (S⁻¹ has none there:
    # a pseudo-inverse gave an exact derivation no weight). The estimate is
    # (Hᵀ T⁻ H)⁻¹ Hᵀ T⁻ z, its covariance (Hᵀ T⁻ H)⁻¹ - U; chi² = rᵀ T⁻ r on rank(T) - d dof.
    diag = np.diagonal(s_mat, axis1=-2, axis2=-1).reshape(batch + (m, dof))
    u = np.max(diag, axis=-2)  # (..., d): the largest variance of each coordinate
    u = np.where(u > 0.0, u, np.max(u, axis=-1, keepdims=True))
    u = np.where(u > 0.0, u, 1.0)
    t_mat = s_mat + np.tile(np.eye(dof) * u[..., None, :], (m, m))
    t_inv = scaled_pinv(t_mat)
    # H = [I; I; …] (m blocks): Hᵀ T⁻ sums T⁻'s block rows, Hᵀ T⁻ H all its blocks
    ht_t = t_inv.reshape(batch + (m, dof, m * dof)).sum(axis=-3)  # (..., d, m·d)
    info = ht_t.reshape(batch + (dof, m, dof)).sum(axis=-2)
    w = scaled_pinv(0.5 * (info + np.swapaxes(info, -1, -2)))
    gain = w @ ht_t  # (..., d, m·d)
    delta = (gain @ z[..., None])[..., 0]
    p = w - u[..., None, :] * np.eye(dof)
    resid = z - np.tile(delta, m)  # z - H δ
    chi = np.einsum("...i,...ij,...j->...", resid, t_inv, resid)
    # What no uncertainty can explain (outside the range of T): exactly known derivations that
    # disagree, chi² = inf. For a curved type (a pose), the second order of shared edges'
    # errors also falls outside the first-order range (several paths through one loop): only
    # a miss of at least half the residual counts there.
    chi = np.where(unexplained(cls, resid, t_mat, t_inv, ref_params), np.inf, chi)
    if coords is not None:  # back to the tangent coordinates
        delta = (c_inv @ delta[..., None])[..., 0]
        p = c_inv @ p @ np.swapaxes(c_inv, -1, -2)
        gain = c_inv @ gain @ blocks
    fused_params = cls.core.perturb(ref_params, delta)
    p_sym: FloatArray = np.asarray(0.5 * (p + np.swapaxes(p, -1, -2)), dtype=np.float64)
    fused = cls.core.new(np.array(fused_params), p_sym, True)
    weights = [gain[..., :, k * dof : (k + 1) * dof] for k in range(m)]
    # (the rank is the structure's: which derivations share which edges; read at one time)
    t_one = t_mat.reshape(-1, m * dof, m * dof)[0] if t_mat.size else t_mat
    dof_chi = max(int(scaled_rank(t_one)) - dof, 0) if t_mat.size else (m - 1) * dof
    return Fusion(fused, list(derivations), weights, chi, dof_chi)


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
