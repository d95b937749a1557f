"""Higher-accuracy covariance propagation along a derivation (``method=``).

- ``"first"`` (default): the first-order formula (:mod:`gsv.derive._covariance`); any relationship
  type, with dependencies.
- ``"fourth"``: Barfoot & Furgale's fourth-order compounding of SE(3) poses (IEEE T-RO 30(3),
  2014, section III-C) applied hop by hop, for ``Transform`` paths whose edges are independent
  (no dependency between edges of the path). Inverted hops are exact (adjoint). The paper's
  convention is gsv's: left perturbation, translation first.
- ``"monte_carlo"``: sample the joint distribution of the path's edges (their covariances *and*
  dependencies), compose each sample along the path, and take the sample covariance of the
  result's perturbation; vectorized over samples, seeded. Exact in the limit of many samples for
  any type.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import CovarianceError, InvalidArgumentError, InvalidRelationshipError
from ..graph import Hop, joint_covariance
from ..relations import Relationship, Transform, _se3
from ..relations._checks import COVARIANCE_RTOL, scaled_sqrt, unit_diagonal

#: Largest samples × times product a Monte Carlo evaluation accepts (memory guard).
MAX_MC_DRAWS = 20_000_000
#: Samples × times a Monte Carlo evaluation composes at once (see :func:`monte_carlo_path`).
MC_CHUNK_DRAWS = 32_768


_EYE3 = np.eye(3)


def _op1(a: FloatArray) -> FloatArray:
    """Barfoot's <<A>> = -tr(A) 1 + A, batched (..., 3, 3)."""
    tr = np.trace(a, axis1=-2, axis2=-1)[..., None, None]
    out: FloatArray = -tr * _EYE3 + a
    return out


def _op2(a: FloatArray, b: FloatArray, op_a: FloatArray, op_b: FloatArray) -> FloatArray:
    """Barfoot's <<A, B>> = <<A>> <<B>> + <<B A>>, given <<A>> and <<B>>."""
    out: FloatArray = op_a @ op_b + _op1(b @ a)
    return out


