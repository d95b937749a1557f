"""The compiled kernel (``gsv._core``) behind the fast lane of a Transform query.

:func:`bind` makes a :class:`NativePath` for a :class:`~gsv.derive._bound.BoundPath` whose plan
the kernel can evaluate exactly as the Python path does: Transform hops that are single
constant values (pre-composed constant runs included), plain sampled histories (a
:class:`~gsv.timelines.SampledTimeline`, or a state variable writing one) or analytic timelines
(:class:`~gsv.timelines.ChebyshevTimeline`, :class:`~gsv.timelines.PolynomialTimeline`,
:class:`~gsv.timelines.ConstantRateRotation`: their ``_analytic`` description), with constant
dependencies between distinct edges. Anything else (another type, a batched constant, a
piecewise, Kepler or derived timeline, time-varying dependencies, an edge walked twice) gets no
kernel: the Python path answers, as it always can.

Per query, :meth:`NativePath.evaluate` first follows each sampled hop's buffer: one identity
compare of the buffer's published snapshot per hop; a new snapshot re-binds the hop (its range
only, when the arrays are the same). Following and evaluating happen under the path's lock, so
one query reads one snapshot of each buffer, as the Python path does, also when threads share
the path. The kernel answers inside every hop's samples; elsewhere
(extrapolation, prediction, no samples) and for non-finite results it declines (None) and the
caller takes the Python path, which applies the policy or raises the right error. Values come
back as trusted read-only arrays wrapped without re-validation; the rate, when read, comes from
the kernel too, from the snapshots the value was computed from (the data as it was at the query,
as the Python evaluation's deferred rate reads it), or from the Python evaluation where the kernel
then declines.

The switch: the environment variable ``GSV_PURE_PYTHON=1`` (read at import) or
:func:`use_native` turns the kernel off (the pure-Python path is the reference, and what runs
where the extension is not built).
"""

from __future__ import annotations

import importlib
import operator
import os
import threading
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..graph import Hop
from ..relations import Relationship, Transform
from ..timelines import sample_epoch, sample_epoch_cell

_core: Any
try:  # the extension is built by `pip install -e .` / `make`; without it, Python answers.
    # (By name: the compiled module imports nothing of gsv, but an import statement of
    # gsv._core reads to the import graph (grimp, import-linter) as one of the gsv package,
    # which would close a circle through gsv/__init__.py.)
    _core = importlib.import_module("gsv._core")
except ImportError:  # pragma: no cover - exercised where no compiler built the extension
    _core = None

__all__ = [
    "NativePath",
    "bind",
    "bind_bound",
    "native_available",
    "native_enabled",
    "use_native",
]

#: GSV_PURE_PYTHON set to anything but these (1, yes, true, ...) switches the kernel off
_KERNEL_ON = ("", "0", "false", "no", "off")
_enabled = (_core is not None
            and os.environ.get("GSV_PURE_PYTHON", "").strip().lower() in _KERNEL_ON)

_CODES = {} if _core is None else {
    "linear": _core.LINEAR, "hold": _core.HOLD, "hermite": _core.HERMITE,
    # covariance_interpolation="pose" (a held sample's covariance is its own either way)
    "linear, pose": _core.LINEAR | _core.POSE_COVARIANCE,
    "hermite, pose": _core.HERMITE | _core.POSE_COVARIANCE,
    "hold, pose": _core.HOLD,
}


def native_available() -> bool:
    """True when the compiled kernel ``gsv._core`` is built and importable."""
    return _core is not None


def native_enabled() -> bool:
    """True when queries use the compiled kernel (available, and not switched off)."""
    return _enabled


def use_native(enabled: Any) -> bool:
    """Turn the compiled kernel on or off for queries bound from now on (bound paths are
    re-bound when their graph changes); returns the previous setting. Turning it on where it
    is not built is refused."""
    global _enabled
    if not isinstance(enabled, bool):
        from ..errors import ArgumentTypeError

        raise ArgumentTypeError(f"use_native: enabled must be True or False; got {enabled!r}")
    if enabled and _core is None:
        from ..errors import InvalidArgumentError

        raise InvalidArgumentError(
            "use_native(True): the compiled kernel gsv._core is not built in this installation "
            "(reinstall with a C++ compiler: pip install -e . or make)"
        )
    old, _enabled = _enabled, enabled
    return old


_SNAPSHOT = operator.attrgetter("snapshot")


