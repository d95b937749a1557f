"""Random relationship values for property tests, for every relationship type."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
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
