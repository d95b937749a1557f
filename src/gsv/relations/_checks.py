"""Validation helpers used by public constructors (internal code takes the unchecked path)."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    BatchShapeError,
    CovarianceError,
    NonFiniteError,
    ShapeError,
)

#: Relative tolerance of the symmetry and positive-semi-definiteness checks of covariances.
COVARIANCE_RTOL = 1e-9


def fmt_shape(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def as_float_array(x: Any, name: str) -> FloatArray:
    """Convert to a float64 array, with an actionable message when that is impossible."""
    if isinstance(x, np.ndarray) and x.dtype.kind == "c":
        raise ShapeError(f"{name} must be an array of real numbers; got a complex array")
    if x is None:  # numpy would make it NaN, and the message would be about NaN
        raise ArgumentTypeError(f"{name} must be a number or an array of numbers; got None")
    if _holds_text(x):  # numpy would parse "1.5" (a column read as text, silently accepted)
        raise ShapeError(
            f"{name} must be an array of numbers, not text ({str(x)[:60]!r}): convert it "
            "first (float(...), or np.asarray(..., dtype=float))"
        )
    try:
        arr = np.asarray(x, dtype=np.float64)
    except OverflowError:  # a Python int beyond float64
        raise NonFiniteError(
            f"{name} has a number too large for float64 (beyond 1.8e308): {str(x)[:60]}"
        ) from None
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"{name} must be an array of numbers; got {type(x).__name__}: {exc}"
        ) from None
    return arr


_PLAIN_NUMBERS = (float, int, np.float64)


def plain_float(x: Any) -> float | None:
    """``x`` as a float when it is one plain finite number (a Python float or int, not a bool;
    a numpy float64), else None: the one-value fast lane of the scalar types' constructors,
    which then skip the array checks that a single number cannot fail (about 10 µs instead of
    60 µs). Anything else takes the array path, with its messages."""
    if type(x) in _PLAIN_NUMBERS:
        try:
            f = float(x)
        except OverflowError:  # an int beyond float64: the array path says so
            return None
        if math.isfinite(f):
            return f
    return None


def _holds_text(x: Any) -> bool:
    """A string, bytes, a numpy array of them, or a (nested) list or tuple holding one."""
    if isinstance(x, str | bytes):
        return True
    if isinstance(x, np.ndarray):
        return x.dtype.kind in "US"
    if isinstance(x, list | tuple):
        return any(_holds_text(v) for v in x)
    return False


def check_trailing(arr: FloatArray, trailing: tuple[int, ...], name: str) -> tuple[int, ...]:
    """Check ``arr.shape == batch + trailing``; return the batch shape."""
    k = len(trailing)
    if arr.ndim < k or tuple(arr.shape[arr.ndim - k :]) != trailing:
        expected = "(..., " + ", ".join(str(s) for s in trailing) + ")" if k else "(...)"
        raise ShapeError(f"{name}: expected shape {expected}, got {fmt_shape(arr.shape)}")
    return tuple(arr.shape[: arr.ndim - k])


def check_finite(arr: FloatArray, name: str, *, relationship: bool = True) -> None:
    """NonFiniteError unless every number of ``arr`` is finite (``relationship``: the message
    points to the type's ``.unknown()``, the way to state an unknown relationship)."""
    # array methods, not numpy's function wrappers: a single value's checks are dominated by
    # the cost of each call (np.all(x) costs ~2x x.all() for a small array)
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise NonFiniteError(
            f"{name} contains NaN or inf (first at index {tuple(int(i) for i in bad)}); "
            "every number must be finite."
            + (" To state that a relationship is unknown, use the type's .unknown() "
               "constructor." if relationship else "")
        )


def broadcast_batch(a: tuple[int, ...], b: tuple[int, ...], what: str) -> tuple[int, ...]:
    try:
        return tuple(np.broadcast_shapes(a, b))
    except ValueError:
        raise BatchShapeError(
            f"{what}: batch shapes {fmt_shape(a)} and {fmt_shape(b)} do not broadcast together"
        ) from None


def check_covariance(
    cov: Any, dof: int, batch: tuple[int, ...], name: str = "covariance"
) -> FloatArray | None:
    """Validate a covariance of shape (..., dof, dof); return it broadcast to ``batch``.

    Returns ``None`` when the covariance is ``None`` or exactly zero (the fast path).
    """
    if cov is None:
        return None
    c = as_float_array(cov, name)
    if not batch and c.shape == (dof, dof):
        one = _one_covariance(c)
        if one is not False:
            return one
    elif batch == (1,) and c.shape == (1, dof, dof):  # a batch of one (a replicated sample)
        one = _one_covariance(c[0])
        if one is not False:
            return None if one is None else one[None]
    # everything else, and every refusal, takes the full checks below
    cbatch = check_trailing(c, (dof, dof), name)
    check_finite(c, name)
    try:
        full = broadcast_batch(cbatch, batch, name)
    except BatchShapeError:
        raise BatchShapeError(
            f"{name}: batch shape {fmt_shape(cbatch)} does not match the value's batch shape "
            f"{fmt_shape(batch)}"
        ) from None
    if full != batch:
        raise BatchShapeError(
            f"{name}: batch shape {fmt_shape(cbatch)} does not match the value's batch shape "
            f"{fmt_shape(batch)}"
        )
    if not np.any(c):
        return None
    with np.errstate(over="ignore", invalid="ignore"):
        check_spd(c, name)
    sym = 0.5 * c + 0.5 * np.swapaxes(c, -1, -2)
    out: FloatArray = np.array(np.broadcast_to(sym, batch + (dof, dof)))
    return out


def _one_covariance(c: FloatArray) -> FloatArray | Literal[False] | None:
    """The hot path of :func:`check_covariance` for one (dof, dof) matrix: what the full
    checks would return when they would accept it (None for all zeros), decided with a few
    whole-array operations: finite, exactly symmetric, and a Cholesky factorization of the
    matrix scaled to a largest entry of 1 (the :func:`_certainly_spd` argument). With no
    nonzero entry below twice the smallest normal number (here or once scaled),
    ``0.5 * x + 0.5 * x == x`` exactly, so the symmetrized matrices the full checks form are
    the matrix itself. False: let the full checks decide (and explain)."""
    a = np.abs(c)
    scale = float(a.max())
    if not math.isfinite(scale):
        return False  # NaN or inf: the full checks say where
    if scale == 0.0:
        return None
    if not (c == c.T).all():
        return False
    tiny = float(a.min(where=a > 0.0, initial=scale))
    if tiny < _NORMAL * max(scale, 1e-300, 1.0):
        return False  # tiny entries: halving them may round, as the full checks do
    if c.shape[-1] == 1:
        if c[0, 0] < 0.0:
            return False
    else:
        try:
            np.linalg.cholesky(c / max(scale, 1e-300))
        except np.linalg.LinAlgError:
            return False
    return c.copy()


#: Twice the smallest normal float64: below it, halving a number may round.
_NORMAL = 2.0 * float(np.finfo(np.float64).tiny)


def check_rate(rate: Any, dof: int, batch: tuple[int, ...], name: str) -> FloatArray | None:
    """Validate a tangent rate of shape (..., dof) broadcast to ``batch``; None passes through."""
    if rate is None:
        return None
    r = as_float_array(rate, name)
    rbatch = check_trailing(r, (dof,), name)
    check_finite(r, name)
    if broadcast_batch(rbatch, batch, name) != batch:
        raise BatchShapeError(
            f"{name}: batch shape {fmt_shape(rbatch)} does not match the value's batch shape "
            f"{fmt_shape(batch)}"
        )
    full = batch + (dof,)
    out = r.copy() if r.shape == full else np.array(np.broadcast_to(r, full))
    out.setflags(write=False)
    return out


_FLOAT_MAX = float(np.finfo(np.float64).max)


def _certainly_spd(c: FloatArray) -> bool:
    """A fast path of :func:`check_spd`: True only where its full check accepts ``c`` (a
    non-empty stack of matrices); False means "run the full check", which decides.

    1x1: symmetric, and its one eigenvalue is its entry: every finite entry >= 0 passes.
    Larger: exactly symmetric (asymmetry 0) and finite, and a Cholesky factorization of the
    very matrix A the full check takes the eigenvalues of succeeds. Cholesky succeeding in
    floating point means A + E is positive definite with |E| <= d(d+1) eps |L||L|^T, and
    (|L||L|^T)_ij <= sqrt(a_ii a_jj) <= 1 after the scaling: A's smallest eigenvalue, and
    eigvalsh's of it, are >= ~-1e-11 for any d below 100 (~-1e-14 for the d <= 6 of the
    built-in types). The full check's bound is -COVARIANCE_RTOL * |largest eigenvalue|, and that
    eigenvalue is >= the largest diagonal entry, which is ~1 (A is PSD to rounding, so its
    largest entry, 1, is on the diagonal): ~-1e-9, so the full check accepts A too. Singular
    PSD matrices (zero eigenvalues) fail the factorization and take the full check."""
    if c.shape[-1] == 1:
        return bool(((c >= 0.0) & (c <= _FLOAT_MAX)).all())
    scale = np.abs(c).max(axis=(-1, -2), keepdims=True)
    if not np.isfinite(scale).all() or (c != np.swapaxes(c, -1, -2)).any():
        return False
    cn = c / np.maximum(scale, 1e-300)
    try:
        np.linalg.cholesky(0.5 * cn + 0.5 * np.swapaxes(cn, -1, -2))
    except np.linalg.LinAlgError:
        return False
    return True


def check_spd(c: FloatArray, name: str) -> None:
    """Raise CovarianceError unless every matrix in ``c`` is symmetric positive semi-definite."""
    if c.size and _certainly_spd(c):
        return
    scale = np.maximum(np.max(np.abs(c), axis=(-1, -2), keepdims=True), 1e-300)
    asym = np.max(np.abs(c - np.swapaxes(c, -1, -2)) / scale)
    if asym > COVARIANCE_RTOL:
        idx = np.unravel_index(
            int(np.argmax(np.abs(c - np.swapaxes(c, -1, -2)))), c.shape
        )
        raise CovarianceError(
            f"{name} is not symmetric: |C - C^T| reaches {asym:.3g} of its largest entry at "
            f"index {tuple(int(i) for i in idx)} (tolerance {COVARIANCE_RTOL:g})"
        )
    # eigenvalues of the matrices scaled to a largest entry of 1 (no overflow near 1e308)
    cn = c / scale
    try:
        eig = np.linalg.eigvalsh(0.5 * cn + 0.5 * np.swapaxes(cn, -1, -2))
    except np.linalg.LinAlgError:
        raise CovarianceError(
            f"{name}: its eigenvalues could not be computed; it is not a usable covariance"
        ) from None
    lo = eig[..., 0]
    tol = -COVARIANCE_RTOL * np.maximum(np.abs(eig[..., -1]), 1e-300)
    if np.any(lo < tol):
        where = np.argwhere(lo < tol)[0] if lo.ndim else ()
        raise CovarianceError(
            f"{name} is not positive semi-definite: smallest eigenvalue "
            f"{float((lo * scale[..., 0, 0])[tuple(where)]):.6g}"
            + (f" at batch index {tuple(int(i) for i in where)}" if lo.ndim else "")
            + "; a covariance must have no negative eigenvalues"
        )


def readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)  # as ``flags.writeable = False``, without making a flags object
    return a