class NativePath:
    """A kernel ``TransformPath`` bound to a plan's hops, following their sample buffers."""

    __slots__ = (
        "_buffers", "_codes", "_epoch", "_hops", "_kernel", "_lock", "_snaps", "_with_cov",
    )

    def __init__(self, kernel: Any, sampled: list[tuple[int, Any, Any, int, bool]],
                 with_cov: bool, epoch: int) -> None:
        self._kernel = kernel
        # the kernel compares the sample epoch itself (query): its bindings are those of the
        # snapshots read after `epoch` was
        kernel.watch(sample_epoch_cell())
        kernel.set_epoch(epoch)
        #: per sampled hop: its index in the plan, buffer, bound snapshot, interpolation code
        #: and whether it is walked backwards
        self._hops = tuple(e[0] for e in sampled)
        self._buffers = tuple(e[1] for e in sampled)
        #: the snapshots the kernel is bound to (a tuple, replaced whole: a query keeps the
        #: one it was answered from, to which its value's rate is pinned)
        self._snaps = tuple(e[2] for e in sampled)
        self._codes = tuple((e[3], e[4]) for e in sampled)
        self._with_cov = with_cov
        self._lock = threading.Lock()
        #: the sample epoch read before the snapshots were last followed
        self._epoch = epoch

    def _follow(self) -> None:
        """Re-bind the sampled hops whose buffer published a new snapshot since (under the
        lock): nothing to do while no buffer anywhere published since (one integer compare),
        otherwise one identity compare per hop."""
        epoch = sample_epoch()  # first: the snapshots read below are at least this new
        if epoch == self._epoch:
            return
        self._bind(tuple(map(_SNAPSHOT, self._buffers)))
        self._epoch = epoch
        self._kernel.set_epoch(epoch)

    def _bind(self, snaps: tuple[Any, ...]) -> None:
        """Bind the kernel to ``snaps`` (one per sampled hop; under the lock): the hops whose
        snapshot differs from the bound one are re-bound (their range only, when the arrays
        are the same)."""
        old = self._snaps
        if all(map(operator.is_, snaps, old)):
            return
        k = self._kernel
        for n, (snap, was) in enumerate(zip(snaps, old, strict=True)):
            if snap is was:
                continue
            arrays = snap.arrays
            if arrays is was.arrays:
                k.set_range(self._hops[n], snap.lo, snap.hi)
            else:
                code, inverted = self._codes[n]
                k.set_sampled(self._hops[n], arrays.times, arrays.params, snap.lo, snap.hi, code,
                              inverted, arrays.rate, arrays.cov)
                if arrays.cov is not None:
                    self._with_cov = True
        self._snaps = snaps

    def evaluate_at(self, t: float) -> tuple[Any, tuple[Any, ...]]:
        """The path at one time given as a float: its (4, 4) parameters, or ``(parameters,
        covariance)`` when some input has a covariance; None when the kernel declines (NaN
        and inf too); with the snapshots it was answered from (for :meth:`rate`). The common
        case is one call: the kernel compares the sample epoch itself, holding the GIL, so no
        lock is taken while no buffer published since the last follow; otherwise the buffers
        are followed under the lock first."""
        snaps = self._snaps
        got = self._kernel.query(t)
        # (the bindings change only with _snaps, under the lock: the same tuple after the
        # call means the kernel answered from it)
        if got is not False and self._snaps is snaps:
            return got, snaps
        with self._lock:
            self._follow()
            return self._kernel.evaluate_any(t), self._snaps

    def rate(self, t: FloatArray | float, snaps: tuple[Any, ...]) -> FloatArray | None:
        """The path's left tangent rate at ``t`` (a float or validated times) from the
        snapshots ``snaps`` a query was answered from (the data as it was then, as the Python
        evaluation's deferred rate reads it); None when the kernel declines."""
        with self._lock:
            if snaps is not self._snaps:
                # first: no query answers from the bindings while they change, and the next
                # one follows the buffers again
                self._epoch = -1
                self._kernel.set_epoch(-1)
                self._bind(snaps)
            if isinstance(t, float) or t.ndim == 0:
                got = self._kernel.evaluate_rate(float(t))
                return None if got is None else got[1]
            _, r, covered = self._kernel.evaluate_many_rate(np.ascontiguousarray(t.reshape(-1)))
        if not covered:
            return None
        out: FloatArray = r.reshape(t.shape + (6,))
        return out

    def evaluate(
        self, tt: FloatArray
    ) -> tuple[FloatArray, FloatArray | None, tuple[Any, ...]] | None:
        """The path's parameters (and covariance, None when every input is exact) at the
        validated times ``tt``, with the snapshots they were answered from (for :meth:`rate`);
        None when the kernel declines (see the module docstring)."""
        if tt.ndim == 0:
            got, snaps = self.evaluate_at(float(tt))
            if got is None:
                return None
            return (got[0], got[1], snaps) if type(got) is tuple else (got, None, snaps)
        flat = np.ascontiguousarray(tt.reshape(-1))
        with self._lock:
            self._follow()
            k = self._kernel
            snaps = self._snaps
            if self._with_cov:
                params, cov, covered = k.evaluate_many_cov(flat)
                if not covered:
                    return None
                return params.reshape(tt.shape + (4, 4)), cov.reshape(tt.shape + (6, 6)), snaps
            params, covered = k.evaluate_many(flat)
        if not covered:
            return None
        out: FloatArray = params.reshape(tt.shape + (4, 4))
        return out, None, snaps


