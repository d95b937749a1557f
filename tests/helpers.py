"""Random relationship values for property tests, for every relationship type."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from hypothesis import strategies as st
from pose2d import Pose2D
from scipy.spatial.transform import Rotation

import gsv

BATCH_SHAPES = [(), (1,), (3, 2)]


def random_spd(
    rng: np.random.Generator, shape: tuple[int, ...], d: int, scale: float
) -> np.ndarray:
    a = rng.normal(size=(*shape, d, d)) * scale
    return a @ np.swapaxes(a, -1, -2) + np.eye(d) * scale**2 * 0.1


def random_transform(
    rng: np.random.Generator, shape: tuple[int, ...], cov: bool = True, near_identity: bool = False
) -> gsv.Transform:
    n = int(np.prod(shape)) if shape else 1
    scale = 1e-3 if near_identity else 1.0
    rv = rng.normal(size=(n, 3)) * (1e-4 if near_identity else 1.0)
    q = Rotation.from_rotvec(rv).as_quat().reshape((*shape, 4))
    t = rng.normal(size=(*shape, 3)) * scale
    c = random_spd(rng, shape, 6, 0.05) if cov else None
    return gsv.Transform.from_components(t, q, c)


def random_offset(rng: np.random.Generator, shape: tuple[int, ...], cov: bool = True) -> gsv.Offset:
    v = rng.normal(size=shape) * 10
    var = rng.uniform(0.01, 1.0, size=shape) if cov else 0.0
    return gsv.Offset(v, var)


def random_link(rng: np.random.Generator, shape: tuple[int, ...], cov: bool = True) -> gsv.Link:
    r = rng.uniform(1, 100, size=shape)
    var = rng.uniform(0.01, 1.0, size=shape) if cov else 0.0
    return gsv.Link(r, var, symmetric=True)


def random_pose2d(rng: np.random.Generator, shape: tuple[int, ...], cov: bool = True) -> Pose2D:
    p = rng.normal(size=(*shape, 3))
    c = random_spd(rng, shape, 3, 0.1) if cov else None
    return Pose2D(p, c)


def random_gain(rng: np.random.Generator, shape: tuple[int, ...], cov: bool = True) -> gsv.Gain:
    g = rng.uniform(0.01, 100.0, size=shape)
    var = rng.uniform(0.001, 0.1, size=shape) if cov else 0.0
    return gsv.Gain(g, var)


MAKERS: dict[type, Callable[..., gsv.Relationship]] = {
    gsv.Gain: random_gain,
    gsv.Transform: random_transform,
    gsv.Offset: random_offset,
    gsv.Link: random_link,
    Pose2D: random_pose2d,
}
GROUP_TYPES = [gsv.Transform, gsv.Offset, gsv.Gain, Pose2D]
ALL_TYPES = [*GROUP_TYPES, gsv.Link]


def assert_ulps_close(a: object, b: object, ulps: float = 16, what: str = "") -> None:
    """``a`` and ``b`` agree to within ``ulps`` units in the last place of the larger entry of
    ``a`` (the arrays' own scale). For two computations that the design makes arithmetically
    alike but that may run different machine code (SIMD loops on arrays, scalar loops on one
    element; BLAS or not), so a test never depends on the CPU or the numpy build."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    assert x.shape == y.shape, f"{what}: shapes {x.shape} and {y.shape}"
    scale = float(np.max(np.abs(x))) if x.size else 0.0
    tol = ulps * np.finfo(np.float64).eps * max(scale, np.finfo(np.float64).tiny)
    err = float(np.max(np.abs(x - y))) if x.size else 0.0
    assert err <= tol, f"{what}: differ by {err:.3g} > {ulps} ulps of {scale:.3g} ({tol:.3g})"


# ---------------------------------------------------------------- an independent SE(3) for samplers
def _hat_apply(phi: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.cross(phi, v)


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Exp(ξ) for ξ = (ρ, φ) of shape (..., 6), as 4x4 matrices, independently of gsv: SciPy's
    rotation vector for Exp(φ), and J_l(φ)ρ = ρ + a φ×ρ + b φ×(φ×ρ) with a = (1 - cos θ)/θ²,
    b = (θ - sin θ)/θ³ (Taylor series below θ = 1e-3). Monte Carlo samplers use it: it is
    several times faster than the validated public path on 10⁵ samples."""
    xi = np.asarray(xi, dtype=np.float64)
    rho, phi = xi[..., :3], xi[..., 3:]
    th2 = np.sum(phi * phi, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-3
    safe = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (safe - np.sin(safe)) / safe**3)
    pr = _hat_apply(phi, rho)
    t = rho + a[..., None] * pr + b[..., None] * _hat_apply(phi, pr)
    out = np.zeros((*xi.shape[:-1], 4, 4))
    out[..., :3, :3] = Rotation.from_rotvec(phi.reshape(-1, 3)).as_matrix().reshape(
        (*xi.shape[:-1], 3, 3))
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def se3_log(m: np.ndarray) -> np.ndarray:
    """Log of 4x4 rigid transforms (..., 4, 4) with rotation angles below π, as ξ = (ρ, φ), the
    inverse of :func:`se3_exp`: φ = θ w/|w| from w = vee(C - Cᵀ)/2 (|w| = sin θ) and
    θ = atan2(|w|, (tr C - 1)/2), then ρ = J_l(φ)⁻¹ t = t - ½ φ×t + c φ×(φ×t),
    c = 1/θ² - (1 + cos θ)/(2θ sin θ) (Taylor series below θ = 1e-3)."""
    m = np.asarray(m, dtype=np.float64)
    c3 = m[..., :3, :3]
    w = 0.5 * np.stack([c3[..., 2, 1] - c3[..., 1, 2], c3[..., 0, 2] - c3[..., 2, 0],
                        c3[..., 1, 0] - c3[..., 0, 1]], axis=-1)
    s = np.linalg.norm(w, axis=-1)
    th = np.arctan2(s, 0.5 * (np.trace(c3, axis1=-2, axis2=-1) - 1.0))
    th2 = th * th
    small = th < 1e-3
    safe = np.where(small, 1.0, th)
    phi = w * np.where(small, 1.0 + th2 / 6.0, th / np.where(small, 1.0, s))[..., None]
    t = m[..., :3, 3]
    c = np.where(small, 1.0 / 12.0 + th2 / 720.0,
                 1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)))
    pt = _hat_apply(phi, t)
    rho = t - 0.5 * pt + c[..., None] * _hat_apply(phi, pt)
    return np.concatenate([rho, phi], axis=-1)


def se3_inv(m: np.ndarray) -> np.ndarray:
    """Inverse of 4x4 rigid transforms: [Cᵀ, -Cᵀt]."""
    out = np.zeros(np.shape(m))
    ct = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = ct
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", ct, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


# ---------------------------------------------------------------- quasi-Monte Carlo references
def sobol_normal(n: int, d: int, seed: int) -> np.ndarray:
    """``n`` (a power of two) standard normal draws in ``d`` dimensions, shape (n, d), from one
    scrambled Sobol sequence (randomized quasi-Monte Carlo, SciPy's ``qmc.Sobol``, 64-bit points
    so that none is 0 or 1) mapped through the normal quantile. For smooth integrands such as
    covariances its error falls about as 1/n instead of 1/sqrt(n): Monte Carlo references
    reach a given error with far fewer draws. Each test states the error at its n."""
    from scipy.special import ndtri
    from scipy.stats import qmc

    m = int(n).bit_length() - 1
    assert n == 1 << m, f"n must be a power of two; got {n}"
    u = qmc.Sobol(d, scramble=True, bits=64, rng=np.random.default_rng(seed)).random_base2(m)
    z = ndtri(u)
    assert np.all(np.isfinite(z))
    return z


def sobol_mvn(cov: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` draws of N(0, cov) (cov PSD, possibly singular), shape (n, d), by
    :func:`sobol_normal` and a symmetric square root of ``cov``."""
    cov = np.asarray(cov, dtype=np.float64)
    w, v = np.linalg.eigh(cov)
    root = v * np.sqrt(np.clip(w, 0.0, None))
    return sobol_normal(n, len(cov), seed) @ root.T


def brute_force_paths(adj: object, src: str, dst: str) -> list[tuple[tuple[int, bool], ...]]:
    """Every simple path from ``src`` to ``dst`` of an adjacency, by exhaustive search, as
    ``((edge id, forward), ...)`` (the reference the path enumerations are checked against)."""
    out: list[tuple[tuple[int, bool], ...]] = []

    def walk(node: str, visited: set[str], hops: list[tuple[int, bool]]) -> None:
        if node == dst:
            out.append(tuple(hops))
            return
        for edge, nbr, fwd in adj.get(node, ()):  # type: ignore[attr-defined]
            if nbr not in visited:
                walk(nbr, visited | {nbr}, [*hops, (edge.id, fwd)])

    walk(src, {src}, [])
    return out


@st.composite
def multigraphs(draw: st.DrawFn) -> tuple[int, list[tuple[int, int]]]:
    """A small multigraph: ``n`` nodes and up to 10 edges between distinct nodes."""
    n = draw(st.integers(2, 6))
    pairs = st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda p: p[0] != p[1])
    return n, draw(st.lists(pairs, min_size=1, max_size=10))


def multigraph_gsv(n: int, edges: list[tuple[int, int]]) -> gsv.BasisGSV:
    """A :func:`multigraphs` case as an Offset GSV: nodes ``n0`` ... and unit edges."""
    g = gsv.BasisGSV("g", gsv.Offset)
    for i in range(n):
        g.add_node(f"n{i}")
    for a, b in edges:
        g.add_edge(f"n{a}", f"n{b}", gsv.Offset(1.0))
    return g