def compound_fourth_order(
    m1: FloatArray, c1: FloatArray, m2: FloatArray, c2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Mean and covariance of ``T1 @ T2`` for independent left-perturbed poses, to fourth order.

    ``c1``, ``c2``: (..., 6, 6) over (rho, phi). Returns (..., 4, 4) and (..., 6, 6).
    """
    ad = _se3.adjoint(m1)
    c2p = ad @ c2 @ np.swapaxes(ad, -1, -2)
    t = np.swapaxes
    s1_rr, s1_rp, s1_pp = c1[..., :3, :3], c1[..., :3, 3:], c1[..., 3:, 3:]
    s2_rr, s2_rp, s2_pp = c2p[..., :3, :3], c2p[..., :3, 3:], c2p[..., 3:, 3:]
    s1_pr, s2_pr = t(s1_rp, -1, -2), t(s2_rp, -1, -2)
    # each <<.>> of a block once (they are used up to four times below)
    o1_rr, o1_rp, o1_pr, o1_pp = _op1(s1_rr), _op1(s1_rp), _op1(s1_pr), _op1(s1_pp)
    o2_rr, o2_rp, o2_pr, o2_pp = _op1(s2_rr), _op1(s2_rp), _op1(s2_pr), _op1(s2_pp)
    z = np.zeros(np.broadcast_shapes(c1.shape, c2p.shape)[:-2] + (3, 3))

    def a_block(o_pp: FloatArray, rp: FloatArray) -> FloatArray:
        # each operand's blocks broadcast to the common batch first (a constant edge has batch
        # (), a sampled one (N,))
        o_pp = np.broadcast_to(o_pp, z.shape)
        o_rp = np.broadcast_to(_op1(rp + np.swapaxes(rp, -1, -2)), z.shape)
        top = np.concatenate([o_pp, o_rp], axis=-1)
        bottom = np.concatenate([z, o_pp], axis=-1)
        return np.concatenate([top, bottom], axis=-2)

    a1 = a_block(o1_pp, s1_rp)
    a2 = a_block(o2_pp, s2_rp)
    b_rr = (_op2(s1_pp, s2_rr, o1_pp, o2_rr) + _op2(s1_pr, s2_rp, o1_pr, o2_rp)
            + _op2(s1_rp, s2_pr, o1_rp, o2_pr) + _op2(s1_rr, s2_pp, o1_rr, o2_pp))
    b_rp = _op2(s1_pp, s2_pr, o1_pp, o2_pr) + _op2(s1_pr, s2_pp, o1_pr, o2_pp)
    b_pp = _op2(s1_pp, s2_pp, o1_pp, o2_pp)
    b = np.concatenate([
        np.concatenate([b_rr, b_rp], axis=-1),
        np.concatenate([t(b_rp, -1, -2), b_pp], axis=-1),
    ], axis=-2)
    cov = (c1 + c2p
           + (a1 @ c2p + c2p @ t(a1, -1, -2) + a2 @ c1 + c1 @ t(a2, -1, -2)) / 12.0
           + b / 4.0)
    out: FloatArray = 0.5 * (cov + t(cov, -1, -2))
    return m1 @ m2, out


def fourth_order_path(hops: tuple[Hop, ...], stored: list[Relationship]) -> FloatArray:
    """The derived covariance of a ``Transform`` path by fourth-order compounding hop by hop."""
    mean: FloatArray | None = None
    cov: FloatArray | None = None
    for h, s in zip(hops, stored, strict=True):
        f = s if h.forward else s.inv()
        fc = f.covariance
        if mean is None:
            mean, cov = f.params, fc
            continue
        assert cov is not None
        mean, cov = compound_fourth_order(mean, cov, f.params, fc)
    assert cov is not None
    return project_psd(cov, "method='fourth'")


#: Negative eigenvalues down to this fraction of the largest are round-off, clipped to zero (the
#: tolerance gsv's own covariance checks accept); beyond it a result is refused.
PSD_RTOL = COVARIANCE_RTOL


def project_psd(cov: FloatArray, what: str) -> FloatArray:
    """``cov`` (..., d, d) made positive semi-definite: symmetrized, and, scaled to unit
    diagonal, eigenvalues below a floor of a few ulps of the largest (``d * eps``, above the
    round-off of rebuilding the matrix, so that any later eigen-decomposition sees it PSD)
    raised to that floor, provided they are within round-off of zero (>= -PSD_RTOL times the
    largest). A matrix whose eigenvalues are all above the floor comes back unchanged
    (symmetrized). A larger negative eigenvalue raises CovarianceError: the fourth-order series
    is then outside its range of validity."""
    sym: FloatArray = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    # on its unit-diagonal scaling: a pose's (ρ, φ) covariance far from its frame's origin has a
    # condition number near 1e14 (metres of lever arm, radians), so its own smallest eigenvalue
    # is always "below a few ulps", and rebuilding from the decomposition destroyed it (one
    # hop's 30 m came back as 184 m)
    sn, dscale = unit_diagonal(sym)
    w, v = np.linalg.eigh(sn)
    top = np.maximum(np.abs(w[..., -1:]), np.finfo(np.float64).tiny)
    lowest = w[..., 0] / top[..., 0]
    floor_rel = cov.shape[-1] * np.finfo(np.float64).eps
    if np.all(lowest >= floor_rel):
        return sym
    if np.any(lowest < -PSD_RTOL):
        k = int(np.argmin(lowest))
        where = np.unravel_index(k, lowest.shape) if lowest.ndim else ()
        at = f" at batch index {tuple(int(i) for i in where)}" if lowest.ndim else ""
        raise CovarianceError(
            f"{what}: the fourth-order series gives a covariance that is not positive "
            f"semi-definite{at} (smallest eigenvalue {float(np.min(lowest)):.3g} of the largest, "
            "scaled to unit diagonal, "
            f"beyond round-off {PSD_RTOL:g}): the edges' uncertainty is too large for the "
            "truncated series; use method='monte_carlo' (or 'first')"
        )
    floor = floor_rel * top
    raised = np.maximum(w, floor)
    out: FloatArray = (v * raised[..., None, :]) @ np.swapaxes(v, -1, -2)
    out = 0.5 * (out + np.swapaxes(out, -1, -2)) * (dscale[..., :, None] * dscale[..., None, :])
    fine = (lowest >= floor_rel)[..., None, None]  # the others stay as they were
    result: FloatArray = np.where(fine, sym, out)
    return result


def _sqrt_psd(c: FloatArray) -> FloatArray:
    """A matrix square root L with L Lᵀ = c for PSD (possibly singular) c, on its unit-diagonal
    scaling (``scaled_sqrt``): an eigen-decomposition of a pose's (ρ, φ) covariance far from
    its frame's origin lost whole directions (a 30 m position σ sampled as 0.3 m)."""
    return scaled_sqrt(c)


def monte_carlo_path(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    pair_deps: list[tuple[int, int, FloatArray]],
    nominal: FloatArray,
    samples: int,
    seed: Any,
) -> FloatArray:
    """Sample covariance of the derived relationship's perturbation about the nominal value.

    The draws are made and composed in chunks of about :data:`MC_CHUNK_DRAWS` samples × times
    (the working arrays then stay in the CPU's caches: 4 s of CPU instead of 6 s for 400 000
    samples of a 5-edge Transform path, against one pass over arrays of hundreds of MB). The
    chunks take the generator's normal variates in the order one draw of shape
    (samples, *times, n*dof) would, so a seed gives the same draws and the same result
    whatever the chunk size."""
    n = len(hops)
    d = cls.dof
    joint = joint_covariance(cls.dof, [s.covariance for s in stored], pair_deps)
    batch = joint.shape[:-2]
    per = max(1, int(np.prod(batch)))
    if samples * per > MAX_MC_DRAWS:
        raise InvalidArgumentError(
            f"method='monte_carlo' with {samples} samples at {int(np.prod(batch))} times exceeds "
            f"{MAX_MC_DRAWS} draws; use fewer samples or times"
        )
    rng = np.random.default_rng(seed)
    root = _sqrt_psd(joint)
    params = [np.asarray(s.params) for s in stored]
    nom = np.asarray(nominal)
    step = max(1, MC_CHUNK_DRAWS // per)
    dev: FloatArray = np.empty((samples, *batch, d))
    for lo in range(0, samples, step):
        k = min(step, samples - lo)
        z = rng.standard_normal((k, *batch, n * d))
        # einsum, not BLAS: on small chunks a threaded BLAS spends more CPU than it saves
        xi = np.einsum("...ij,s...j->s...i", root, z)
        result: FloatArray | None = None
        for i, (h, p0) in enumerate(zip(hops, params, strict=True)):
            p = cls.core.perturb(np.broadcast_to(p0, (k, *batch) + cls.param_shape),
                                 xi[..., i * d : (i + 1) * d])
            f = p if h.forward else cls.core.inverse_params(p)
            result = f if result is None else cls.core.compose_params(result, f)
        assert result is not None
        dev[lo : lo + k] = cls.core.difference(np.broadcast_to(nom, result.shape), result)
    dev = dev - dev.mean(axis=0)
    cov: FloatArray = np.einsum("s...i,s...j->...ij", dev, dev) / (samples - 1)
    return cov


def check_fourth_order(cls: type[Relationship], pair_deps: list[Any]) -> None:
    if cls is not Transform:
        raise InvalidRelationshipError(
            f"method='fourth' is SE(3) compounding; this GSV holds {cls.__name__} (use 'first' "
            "or 'monte_carlo')"
        )
    if pair_deps:
        raise InvalidRelationshipError(
            "method='fourth' assumes independent edges, but this path has "
            f"{len(pair_deps)} dependencies between its edges; use method='monte_carlo'"
        )
