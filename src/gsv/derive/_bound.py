"""Bound paths: the fast lane of a query that has exactly one candidate path.

``g.relationship(frm, to, t)`` without ``accept``, ``utility``, search hints, ``per_time`` or
another covariance ``method``, ranked by a built-in default utility, has nothing to arbitrate
when the pair has one candidate path: arbitration would return that path's value at ``t`` (and
re-raise its :class:`~gsv.TimelineRangeError` when a hop has no value at ``t``). The fast lane
gives exactly that, without building a :class:`~gsv.derive.Derivation`, scoring it or writing
an explanation log nobody reads.

A :class:`BoundPath` holds that one path for one version of its graph: the hops, the compiled
plan (pre-composed constant runs), the dependency table of that version, the message prefix of
its time checks, and whether its joint covariance was checked. The graph's version key (an
integer for a basis GSV) is compared once per query: any topology or dependency change makes a
new bound path on the next query. New samples on the path's edges need nothing: the Python
evaluation reads the edges' sources live, and a compiled kernel bound to their sample arrays
follows their buffers itself (:mod:`gsv.derive._native`).

:func:`evaluate_bound` is the one place a compiled kernel plugs in (``BoundPath.native``, made
by :data:`NATIVE_BINDER`); the Python evaluation (:func:`python_value`) is the default and the
fallback whenever the kernel cannot answer.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from operator import attrgetter
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import GSVError, TimelineRangeError
from ..graph import DependencyTable, GraphView, Hop
from ..relations import LinkCore, Relationship, RelationshipCore, TraversabilityCore
from ..timelines import as_times
from ._compose import evaluate_hops
from ._covariance import (
    check_joint,
    correlated,
    negative_variances,
    path_dependencies,
    uniform_covariances,
)
from ._native import bind_bound, native_enabled
from ._plan import CHUNK, compile_plan, evaluate_chunked
from ._sampling import in_context, sample_hops

__all__ = [
    "NATIVE_BINDER",
    "BoundPath",
    "evaluate_bound",
    "evaluate_bound_at",
    "fixed_value",
    "python_value",
    "ranks_by_builtin_default",
]

#: How many bound paths a GSV keeps (when it is full, an eighth of them, drawn at random, are
#: forgotten: they are rebuilt on the next query of their pair).
BOUND_PATHS = 16384

#: The default utilities that cannot fail (no CallbackError is possible): with one candidate,
#: scoring it changes nothing, so the fast lane skips it.
_BUILTIN_UTILITIES = frozenset({
    RelationshipCore.default_utility,
    LinkCore.default_utility,
    TraversabilityCore.default_utility,
})

#: ``NATIVE_BINDER(bound)`` -> the compiled kernel of a bound path (an object with ``evaluate(tt)
#: -> (params, covariance or None, token) | None``, ``evaluate_at(t) -> (params | (params,
#: covariance) | None, token)`` for a time given as a Python float, and ``rate(t, token) -> rate |
#: None`` for a value's deferred rate, from the data the token names: that the value was computed
#: from), or None when the kernel cannot evaluate that path exactly as the Python evaluation does.
#: A kernel follows its edges' new samples itself, and answers only where the Python evaluation
#: would give a known, finite value from every hop's samples (no prediction, no extrapolation);
#: everywhere else it returns None and the Python evaluation answers. Default:
#: :func:`gsv.derive._native.bind_bound` (the ``gsv._core`` kernel); None: no kernel.
NATIVE_BINDER: Callable[[BoundPath], Any] | None = bind_bound


_VERSION = attrgetter("version")


def ranks_by_builtin_default(rt: type[Relationship]) -> bool:
    """True when ``rt``'s default utility is one of gsv's own (which never raise)."""
    return type(rt.core).default_utility in _BUILTIN_UTILITIES


class BoundPath:
    """The only candidate path of ``frm`` → ``to`` at one version of a graph (see the module
    docstring). Immutable once made, except for the memo of its joint-covariance check and its
    kernel binding, each replaced whole."""

    __slots__ = (
        "all_constant",
        "checked",
        "constant",
        "fixed",
        "frm",
        "has_deps",
        "hops",
        "joint_key",
        "joint_ok",
        "native",
        "pairs",
        "plan",
        "relation_type",
        "steady",
        "table",
        "timed",
        "to",
        "version",
        "versioned",
        "what",
    )

    def __init__(
        self,
        view: GraphView,
        frm: str,
        to: str,
        hops: tuple[Hop, ...],
        version: Any,
        table: DependencyTable,
    ) -> None:
        self.frm = frm
        self.to = to
        self.hops = hops
        self.version = version
        self.table = table
        self.relation_type = view.relation_type
        self.plan = compile_plan(view.relation_type, hops, table) if view.cache else hops
        #: the prefix of time-check messages (that of a derivation's evaluation)
        self.what = f"derivation {frm!r}→{to!r}"
        self.has_deps = bool(table)
        #: every dependency constant: the path's joint covariance depends on the time only
        #: through its edges' covariances
        self.steady = all(isinstance(v, np.ndarray) for v in table.values())
        #: the plan's dependencies, found once when they are constant and join distinct edges
        #: (an edge walked twice pairs with its own covariance at the query time)
        ids = [h.edge.id for h in self.plan]
        self.pairs = (path_dependencies(self.plan, table)
                      if self.steady and len(set(ids)) == len(ids) else None)
        #: the hops whose covariances the joint check examines (those a dependency joins)
        checked = correlated(self.plan, self.pairs) if self.pairs is not None else hops
        #: and every one of them constant: the joint check, once passed, holds for this version
        self.constant = self.steady and all(h.edge.is_constant for h in checked)
        self.checked = checked
        #: the sources of the time-varying hops among them, whose data versions key the memo
        self.timed: tuple[Any, ...] = tuple(
            h.edge.source for h in checked if not h.edge.is_constant
        )
        #: where those sources keep their versions as plain attributes (None: not all do)
        holders = tuple(s._version_holder() for s in self.timed)
        self.versioned = None if any(h is None for h in holders) else holders
        self.joint_ok = False
        #: every hop constant: the path has one value, computed once (``fixed``) for a query
        #: without a time
        self.all_constant = all(h.edge.is_constant for h in self.plan)
        self.fixed: Relationship | None = None
        #: the data versions under which the joint check passed, when the time-varying hops
        #: answer with one covariance at every time (it then holds until they change)
        self.joint_key: tuple[int, ...] | None = None
        #: the compiled kernel of this path (made by NATIVE_BINDER; None: Python answers)
        self.native: Any = None
        if NATIVE_BINDER is not None and native_enabled():
            self.native = NATIVE_BINDER(self)

    def data_versions(self) -> tuple[int, ...]:
        """The data version of each time-varying source among the hops the joint check
        examines: the key of its memo."""
        if self.versioned is not None:
            return tuple(map(_VERSION, self.versioned))
        return tuple(s.version for s in self.timed)

    def __repr__(self) -> str:
        return f"BoundPath({' → '.join(map(str, (self.frm, *(h.end for h in self.hops))))})"


def evaluate_bound(bound: BoundPath, tt: FloatArray) -> Relationship:
    """``R_frm_to`` at the checked times ``tt`` along a bound path: THE plug-in point of a
    compiled kernel. The kernel answers when :func:`_kernel` allows it and it returns a value
    (None: it cannot, e.g. a hop does not cover ``tt``); otherwise the Python evaluation answers
    (also with the errors of a derivation)."""
    native = _kernel(bound, tt)
    if native is not None:
        got = native.evaluate(tt)
        if got is not None and bound.has_deps and negative_variances(got[1]) is not None:
            got = None  # a time the joint check did not examine: the Python evaluation's error
        if got is not None:
            return _wrap_native(bound, native, got[0], got[1], tt, got[2])
    return python_value(bound, tt)


def evaluate_bound_at(bound: BoundPath, t: float) -> Relationship:
    """:func:`evaluate_bound` at one time given as a Python float: the kernel takes the float
    itself (no array is made unless the Python evaluation answers or the rate is read)."""
    if bound.all_constant:
        # every hop constant: the path has one value at every time (a sensor-to-sensor lookup
        # through static frames), computed once (a time is still checked as a derivation
        # checks it)
        if not math.isfinite(t):
            as_times(t, bound.what)  # its error
        return fixed_value(bound)
    native = bound.native
    if native is not None and native_enabled() and (
            not bound.has_deps or _joint_known(bound) or _joint_at(bound, t)):
        # the parameters, (parameters, covariance), or None; and the snapshots read
        got, snaps = native.evaluate_at(t)
        if got is not None:
            if type(got) is tuple:
                return _wrap_native(bound, native, got[0], got[1], t, snaps)
            return _wrap_native(bound, native, got, None, t, snaps)
    return python_value(bound, as_times(t, bound.what))


def fixed_value(bound: BoundPath) -> Relationship:
    """The one value of a path of constants, composed on first use and kept with the bound
    path (for this version of the graph)."""
    if bound.fixed is None:
        bound.fixed = python_value(bound, None)
    return bound.fixed


def _kernel(bound: BoundPath, tt: FloatArray) -> Any:
    """The path's kernel when it may answer at ``tt``: the path has one, it is switched on, and
    the path's joint covariance was checked for the edges' current data (the memo the Python
    evaluation keeps; it checks first) or at these times (:func:`_joint_at`). None otherwise."""
    native = bound.native
    if native is None or not native_enabled():
        return None
    if bound.has_deps and not _joint_known(bound) and not _joint_at(bound, tt):
        return None
    return native


def _joint_at(bound: BoundPath, t: Any) -> bool:
    """The joint-covariance check of a path whose dependencies are constant but whose
    correlated hops answer with covariances that vary from sample to sample (so no memo can
    hold it), made at the query times alone: only those hops sampled, and ``check_joint`` run
    on them as the Python evaluation runs it (its CovarianceError, when it fails). True when it
    passed: the kernel may answer (a path of five correlated hops: 1.8 ms of Python evaluation
    per query before). False where it does not apply (the memo will, or a hop has no value at
    ``t``: the Python evaluation then answers, with its errors)."""
    pairs = bound.pairs
    if not pairs or bound.constant or uniform_covariances(bound.checked):
        return False
    plan = bound.plan
    keep = sorted({i for i, _, _ in pairs} | {j for _, j, _ in pairs})
    stored: list[Any] = [None] * len(plan)
    try:
        if np.ndim(t) == 0:  # one time: each hop's interpolated covariance alone
            tt = np.asarray(t, dtype=np.float64)
            dof = bound.relation_type.dof
            for k in keep:
                edge = plan[k].edge
                get = None if edge.is_constant else getattr(edge.source, "_linear_parts", None)
                parts = None if get is None else get(tt)
                if parts is None:
                    stored[k] = edge.sample(tt)[0]
                else:
                    stored[k] = _Covariance(np.zeros((dof, dof)) if parts[5] is None
                                            else parts[5])
        else:
            sampled = sample_hops(bound.relation_type, tuple(plan[k] for k in keep), t, None,
                                  None)
            for k, v in zip(keep, sampled, strict=True):
                stored[k] = v
    except GSVError:
        return False
    check_joint(bound.relation_type, plan, stored, pairs)
    return True


class _Covariance:
    """What the joint check reads of one hop's value at one time: its covariance."""

    __slots__ = ("covariance",)
    shape: tuple[int, ...] = ()

    def __init__(self, covariance: FloatArray) -> None:
        self.covariance = covariance


