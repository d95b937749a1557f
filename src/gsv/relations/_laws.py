"""The laws a relationship type must obey, checked on sample values: :func:`check_type`.

gsv composes, inverts and differentiates a type only through its core, and trusts the core to
describe a group (or, for route qualities, a monoid whose inverse may be unknown). A core that
breaks a law gives wrong derivations without any error: an inverse that is not one, Jacobians of
another function, a chart whose ``difference`` does not undo ``perturb``. :func:`check_type`
checks the laws on values the author chooses (their own edge cases included), and raises
:class:`~gsv.CallbackError` naming the first law broken, the hook behind it and the values.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import ArgumentTypeError, CallbackError, InvalidArgumentError
from ._base import Relationship
from ._core import RelationshipCore, numeric_jacobian

__all__ = ["check_type"]

#: How many (a, b, c) triples of the samples the three-value laws are checked on, at most.
MAX_TRIPLES = 64


def check_type(
    relation_type: type[Relationship],
    samples: Relationship,
    *,
    rtol: float = 1e-9,
    jacobian_rtol: float = 1e-5,
) -> int:
    """Check the laws of ``relation_type`` on ``samples`` (a batch of at least two of its
    values); return how many checks passed, or raise :class:`~gsv.CallbackError` naming the
    first law broken (what differs, by how much, the values and the hook behind it).

    Laws, on every sample ``a`` and on up to 64 triples ``a, b, c`` of them:

    - identity: ``a @ I == a == I @ a``;
    - associativity: ``(a @ b) @ c == a @ (b @ c)``;
    - inverse, where ``a.inv()`` is known: ``a.inv().inv() == a``, ``(a @ b).inv() ==
      b.inv() @ a.inv()`` and, unless the type is a route quality (``paths_agree = False``:
      its inverse is the way back, as a Link's), ``a @ a.inv() == I == a.inv() @ a``;
    - chart: ``perturb(a, 0) == a`` and ``difference(a, perturb(a, δ)) == δ`` for small ``δ``;
    - Jacobians, when the core defines its own ``compose_jacobians`` or ``inverse_jacobian``:
      they equal central differences of ``compose_params`` / ``inverse_params`` in the chart
      (within ``jacobian_rtol``);
    - interpolation: ``interpolate_params(a, b, 0) == a`` and ``(a, b, 1) == b``.

    Equality is within ``rtol`` of the values' size, measured by the core's ``difference`` (so
    two parameter vectors of one value, such as ``q`` and ``-q``, are equal). Unknown results
    (NaN) must be unknown on both sides.
    """
    if not (isinstance(relation_type, type) and issubclass(relation_type, Relationship)):
        raise ArgumentTypeError(
            f"check_type takes a relationship type (a gsv.Relationship subclass); got "
            f"{relation_type!r}")
    if type(samples) is not relation_type:
        raise ArgumentTypeError(
            f"check_type: samples must be a batch of {relation_type.__name__} values; got "
            f"{type(samples).__name__}")
    if len(samples.shape) != 1 or samples.shape[0] < 2:
        raise InvalidArgumentError(
            f"check_type: samples must be a 1-D batch of at least two values; got batch shape "
            f"{samples.shape}")
    core: RelationshipCore[Any] = relation_type.core
    name = relation_type.__name__
    p = np.asarray(samples.params, dtype=np.float64)
    n = p.shape[0]
    ident = np.asarray(core.checked_identity(), dtype=np.float64)
    checks = 0

    def same(x: FloatArray, y: FloatArray, law: str, hook: str, *vals: FloatArray) -> None:
        nonlocal checks
        nx = np.isnan(x).any(axis=tuple(range(x.ndim - len(core.param_shape), x.ndim)))
        ny = np.isnan(y).any(axis=tuple(range(y.ndim - len(core.param_shape), y.ndim)))
        if np.any(nx != ny):
            _broken(name, law, hook, "one side is unknown (NaN) and the other is not", vals)
        ok = ~nx
        if np.any(ok):
            d = np.abs(core.difference(x[ok], y[ok]))
            scale = 1.0 + np.abs(np.nan_to_num(x[ok], posinf=0.0, neginf=0.0)).reshape(
                int(ok.sum()), -1).max(axis=-1)
            err = d.max(axis=-1) / scale
            finite = np.isfinite(x[ok]).reshape(int(ok.sum()), -1).all(axis=-1)
            bad = finite & ~(err <= rtol)
            if np.any(bad):
                k = int(np.argmax(bad))
                _broken(name, law, hook, f"they differ by {float(err[k]):.3g} of the values' "
                        f"size (tolerance {rtol:g})", tuple(v[ok][k] if v.ndim > 1 else v
                                                            for v in vals))
        checks += 1

    compose, inverse = core.checked_compose, core.checked_inverse
    # identity
    same(compose(p, ident), p, "a @ I == a", "identity_params / compose_params", p)
    same(compose(ident, p), p, "I @ a == a", "identity_params / compose_params", p)
    # associativity, on up to MAX_TRIPLES triples (all of them for few samples)
    triples = list(itertools.islice(itertools.product(range(n), repeat=3), MAX_TRIPLES)) \
        if n ** 3 <= MAX_TRIPLES else [tuple(int(i) for i in row) for row in
                                        np.random.default_rng(0).integers(0, n, (MAX_TRIPLES, 3))]
    ia, ib, ic = (np.array(ix) for ix in zip(*triples, strict=True))
    a, b, c = p[ia], p[ib], p[ic]
    same(compose(compose(a, b), c), compose(a, compose(b, c)), "(a @ b) @ c == a @ (b @ c)",
         "compose_params", a, b, c)
    # inverse, where known
    inv = inverse(p)
    known = np.asarray(~np.isnan(inv).reshape(n, -1).any(axis=-1), dtype=bool)
    if np.any(known):
        pk, ik = p[known], inv[known]
        eye = np.broadcast_to(ident, pk.shape)
        if core.paths_agree:  # a route's inverse is the way back, not its cancellation
            same(compose(pk, ik), eye, "a @ a.inv() == I", "inverse_params", pk)
            same(compose(ik, pk), eye, "a.inv() @ a == I", "inverse_params", pk)
        same(inverse(ik), pk, "a.inv().inv() == a", "inverse_params", pk)
        both = known[ia] & known[ib]
        if np.any(both):
            a2, b2 = a[both], b[both]
            same(inverse(compose(a2, b2)), compose(inverse(b2), inverse(a2)),
                 "(a @ b).inv() == b.inv() @ a.inv()", "inverse_params / compose_params", a2, b2)
    # chart
    zero = np.zeros(p.shape[:1] + (core.dof,))
    same(core.perturb(p, zero), p, "perturb(a, 0) == a", "perturb", p)
    delta = 1e-4 * np.random.default_rng(1).standard_normal((n, core.dof))
    back = core.difference(p, core.perturb(p, delta))
    err = np.abs(back - delta).max(axis=-1) / 1e-4
    if np.any(err > 1e-3):
        k = int(np.argmax(err))
        _broken(name, "difference(a, perturb(a, δ)) == δ", "perturb / difference",
                f"it gave {np.asarray(back[k]).tolist()} for δ = {delta[k].tolist()}", (p[k],))
    checks += 1
    # Jacobians the core states itself (gsv's numeric default is correct by construction)
    apart = ia != ib  # (a value with itself may sit where the composition has no derivative,
    # as a Link's bottleneck at a tie)
    if _own(core, "compose_jacobians") and np.any(apart):
        a3, b3 = a[apart], b[apart]
        ja, jb = core.checked_compose_jacobians(a3, b3)
        na = numeric_jacobian(core, lambda x, y: core.compose_params(x, y), a3, b3)
        nb = numeric_jacobian(core, lambda x, y: core.compose_params(y, x), b3, a3)
        _jacobians_agree(name, "compose_jacobians", ja, na, jacobian_rtol, a3, b3, "first")
        _jacobians_agree(name, "compose_jacobians", jb, nb, jacobian_rtol, a3, b3, "second")
        checks += 2
    if _own(core, "inverse_jacobian") and np.any(known):
        pk = p[known]
        ji = core.checked_inverse_jacobian(pk)
        ni = numeric_jacobian(core, lambda x: core.inverse_params(x), pk)
        _jacobians_agree(name, "inverse_jacobian", ji, ni, jacobian_rtol, pk, pk, "only")
        checks += 1
    # interpolation ends
    s0, s1 = np.zeros(len(a)), np.ones(len(a))
    same(np.asarray(core.interpolate_params(a, b, s0)), a, "interpolate_params(a, b, 0) == a",
         "interpolate_params", a, b)
    same(np.asarray(core.interpolate_params(a, b, s1)), b, "interpolate_params(a, b, 1) == b",
         "interpolate_params", a, b)
    return checks


def _own(core: RelationshipCore[Any], hook: str) -> bool:
    """Whether the core's class (not gsv's base) defines ``hook``."""
    for k in type(core).__mro__:
        if hook in k.__dict__:
            return k is not RelationshipCore
    return False


def _jacobians_agree(name: str, hook: str, got: FloatArray, want: FloatArray, rtol: float,
                     a: FloatArray, b: FloatArray, which: str) -> None:
    """The stated Jacobians equal the central differences, where both are finite."""
    got = np.broadcast_to(got, want.shape)
    ok = np.isfinite(got) & np.isfinite(want)
    scale = 1.0 + np.abs(want)
    bad = ok & (np.abs(got - want) > rtol * scale)
    if np.any(bad):
        k = np.unravel_index(int(np.argmax(bad)), bad.shape)[0] if bad.ndim > 2 else 0
        raise CallbackError(
            f"{name}.{hook}() is not the derivative of its composition/inverse: its {which} "
            f"Jacobian differs from central differences of the parameters (for a = "
            f"{np.asarray(a[k]).tolist()}, b = {np.asarray(b[k]).tolist()}: "
            f"{np.asarray(got[k]).tolist()} against {np.asarray(want[k]).tolist()}); fix it, "
            "or leave it out and gsv differentiates numerically")


def _broken(name: str, law: str, hook: str, how: str, vals: tuple[Any, ...]) -> None:
    shown = ", ".join(f"{v}" for v in (np.asarray(x).tolist() for x in vals[:3]))
    raise CallbackError(
        f"{name} breaks the law {law}: {how} (values {shown}); the hook behind it: {hook}")