# ---------------------------------------------------------------- covariances of mixed units
# A pose's covariance over ξ = (ρ, φ) mixes m² and rad², and far from its frame's origin ρ
# carries the lever arm: condition numbers of 1e12 to 1e14 (a lander 1 737 km from the Moon's
# centre). Eigen-decompositions and pseudo-inverses with default tolerances then lose whole
# directions. Scaled to unit diagonal (a correlation matrix: well conditioned unless two
# quantities are truly near collinear) they do not.


def unit_diagonal(c: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(c / (d dᵀ), d)`` with ``d = sqrt(diag(c))`` (1 where the diagonal is 0), batched."""
    diag = np.diagonal(c, axis1=-2, axis2=-1)
    d = np.sqrt(np.where(diag > 0.0, diag, 1.0))
    out: FloatArray = c / (d[..., :, None] * d[..., None, :])
    return out, d


def scaled_pinv(c: FloatArray) -> FloatArray:
    """The pseudo-inverse of symmetric PSD ``c`` (batched), computed on its unit-diagonal
    scaling: ``D⁻¹ pinv(C / (d dᵀ)) D⁻¹`` (the inverse itself where ``c`` is invertible)."""
    cn, d = unit_diagonal(c)
    inv = _unit_pinv(cn)
    out: FloatArray = inv / (d[..., :, None] * d[..., None, :])
    return out


#: A unit-diagonal matrix that Cholesky accepts, with a 1-norm condition number below this, is
#: inverted directly (LU); the others by the eigen-decomposition's pseudo-inverse. Both agree to
#: about this times machine epsilon where both apply; the direct way is 5x faster on batches of
#: small matrices (a 12x12 fusion over 1e5 times: 1.4 s, against 6.3 s for eigh).
DIRECT_INVERSE_COND = 1e8


def _unit_pinv(cn: FloatArray) -> FloatArray:
    """The pseudo-inverse of unit-diagonal symmetric PSD ``cn`` (batched): the inverse where it
    is well conditioned, ``pinv(hermitian=True)`` at the batch elements where it is not."""
    if cn.shape[-1] == 0:
        return np.array(cn, dtype=np.float64)
    try:
        np.linalg.cholesky(cn)  # positive definite at every batch element
        inv = np.linalg.inv(cn)
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.pinv(cn, hermitian=True), dtype=np.float64)
    norm_c = np.max(np.sum(np.abs(cn), axis=-2), axis=-1)
    norm_i = np.max(np.sum(np.abs(inv), axis=-2), axis=-1)
    bad = ~(norm_c * norm_i < DIRECT_INVERSE_COND)  # NaN there too
    if bad.ndim == 0:
        if bad:
            return np.asarray(np.linalg.pinv(cn, hermitian=True), dtype=np.float64)
    elif np.any(bad):
        inv[bad] = np.linalg.pinv(cn[bad], hermitian=True)
    return np.asarray(0.5 * (inv + np.swapaxes(inv, -1, -2)), dtype=np.float64)


def scaled_rank(c: FloatArray) -> FloatArray:
    """The rank of symmetric PSD ``c`` (batched), on its unit-diagonal scaling."""
    cn, _ = unit_diagonal(c)
    out: FloatArray = np.linalg.matrix_rank(cn, hermitian=True)
    return out


def scaled_sqrt(c: FloatArray) -> FloatArray:
    """A square root ``L`` with ``L Lᵀ = c`` for symmetric PSD ``c`` (possibly singular),
    batched: Cholesky of its unit-diagonal scaling (eigenvalues clipped at 0 where it is
    singular), scaled back."""
    cn, d = unit_diagonal(c)
    try:
        root = np.linalg.cholesky(cn)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(cn)
        root = v * np.sqrt(np.clip(w, 0.0, None))[..., None, :]
    out: FloatArray = d[..., :, None] * root
    return out
