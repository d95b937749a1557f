"""Points of reference (paper section 5): vectors, points and tensors declared in a node's frame,
and the pure algebra of expressing them in another frame with a ``Transform`` (no graph: a GSV's
``express`` derives ``T_A_B`` and calls :func:`express`).

With ``T = T_A_B`` (left perturbation ``xi = (rho, phi)``) and a quantity given in B:

- a **point** ``p_A = C p_B + t``; ``Σ_A = C Σ_B Cᵀ + J Σ_T Jᵀ`` with ``J = [I, -p_A^]``;
- a free **vector** (a direction, a force) ``v_A = C v_B``; ``J = [0, -v_A^]``;
- a **tensor** (an inertia tensor) ``M_A = C M_B Cᵀ``; its 9x9 covariance over ``vec(M)``
  (row-major) transforms by ``C ⊗ C`` and gains ``J_phi Σ_phiphi J_phiᵀ`` with
  ``J_phi e_k = vec(e_k^ M_A - M_A e_k^)``;
- a **twist** ``V = (v, w)`` (the velocity of the point at the frame's origin, the angular
  velocity; gsv's tangent order) ``V_A = Ad(T) V_B``, i.e. ``w_A = C w_B``,
  ``v_A = C v_B + t x w_A``; ``J = -ad(V_A) = -[[w_A^, v_A^], [0, w_A^]]``;
- a **wrench** ``F = (f, m)`` (a force and its moment about the frame's origin)
  ``F_A = Ad(T)⁻ᵀ F_B``, i.e. ``f_A = C f_B``, ``m_A = C m_B + t x f_A``;
  ``J = [[0, -f_A^], [-f_A^, -m_A^]]``.

The point or vector and the transform are taken as independent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from .._arrays import FloatArray
from ..errors import ArgumentTypeError, BatchShapeError, InvalidRelationshipError
from ._checks import (
    as_float_array,
    check_finite,
    check_spd,
    check_trailing,
    fmt_shape,
)
from ._se3 import adjoint, hat, inverse
from ._transform import Transform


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
    check_finite(a, name, relationship=False)
    a.setflags(write=False)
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


@dataclass(frozen=True)
class Twist:
    """A twist (spatial velocity) given in ``node``'s frame: ``(v, w)`` (..., 6), ``v`` the
    velocity of the point at the frame's origin, ``w`` the angular velocity, both in its axes
    (gsv's tangent order, translation first: pytransform3d and Lynch & Park write ``(w, v)``);
    covariance (..., 6, 6). Expressed in another frame it is the same motion seen from there:
    ``V_A = Ad(T_A_B) V_B``."""

    node: str
    components: FloatArray
    covariance: FloatArray | None = None

    def __init__(self, node: str, components: Any, covariance: Any = None) -> None:
        object.__setattr__(self, "node", _node(node, "Twist"))
        v = _arr(components, (6,), "twist (v, w)")
        object.__setattr__(self, "components", v)
        object.__setattr__(self, "covariance", _cov(covariance, 6, v.shape[:-1],
                                                    "twist covariance"))


@dataclass(frozen=True)
class Wrench:
    """A wrench given in ``node``'s frame: ``(f, m)`` (..., 6), a force and its moment about
    the frame's origin, in its axes; covariance (..., 6, 6). Expressed in another frame:
    ``F_A = Ad(T_A_B)⁻ᵀ F_B`` (the moment taken about that frame's origin)."""

    node: str
    components: FloatArray
    covariance: FloatArray | None = None

    def __init__(self, node: str, components: Any, covariance: Any = None) -> None:
        object.__setattr__(self, "node", _node(node, "Wrench"))
        v = _arr(components, (6,), "wrench (f, m)")
        object.__setattr__(self, "components", v)
        object.__setattr__(self, "covariance", _cov(covariance, 6, v.shape[:-1],
                                                    "wrench covariance"))


Quantity = Point | Vector | Tensor | Twist | Wrench
Q = TypeVar("Q", Point, Vector, Tensor, Twist, Wrench)


def check_quantity(quantity: Any) -> Quantity:
    """``quantity`` if it is a Point, Vector, Tensor, Twist or Wrench; ArgumentTypeError
    otherwise."""
    if not isinstance(quantity, (Point, Vector, Tensor, Twist, Wrench)):
        raise ArgumentTypeError(
            "express takes a gsv Point, Vector, Tensor, Twist or Wrench (e.g. "
            f"gsv.Point('camera', [x, y, z])); got {type(quantity).__name__} {quantity!r:.80}"
        )
    return quantity


def express(quantity: Quantity, T_A_B: Transform, node_A: str) -> Quantity:
    """``quantity`` (given in frame B) expressed in frame A, named ``node_A``, with
    ``T_A_B`` (the pose of B in A); covariances propagate to first order, the quantity and the
    transform taken as independent. Batch axes of the two broadcast."""
    check_quantity(quantity)
    if not isinstance(T_A_B, Transform):
        raise ArgumentTypeError(
            f"express needs a gsv.Transform T_A_B; got {type(T_A_B).__name__}"
        )
    _node(node_A, "express")
    if not T_A_B.is_known:
        unknown = ~T_A_B.known
        where = (f" at batch index {tuple(int(i) for i in np.argwhere(unknown)[0])}"
                 if unknown.ndim else "")
        raise InvalidRelationshipError(
            f"express: the pose of {quantity.node!r} in {node_A!r} is unknown{where} (the "
            f"derivation's value is not known there), so the {type(quantity).__name__} cannot "
            f"be expressed in {node_A!r}")
    c = T_A_B.params[..., :3, :3]
    sig_t = T_A_B._cov
    tail = 2 if isinstance(quantity, Tensor) else 1
    q_arr = (quantity.coords if isinstance(quantity, Point) else quantity.matrix
             if isinstance(quantity, Tensor) else quantity.components)
    qb, tb = q_arr.shape[: q_arr.ndim - tail], c.shape[:-2]
    try:
        np.broadcast_shapes(qb, tb)
    except ValueError:
        raise BatchShapeError(
            f"express: the {type(quantity).__name__}'s batch shape {qb} and the transform's "
            f"{tb} (e.g. one per query time) do not broadcast together; give one quantity, "
            "one per time, or a batch that broadcasts with the times"
        ) from None
    if isinstance(quantity, Point):
        p = np.einsum("...ij,...j->...i", c, quantity.coords) + T_A_B.translation
        cov = _rotate_cov(c, quantity.covariance)
        if sig_t is not None:
            j = np.concatenate(np.broadcast_arrays(np.eye(3), -hat(p)), axis=-1)
            cov = _add(cov, j @ sig_t @ np.swapaxes(j, -1, -2))
        return _result(Point, node_A, "coords", p, cov)
    if isinstance(quantity, Vector):
        v = np.einsum("...ij,...j->...i", c, quantity.components)
        cov = _rotate_cov(c, quantity.covariance)
        if sig_t is not None:
            j = np.concatenate(np.broadcast_arrays(np.zeros((3, 3)), -hat(v)), axis=-1)
            cov = _add(cov, j @ sig_t @ np.swapaxes(j, -1, -2))
        return _result(Vector, node_A, "components", v, cov)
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
        return _result(Tensor, node_A, "matrix", m, sym)
    if isinstance(quantity, Twist | Wrench):
        t = T_A_B.translation
        lin = np.einsum("...ij,...j->...i", c, quantity.components[..., :3])
        ang = np.einsum("...ij,...j->...i", c, quantity.components[..., 3:])
        twist = isinstance(quantity, Twist)
        # the twist's angular part, the wrench's force, moves the other part by t x it
        first, second = (lin + np.cross(t, ang), ang) if twist else (lin, ang + np.cross(t, lin))
        out6 = np.concatenate([first, second], axis=-1)
        cov6: FloatArray | None = None
        if quantity.covariance is not None:
            m6 = T_A_B.adjoint()  # Ad(T): the twist's map; the wrench's Ad(T)^-T
            if not twist:
                m6 = np.swapaxes(_se3_adjoint_inverse(T_A_B.params), -1, -2)
            cov6 = m6 @ quantity.covariance @ np.swapaxes(m6, -1, -2)
        if sig_t is not None:
            j = np.zeros(out6.shape[:-1] + (6, 6))
            if twist:  # -ad(V_A), V_A = (v, w)
                j[..., :3, :3] = -hat(second)
                j[..., :3, 3:] = -hat(first)
                j[..., 3:, 3:] = -hat(second)
            else:  # F_A = (f, m)
                j[..., :3, 3:] = -hat(first)
                j[..., 3:, :3] = -hat(first)
                j[..., 3:, 3:] = -hat(second)
            cov6 = _add(cov6, j @ sig_t @ np.swapaxes(j, -1, -2))
        if twist:
            return _result(Twist, node_A, "components", out6, cov6)
        return _result(Wrench, node_A, "components", out6, cov6)
    raise ArgumentTypeError(
        f"express takes a gsv Point, Vector, Tensor, Twist or Wrench; got "
        f"{type(quantity).__name__}"
    )


def _se3_adjoint_inverse(m: FloatArray) -> FloatArray:
    """``Ad(T)⁻¹ = Ad(T⁻¹)`` of (..., 4, 4) rigid transforms."""
    out: FloatArray = adjoint(inverse(m))
    return out


def _result(cls: type[Q], node: str, field: str, value: FloatArray,
            cov: FloatArray | None) -> Q:
    """What ``express`` made, without the constructor's checks where they cannot fail: a
    rotation and translation of checked numbers, covariances that are congruences and sums of
    positive semi-definite ones (so PSD); only finiteness is read (an overflow near the float
    range goes through the constructor, which says so)."""
    if not np.isfinite(value).all() or (cov is not None and not np.isfinite(cov).all()):
        return cls(node, value, cov)
    out = object.__new__(cls)
    value = np.array(value, dtype=np.float64)  # its own array, read-only
    value.setflags(write=False)
    if cov is not None:
        cov = np.array(cov, dtype=np.float64)
        cov.setflags(write=False)
    object.__setattr__(out, "node", node)
    object.__setattr__(out, field, value)
    object.__setattr__(out, "covariance", cov)
    return out


def _rotate_cov(c: FloatArray, cov: FloatArray | None) -> FloatArray | None:
    if cov is None:
        return None
    out: FloatArray = c @ cov @ np.swapaxes(c, -1, -2)
    return out


def _add(a: FloatArray | None, b: FloatArray) -> FloatArray:
    out: FloatArray = b if a is None else a + b
    return 0.5 * (out + np.swapaxes(out, -1, -2))