def _constant(h: Hop) -> Relationship | None:
    """The single constant value of a constant hop (a plan's pre-composed run included)."""
    e: Any = h.edge
    v = e.source if hasattr(e, "source") else e.value
    return v if isinstance(v, Relationship) and v.shape == () else None


def bind(
    relation_type: type[Relationship],
    plan: tuple[Hop, ...],
    pairs: list[tuple[int, int, FloatArray]] | None,
    has_deps: bool,
) -> NativePath | None:
    """A :class:`NativePath` for ``plan`` (with its constant dependencies ``pairs``), or None
    when the kernel is off or cannot evaluate it exactly as the Python path does."""
    if not _enabled or relation_type is not Transform or not plan:
        return None
    if has_deps and pairs is None:
        return None  # time-varying dependencies, or an edge walked twice
    if all(h.edge.is_constant for h in plan):
        return None  # constants only: composed once in Python, nothing for a kernel to do
    assert _core is not None
    epoch = sample_epoch()  # first: the snapshots bound below are at least this new
    kernel = _core.TransformPath(len(plan))
    sampled: list[tuple[int, Any, Any, int, bool]] = []
    analytic = False
    with_cov = bool(pairs)
    for i, h in enumerate(plan):
        if h.edge.is_constant:
            v = _constant(h)
            if v is None:
                return None
            kernel.set_constant(i, v._params, not h.forward, v._rate if v._has_rate else None,
                                v._cov)
            with_cov = with_cov or v._cov is not None
            continue
        source: Any = h.edge.source
        spec = source._analytic()
        if spec is not None:
            if not _set_analytic(kernel, i, spec, not h.forward):
                return None
            with_cov = with_cov or spec[1]["cov"] is not None
            analytic = True
            continue
        view = source._samples()
        if view is None:
            return None
        buffer, interpolation = view
        if interpolation not in _CODES:
            return None
        code = _CODES[interpolation]
        snap = buffer.snapshot
        a = snap.arrays
        hermite = code & ~_core.POSE_COVARIANCE == _core.HERMITE
        if hermite and a.rate is None and snap.hi > snap.lo + 1:
            return None
        kernel.set_sampled(i, a.times, a.params, snap.lo, snap.hi, code, not h.forward, a.rate,
                           a.cov)
        with_cov = with_cov or a.cov is not None
        sampled.append((i, buffer, snap, code, not h.forward))
    if pairs:
        index = np.array([(i, j) for i, j, _ in pairs], dtype=np.int64)
        blocks = np.ascontiguousarray(np.stack([np.asarray(c, dtype=np.float64)
                                                for _, _, c in pairs]))
        if blocks.shape[1:] != (6, 6):
            return None
        kernel.set_dependencies(index, blocks)
    if not (sampled or analytic):
        return None  # constants only: composed once in Python, nothing for a kernel to do
    return NativePath(kernel, sampled, with_cov, epoch)


def _float64(a: Any) -> bool:
    """An array the kernel reads in place: float64 in the machine's byte order."""
    return isinstance(a, np.ndarray) and a.dtype == np.float64 and a.dtype.isnative


def _set_analytic(kernel: Any, k: int, spec: tuple[str, dict[str, Any]], inverted: bool) -> bool:
    """Bind hop ``k`` to an analytic timeline's description (``TimeSource._analytic``); False
    when the kernel cannot read its arrays in place (another dtype or byte order)."""
    kind, f = spec
    if kind == "chebyshev":
        vc = f["velocity_coefficients"]
        if not _float64(f["coefficients"]) or not (vc is None or _float64(vc)):
            return False
        kernel.set_chebyshev(k, f["coefficients"], vc, f["init"], f["intlen"], f["scale"],
                             f["rotation"], f["start"], f["end"], inverted, f["cov"])
    elif kind == "polynomial":
        if not _float64(f["coefficients"]):
            return False
        kernel.set_polynomial(k, f["coefficients"], f["epoch"], f["rotation"], f["start"],
                              f["end"], inverted, f["cov"])
    elif kind == "spin":
        kernel.set_spin(k, f["rotation_at_epoch"], f["angular_velocity"], f["epoch"],
                        f["translation"], f["start"], f["end"], inverted, f["cov"])
    else:
        return False
    return True


def bind_bound(bound: Any) -> NativePath | None:
    """:func:`bind` for a :class:`~gsv.derive._bound.BoundPath` (its plan and constant
    dependencies): the fast lane's default kernel binder."""
    return bind(bound.relation_type, bound.plan, bound.pairs, bound.has_deps)
