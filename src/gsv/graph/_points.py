"""Points of reference (paper section 5): vectors, points and tensors declared in a node's frame,
expressed in any other node's frame at a time, with their uncertainty.

With ``T = T_new_old`` derived by the GSV (left perturbation ``xi = (rho, phi)``):

- a **point** ``p_new = C p_old + t``; ``Σ_new = C Σ_old Cᵀ + J Σ_T Jᵀ`` with
  ``J = [I, -p_new^]``;
- a free **vector** (a direction, a force) ``v_new = C v_old``; ``J = [0, -v_new^]``;
- a **tensor** (an inertia tensor) ``M_new = C M_old Cᵀ``; its 9x9 covariance over ``vec(M)``
  (row-major) transforms by ``C ⊗ C`` and gains ``J_phi Σ_phiphi J_phiᵀ`` with
  ``J_phi e_k = vec(e_k^ M_new - M_new e_k^)``.

The point or vector and the transform are taken as independent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import ArgumentTypeError, BatchShapeError
from ..relations import Transform
from ..relations._checks import (
    as_float_array,
    check_finite,
    check_spd,
    check_trailing,
    fmt_shape,
)
from ..relations._se3 import hat


def _arr(x: Any, trailing: tuple[int, ...], name: str) -> FloatArray:
    """A validated private copy of ``x`` (..., *trailing), read-only: the caller's array is never
    aliased, so changing it later changes nothing here."""
    if isinstance(x, (str, bytes)) or x is None:
        raise ArgumentTypeError(
            f"{name}: expected an array of numbers of shape (..., "
            f"{', '.join(map(str, trailing))}), got {type(x).__name__} {x!r}"
        )
    a = np.array(as_float_array(x, name), dtype=np.float64)  # a copy, always
    check_trailing(a, trailing, name)
    check_finite(a, name)
    a.flags.writeable = False
    return a


def _cov(c: Any, n: int, batch: tuple[int, ...], name: str) -> FloatArray | None:
    if c is None:
        return None
    a = _arr(c, (n, n), name)
    cbatch = a.shape[:-2]
    try:
        full = np.broadcast_shapes(cbatch, batch)
    except ValueError:
        full = None
    if full != batch:
        raise BatchShapeError(
            f"{name}: batch shape {fmt_shape(cbatch)} does not match the batch shape "
            f"{fmt_shape(batch)} of the quantity it belongs to"
        )
    check_spd(a, name)
    return a


def _node(node: Any, what: str) -> str:
    if not isinstance(node, str):
        raise ArgumentTypeError(
            f"{what}: the node must be a node name (str); got {type(node).__name__} {node!r}"
        )
    return node


@dataclass(frozen=True)
class Point:
    """A point given in ``node``'s frame: coordinates (..., 3), covariance (..., 3, 3)."""

    node: str
    coords: FloatArray
    covariance: FloatArray | None = None

    def __init__(self, node: str, coords: Any, covariance: Any = None) -> None:
        object.__setattr__(self, "node", _node(node, "Point"))
        p = _arr(coords, (3,), "point coordinates")
        object.__setattr__(self, "coords", p)
        object.__setattr__(self, "covariance", _cov(covariance, 3, p.shape[:-1],
                                                    "point covariance"))


@dataclass(frozen=True)
class Vector:
    """A free vector (direction, force, velocity) given in ``node``'s axes."""

    node: str
    components: FloatArray
    covariance: FloatArray | None = None

    def __init__(self, node: str, components: Any, covariance: Any = None) -> None:
        object.__setattr__(self, "node", _node(node, "Vector"))
        v = _arr(components, (3,), "vector components")
        object.__setattr__(self, "components", v)
        object.__setattr__(self, "covariance", _cov(covariance, 3, v.shape[:-1],
                                                    "vector covariance"))


