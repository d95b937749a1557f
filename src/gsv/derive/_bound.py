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
evaluation reads the edges' sources live; a compiled kernel bound to sample arrays compares the
edges' data versions (:meth:`BoundPath.data_versions`) before it answers.

:func:`evaluate_bound` is the one place a compiled kernel plugs in (``BoundPath.native``, made
by :data:`NATIVE_BINDER`); the Python evaluation (:func:`python_value`) is the default and the
fallback whenever the kernel cannot answer.
"""

from __future__ import annotations

from collections.abc import Callable
from operator import attrgetter
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..graph import DependencyTable, GraphView, Hop
from ..relations import LinkCore, Relationship, RelationshipCore, TraversabilityCore
from ._compose import evaluate_hops
from ._covariance import path_dependencies, uniform_covariances
from ._plan import CHUNK, compile_plan, evaluate_chunked

__all__ = [
    "NATIVE_BINDER",
    "BoundPath",
    "evaluate_bound",
    "python_value",
    "ranks_by_builtin_default",
]

#: How many bound paths a GSV keeps (all of them are forgotten when it is full: they are
#: rebuilt on the next query of their pair).
BOUND_PATHS = 4096

#: The default utilities that cannot fail (no CallbackError is possible): with one candidate,
#: scoring it changes nothing, so the fast lane skips it.
_BUILTIN_UTILITIES = frozenset({
    RelationshipCore.default_utility,
    LinkCore.default_utility,
    TraversabilityCore.default_utility,
})

#: ``NATIVE_BINDER(bound)`` -> an object with ``evaluate(tt) -> params | None`` (a compiled
#: kernel for this path), or None when the kernel does not support it. None: no kernel. A
#: kernel answers only where the Python evaluation would give a known value without covariance
#: whose rate is tracked (every hop covers ``tt`` from its samples: no prediction, no
#: extrapolation); everywhere else it returns None and the Python evaluation answers.
NATIVE_BINDER: Callable[[BoundPath], Any] | None = None


_VERSION = attrgetter("version")


def ranks_by_builtin_default(rt: type[Relationship]) -> bool:
    """True when ``rt``'s default utility is one of gsv's own (which never raise)."""
    return type(rt.core).default_utility in _BUILTIN_UTILITIES


class BoundPath:
    """The only candidate path of ``frm`` → ``to`` at one version of a graph (see the module
    docstring). Immutable once made, except for the memo of its joint-covariance check and its
    kernel binding, each replaced whole."""

    __slots__ = (
        "constant",
        "frm",
        "has_deps",
        "hops",
        "joint_key",
        "joint_ok",
        "native",
        "native_versions",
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
        #: and every hop constant: the joint check, once passed, holds for this version
        self.constant = self.steady and all(h.edge.is_constant for h in hops)
        #: the plan's dependencies, found once when they are constant and join distinct edges
        #: (an edge walked twice pairs with its own covariance at the query time)
        ids = [h.edge.id for h in self.plan]
        self.pairs = (path_dependencies(self.plan, table)
                      if self.steady and len(set(ids)) == len(ids) else None)
        #: the sources of the time-varying hops, whose data versions a kernel compares
        self.timed: tuple[Any, ...] = tuple(
            h.edge.source for h in hops if not h.edge.is_constant
        )
        #: where those sources keep their versions as plain attributes (None: not all do)
        holders = tuple(s._version_holder() for s in self.timed)
        self.versioned = None if any(h is None for h in holders) else holders
        self.joint_ok = False
        #: the data versions under which the joint check passed, when the time-varying hops
        #: answer with one covariance at every time (it then holds until they change)
        self.joint_key: tuple[int, ...] | None = None
        #: the compiled kernel of this path (made by NATIVE_BINDER) and the data versions it
        #: was bound at
        self.native: Any = None
        self.native_versions: tuple[int, ...] | None = None
        if NATIVE_BINDER is not None:
            self.native_versions = self.data_versions()
            self.native = NATIVE_BINDER(self)

    def data_versions(self) -> tuple[int, ...]:
        """The data version of each time-varying hop's source: what a kernel bound to the
        edges' sample arrays compares before answering."""
        if self.versioned is not None:
            return tuple(map(_VERSION, self.versioned))
        return tuple(s.version for s in self.timed)

    def __repr__(self) -> str:
        return f"BoundPath({' → '.join((self.frm, *(h.end for h in self.hops)))})"


def evaluate_bound(bound: BoundPath, tt: FloatArray) -> Relationship:
    """``R_frm_to`` at the checked times ``tt`` along a bound path: THE plug-in point of a
    compiled kernel. The kernel answers when it is bound, its edges' data did not change since
    it was bound, and it returns parameters (None: it cannot, e.g. a hop does not cover ``tt``);
    otherwise the Python evaluation answers (also with the errors of a derivation)."""
    native = bound.native
    if native is not None and bound.native_versions == bound.data_versions():
        params = native.evaluate(tt)
        if params is not None:
            return _wrap_native(bound, params, tt)
    return python_value(bound, tt)


def python_value(bound: BoundPath, tt: FloatArray) -> Relationship:
    """The Python evaluation of a bound path at the checked times ``tt``: that of
    :meth:`Derivation.evaluate` (the same functions, the same joint-covariance checks)."""
    validate = bound.has_deps and not bound.joint_ok
    key = None
    if validate and bound.steady:
        key = bound.data_versions()  # first: the covariances checked are at least these
        if key == bound.joint_key:
            validate = False
        elif not uniform_covariances(bound.hops):
            key = None
    rt = bound.relation_type
    if tt.size > CHUNK:
        value = evaluate_chunked(rt, bound.plan, tt, bound.table, [], validate)
    else:
        value = evaluate_hops(rt, bound.plan, tt, bound.table, None, None, "first", 100_000,
                              None, validate, bound.pairs)
    if validate and bound.constant:
        bound.joint_ok = True
    elif validate and key is not None:
        bound.joint_key = key
    return value


def _wrap_native(bound: BoundPath, params: FloatArray, tt: FloatArray) -> Relationship:
    """A kernel's parameters as a value (trusted: no re-validation); its rate, when read,
    comes from the Python evaluation."""
    def rate() -> FloatArray:
        r = python_value(bound, tt)._rate
        if r is None:  # pragma: no cover - a kernel binds only paths that track rates
            return np.zeros(tt.shape + (bound.relation_type.dof,))
        return r

    out: Relationship = bound.relation_type.core.new(params, None, True, rate)
    return out