def _joint_known(bound: BoundPath) -> bool:
    """The path's joint covariance was checked for the edges' current data."""
    return bound.joint_ok or (bound.joint_key is not None
                              and bound.joint_key == bound.data_versions())


def python_value(bound: BoundPath, tt: FloatArray | None) -> Relationship:
    """The Python evaluation of a bound path at the checked times ``tt`` (None: a path of
    constants, queried without a time): that of :meth:`Derivation.evaluate` (the same
    functions, the same joint-covariance checks)."""
    validate = bound.has_deps and not bound.joint_ok
    key = None
    if validate and bound.steady:
        key = bound.data_versions()  # first: the covariances checked are at least these
        if key == bound.joint_key:
            validate = False
        elif not uniform_covariances(bound.checked):
            key = None
    rt = bound.relation_type
    try:
        if tt is not None and tt.size > CHUNK:
            value = evaluate_chunked(rt, bound.plan, tt, bound.table, [], validate)
        else:
            value = evaluate_hops(rt, bound.plan, tt, bound.table, None, None, "first",
                                  100_000, None, validate, bound.pairs)
    except TimelineRangeError as exc:
        raise in_context(exc, bound.frm, bound.to) from None
    if validate and bound.constant:
        bound.joint_ok = True
    elif validate and key is not None:
        bound.joint_key = key
    return value


def _wrap_native(
    bound: BoundPath, native: Any, params: FloatArray, cov: FloatArray | None,
    tt: FloatArray | float, snaps: tuple[Any, ...],
) -> Relationship:
    """A kernel's parameters and covariance as a value (trusted: no re-validation); its rate,
    when read, comes from the kernel, from the snapshots ``snaps`` the value was computed from
    (so a sample replaced or added after the query changes neither), or from the Python
    evaluation of the same times where the kernel then declines (a non-finite rate: a kernel
    binds paths with a sampled hop, whose Python evaluation always tracks the rate)."""
    def rate() -> FloatArray:
        got = native.rate(tt, snaps)
        if got is not None:
            return got  # type: ignore[no-any-return]
        r = python_value(bound, as_times(tt, bound.what))._rate
        assert r is not None  # a sampled hop's value always carries its rate
        return r

    out: Relationship = bound.relation_type.core.new(params, cov, True, rate)
    return out