@dataclass(frozen=True)
class Tensor:
    """A second-order tensor (an inertia tensor) given in ``node``'s axes: (..., 3, 3), with an
    optional 9x9 covariance over its row-major entries."""

    node: str
    matrix: FloatArray
    covariance: FloatArray | None = None

    def __init__(self, node: str, matrix: Any, covariance: Any = None) -> None:
        object.__setattr__(self, "node", _node(node, "Tensor"))
        m = _arr(matrix, (3, 3), "tensor")
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "covariance", _cov(covariance, 9, m.shape[:-2],
                                                    "tensor covariance"))


Quantity = Point | Vector | Tensor


def check_quantity(quantity: Any) -> Quantity:
    """``quantity`` if it is a Point, Vector or Tensor; ArgumentTypeError otherwise."""
    if not isinstance(quantity, (Point, Vector, Tensor)):
        raise ArgumentTypeError(
            "express takes a gsv Point, Vector or Tensor (e.g. gsv.Point('camera', [x, y, z])); "
            f"got {type(quantity).__name__} {quantity!r:.80}"
        )
    return quantity


def express(quantity: Quantity, T_new_old: Transform, new_node: str) -> Quantity:
    """``quantity`` (given in ``T_new_old``'s "old" frame) expressed in ``new_node``."""
    check_quantity(quantity)
    if not isinstance(T_new_old, Transform):
        raise ArgumentTypeError(
            f"express needs a gsv.Transform T_new_old; got {type(T_new_old).__name__}"
        )
    _node(new_node, "express")
    c = T_new_old.params[..., :3, :3]
    sig_t = T_new_old._cov
    if isinstance(quantity, Point):
        p = np.einsum("...ij,...j->...i", c, quantity.coords) + T_new_old.translation
        cov = _rotate_cov(c, quantity.covariance)
        if sig_t is not None:
            j = np.concatenate(np.broadcast_arrays(np.eye(3), -hat(p)), axis=-1)
            cov = _add(cov, j @ sig_t @ np.swapaxes(j, -1, -2))
        return Point(new_node, p, cov)
    if isinstance(quantity, Vector):
        v = np.einsum("...ij,...j->...i", c, quantity.components)
        cov = _rotate_cov(c, quantity.covariance)
        if sig_t is not None:
            j = np.concatenate(np.broadcast_arrays(np.zeros((3, 3)), -hat(v)), axis=-1)
            cov = _add(cov, j @ sig_t @ np.swapaxes(j, -1, -2))
        return Vector(new_node, v, cov)
    if isinstance(quantity, Tensor):
        m = c @ quantity.matrix @ np.swapaxes(c, -1, -2)
        cov9: FloatArray | None = None
        if quantity.covariance is not None:
            kron = np.einsum("...ik,...jl->...ijkl", c, c).reshape(c.shape[:-2] + (9, 9))
            cov9 = kron @ quantity.covariance @ np.swapaxes(kron, -1, -2)
        if sig_t is not None:
            cols = []
            for k in range(3):
                e = hat(np.eye(3)[k])
                cols.append((e @ m - m @ e).reshape(m.shape[:-2] + (9,)))
            j_phi = np.stack(cols, axis=-1)  # (..., 9, 3)
            term = j_phi @ sig_t[..., 3:, 3:] @ np.swapaxes(j_phi, -1, -2)
            cov9 = term if cov9 is None else cov9 + term
        sym = None if cov9 is None else 0.5 * (cov9 + np.swapaxes(cov9, -1, -2))
        return Tensor(new_node, m, sym)
    raise ArgumentTypeError(
        f"express takes a gsv Point, Vector or Tensor; got {type(quantity).__name__}"
    )


def _rotate_cov(c: FloatArray, cov: FloatArray | None) -> FloatArray | None:
    if cov is None:
        return None
    out: FloatArray = c @ cov @ np.swapaxes(c, -1, -2)
    return out


def _add(a: FloatArray | None, b: FloatArray) -> FloatArray:
    out: FloatArray = b if a is None else a + b
    return 0.5 * (out + np.swapaxes(out, -1, -2))
