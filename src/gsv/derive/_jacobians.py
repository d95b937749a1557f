"""Jacobians of a composed path with respect to its edges, and the path's rate.

A path of hops with factors ``F_i`` (the edge's value, or its inverse for a hop walked backward)
has prefix products ``P_i = F_1 @ ... @ F_i``. With ``(Ja_k, Jb_k)`` the Jacobians of
``P_{k-1} @ F_k`` with respect to its two operands and ``D_i`` the identity (forward hop) or the
inverse's Jacobian (backward hop), the Jacobian of the result with respect to edge ``i``'s stored
perturbation is::

    J_i = Ja_n ... Ja_{i+1} · Jb_i · D_i

For ``Transform`` (left perturbation) that is ``+Ad(P_{i-1})`` for a forward hop and
``-Ad(P_i)`` for a backward hop. The path's rate is ``Σ_i J_i η_i`` (``η_i`` each edge's rate).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from .._arrays import FloatArray
from ..graph import Hop
from ..relations import LinkCore, Relationship
from ..relations._core import call_hook

__all__ = ["batch_of", "factors_and_prefix", "is_identity", "path_jacobians", "path_rate"]


def factors_and_prefix(
    cls: type[Relationship], hops: tuple[Hop, ...], stored: list[Relationship]
) -> tuple[list[FloatArray], list[FloatArray]]:
    """The factors ``F_i`` (parameters of each hop's value in the walked direction; a constant
    edge's inverse computed once) and the prefix products ``P_i``."""
    core = cls.core
    inverse: Callable[..., FloatArray]
    compose: Callable[..., FloatArray]
    if core.user_type:  # a user's hooks: a failure names the hook (as on @ and .inv())
        inverse = partial(call_hook, core, "inverse_params", core.inverse_params)
        compose = partial(call_hook, core, "compose_params", core.compose_params)
    else:
        inverse, compose = core.inverse_params, core.compose_params
    factors = [
        s._params
        if h.forward
        else (
            h.edge.inverse_constant()._params
            if h.edge.is_constant
            else inverse(s._params)
        )
        for h, s in zip(hops, stored, strict=True)
    ]
    prefix = [factors[0]]
    for k in range(1, len(factors)):
        prefix.append(compose(prefix[-1], factors[k]))
    return factors, prefix


def batch_of(cls: type[Relationship], p: FloatArray) -> tuple[int, ...]:
    """The batch shape of a parameter array of ``cls``."""
    return tuple(p.shape[: p.ndim - len(cls.param_shape)])


def path_jacobians(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    factors: list[FloatArray],
    prefix: list[FloatArray],
) -> list[FloatArray]:
    """J_i: derivative of the path's result with respect to edge i's stored perturbation."""
    n = len(hops)
    d = cls.dof
    core = cls.core
    ident = core.identity_params()
    jacobians: Callable[..., tuple[FloatArray, FloatArray]]
    inverse_jacobian: Callable[..., FloatArray]
    if core.user_type:  # a user's hooks: a failure names the hook
        jacobians = partial(call_hook, core, "compose_jacobians", core.compose_jacobians)
        inverse_jacobian = partial(call_hook, core, "inverse_jacobian", core.inverse_jacobian)
    else:
        jacobians, inverse_jacobian = core.compose_jacobians, core.inverse_jacobian
    jac: list[FloatArray] = [np.empty(0)] * n
    suffix: FloatArray | None = None  # Ja_n ... Ja_{i+1}
    for i in range(n - 1, -1, -1):
        before = prefix[i - 1] if i > 0 else ident
        ja, jb = jacobians(before, factors[i])
        ji = jb if hops[i].forward else jb @ inverse_jacobian(stored[i]._params)
        if suffix is not None:
            ji = suffix @ ji
        jac[i] = ji
        if not is_identity(ja, d):
            suffix = ja if suffix is None else suffix @ ja
    if isinstance(core, LinkCore) and n > 1:
        jac = _link_ties(jac, hops, stored, factors)
    return jac


def _link_ties(
    jac: list[FloatArray], hops: tuple[Hop, ...], stored: list[Relationship],
    factors: list[FloatArray],
) -> list[FloatArray]:
    """A route's bottleneck on an exact tie of rates, as ``Link @`` chooses it whatever the
    operand order: the tied hop with the largest variance (the prefix products took the first
    tied hop: a route's σ depended on the direction it was queried in)."""
    rates = [np.asarray(f[..., 0]) for f in factors]
    batch = np.broadcast_shapes(*(r.shape for r in rates))
    r = np.stack([np.broadcast_to(x, batch) for x in rates])  # (n, *batch)
    tied = r == np.min(r, axis=0)
    several = np.sum(tied, axis=0) > 1
    if not np.any(several):
        return jac
    var = np.stack([np.broadcast_to(0.0 if s._cov is None else s._cov[..., 0, 0], batch)
                    for s in stored])
    pick = np.argmax(np.where(tied, var, -np.inf), axis=0)  # (the first of equal variances)
    core = LinkCore()
    out = []
    for i, (j, h, s) in enumerate(zip(jac, hops, stored, strict=True)):
        # the bottleneck's derivative by this hop's stored value: 1 walked forward, the
        # inverse's (1 for a symmetric link) walked backwards
        own = (np.ones(batch + (1, 1)) if h.forward
               else np.broadcast_to(core.inverse_jacobian(s._params), batch + (1, 1)))
        moved = np.where((pick == i)[..., None, None], own, 0.0)
        out.append(np.where(several[..., None, None], moved, np.broadcast_to(j, batch + (1, 1))))
    return out


def path_rate(
    cls: type[Relationship],
    hops: tuple[Hop, ...],
    stored: list[Relationship],
    factors: list[FloatArray],
    prefix: list[FloatArray],
) -> FloatArray:
    """Σ_i J_i η_i when d(a@b)/da = I: each hop's rate transported by its prefix."""
    total: FloatArray | None = None
    for i, (h, s) in enumerate(zip(hops, stored, strict=True)):
        if s._rate is None:
            continue
        eta = s._rate if h.forward else cls.core.transport_inverse(s._params, s._rate)
        moved = eta if i == 0 else cls.core.transport(prefix[i - 1], factors[i], eta)
        total = moved if total is None else total + moved
    assert total is not None
    out: FloatArray = np.broadcast_to(total, batch_of(cls, prefix[-1]) + (cls.dof,)).copy()
    return out


#: read-only identity matrices by size (``is_identity`` runs once per hop of every derivation)
_EYES: dict[int, FloatArray] = {}


def _eye(d: int) -> FloatArray:
    eye = _EYES.get(d)
    if eye is None:
        eye = np.eye(d)
        eye.flags.writeable = False
        _EYES[d] = eye
    return eye


def is_identity(j: FloatArray, d: int) -> bool:
    """True when every (d, d) matrix of the batch ``j`` equals the identity exactly."""
    if j.ndim < 2 or j.shape[-2:] != (d, d):
        return bool(np.array_equal(j, np.broadcast_to(np.eye(d), j.shape)))
    # the same element-wise comparison as array_equal against the broadcast identity
    return bool((j == _eye(d)).all())


