"""Derivations: a path through a graph, evaluated by composing its hops.

A :class:`Derivation` reads its graph only through :class:`gsv.graph.GraphView` (version key,
dependency table, the memo of checked joint covariances, the ``cache`` switch); evaluation is
:func:`evaluate_hops` over a compiled plan (:mod:`._plan`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .._arrays import BoolArray, FloatArray
from ..errors import (
    ArgumentTypeError,
    BatchShapeError,
    TimelineRangeError,
    TimeRequiredError,
    UnknownEdgeError,
)
from ..graph import DependencyTable, GraphView, Hop
from ..relations import Relationship
from ..timelines import as_times
from . import _plan
from ._budget import Budget, compute_budget
from ._compose import evaluate_hops
from ._covariance import check_method, data_versions, uniform_covariances
from ._sampling import in_context, latest_common_time

__all__ = ["Accept", "Derivation", "Utility", "across_times", "budget", "check_derivation"]


class Derivation:
    """A path between two nodes of a GSV, and the derived relationship along it at a time.

    ``hops`` are the edges walked (each forward, or backward = inverted), ``path`` the nodes,
    ``value`` the derived relationship at ``t`` with its covariance. ``evaluate(t)`` re-evaluates
    the same path at another time (float or array) without searching the graph again.
    """

    __slots__ = (
        "_plan",
        "_predicted",
        "_value",
        "frm",
        "gsv",
        "hops",
        "stamps",
        "t",
        "to",
        "utility",
    )

    def __init__(
        self,
        gsv: GraphView,
        frm: str,
        to: str,
        hops: tuple[Hop, ...],
        t: Any,
        stamps: tuple[float | None, ...] | None = None,
    ) -> None:
        self.gsv = gsv
        self.frm = frm
        self.to = to
        self.hops = hops
        self.t = t
        #: per-hop times when each edge was evaluated at its own time (latest-data queries)
        self.stamps = stamps
        self.utility: float | None = None
        #: (version key, plan), published as one tuple so concurrent readers never pair a
        #: plan with another version's key; None before the first evaluation
        self._plan: tuple[Any, tuple[Hop, ...]] | None = None
        try:
            self._value, self._predicted = self._eval(t, stamps)
        except TimelineRangeError as exc:
            raise in_context(exc, frm, to) from None

    def _eval(
        self,
        t: Any,
        stamps: tuple[float | None, ...] | None = None,
        method: str = "first",
        samples: int = 100_000,
        seed: Any = None,
    ) -> tuple[Relationship, BoolArray | bool]:
        if method != "first":
            check_method(method, samples, seed)
        gsv = self.gsv
        # the version first (an implicit graph reading it releases the edges of an older
        # provider, checked next), then the table: a plan compiled from a newer table under an
        # older version is merely rebuilt next time, never a stale plan kept under a newer one
        version = gsv._version_key()
        for h in self.hops:
            if h.edge.gsv is None:
                raise UnknownEdgeError(
                    f"derivation {self.frm!r}→{self.to!r} uses edge {h.edge.label()}, which was "
                    "removed from its GSV; query the GSV again for a new derivation"
                )
        if t is not None:
            t = as_times(t, f"derivation {self.frm!r}→{self.to!r}")
        masks: list[BoolArray] = []
        table = gsv._dependency_table()
        constant = False
        validate = False
        memo: Any = None
        if table:  # the joint covariance needs checking only where dependencies exist
            key = tuple(h.edge.id for h in self.hops)
            steady = all(isinstance(v, np.ndarray) for v in table.values())
            constant = steady and all(h.edge.is_constant for h in self.hops)
            if constant:
                validate = gsv._joint_checked.get(key) != version
            elif steady and stamps is None:
                # one covariance per edge at every time: the check holds until the version or
                # the edges' data change (their versions read first)
                memo = (version, data_versions(self.hops))
                validate = gsv._joint_checked.get(key) != memo
                if validate and not uniform_covariances(self.hops):
                    memo = None
            else:
                validate = True
        if method == "first" and stamps is None:
            plan = self._compiled(table, version)
            if t is not None and t.size > _plan.CHUNK:
                value = _plan.evaluate_chunked(gsv.relation_type, plan, t, table, masks,
                                               validate)
            else:
                value = evaluate_hops(gsv.relation_type, plan, t, table, masks, None,
                                      "first", samples, seed, validate)
        elif (method == "fourth" and stamps is None and t is not None
              and t.size > _plan.FOURTH_CHUNK):
            # compounded hop by hop as without chunks (not over the plan's pre-composed
            # constant runs, whose covariance is first order), in chunks
            value = _plan.evaluate_chunked(gsv.relation_type, self.hops, t, table, masks,
                                           validate, "fourth")
        else:
            value = evaluate_hops(
                gsv.relation_type, self.hops, t, table, masks, stamps,
                method, samples, seed, validate,
            )
        if validate and (constant or memo is not None):
            if len(gsv._joint_checked) > 4096:
                gsv._joint_checked.clear()
            gsv._joint_checked[key] = version if constant else memo
        if not masks:
            return value, False
        out = np.zeros(np.shape(t), dtype=bool)
        for m in masks:
            out = out | m
        return value, out

    @property
    def is_valid(self) -> bool:
        """True while every edge of the path is still in its GSV. Changes elsewhere in the graph
        (other edges, nodes, constituents) and new values of the path's own state variables
        never invalidate a derivation: it reads its edges' sources live at every evaluation."""
        self.gsv._version_key()  # (an implicit graph releases edges of an older provider)
        return all(h.edge.gsv is not None for h in self.hops)

    def _compiled(self, table: DependencyTable, key: Any) -> tuple[Hop, ...]:
        """The evaluation plan: runs of consecutive constant edges that no dependency touches are
        pre-composed once (with their covariance) into one factor; other hops stay live. Rebuilt
        when the GSV's version changes (a dependency may have been set on a run's edge)."""
        if not self.gsv.cache:
            return self.hops
        state = self._plan
        if state is not None and state[0] == key:
            return state[1]
        if state is None:
            # the first evaluation (at the query) runs the hops as they are; the plan pays off
            # from the second one on
            self._plan = (("first", key), self.hops)
            return self.hops
        compiled = _plan.compile_plan(self.gsv.relation_type, self.hops, table)
        self._plan = (key, compiled)
        return compiled

    @property
    def predicted(self) -> BoolArray | bool:
        """Where the value at the query time came from a prediction (beyond an estimate
        history) on some edge of the path; False when nowhere."""
        return self._predicted

    @property
    def value(self) -> Relationship:
        """The derived relationship ``R_frm_to`` at the query time ``t``."""
        return self._value

    @property
    def path(self) -> tuple[str, ...]:
        """The nodes visited, ``frm`` first and ``to`` last."""
        return (self.frm, *(h.end for h in self.hops))

    @property
    def edges(self) -> tuple[Any, ...]:
        return tuple(h.edge for h in self.hops)

    @property
    def gsvs(self) -> tuple[str, ...]:
        """Names of the basis GSVs each hop's edge came from."""
        return tuple(h.edge.gsv_name for h in self.hops)

    def __len__(self) -> int:
        return len(self.hops)

    def evaluate(
        self,
        t: Any = None,
        *,
        method: str = "first",
        samples: int = 100_000,
        seed: Any = None,
    ) -> Relationship:
        """The derived relationship along the same path at ``t`` (float or array of times;
        a time is always passed: ``d.evaluate(d.t, ...)`` at the query's own).

        ``method`` chooses the covariance propagation: ``"first"`` (default, first order with
        dependencies), ``"fourth"`` (Barfoot's fourth-order SE(3) compounding, independent edges)
        or ``"monte_carlo"`` (``samples`` draws of the edges' joint distribution, ``seed``).

        An array of times of shape ``S`` gives a value of batch shape ``S`` (also on a path of
        constant edges); a scalar time gives ``()``. Arguments are checked first
        (:class:`~gsv.InvalidArgumentError`, :class:`~gsv.ArgumentTypeError`); a fourth-order
        covariance too far from positive semi-definite raises :class:`~gsv.CovarianceError`;
        a result that is not finite without unknown inputs to explain it raises
        :class:`~gsv.NonFiniteError`."""
        try:
            return self._eval(t, self.stamps if t is None else None, method, samples, seed)[0]
        except TimelineRangeError as exc:
            raise in_context(exc, self.frm, self.to) from None
        except TimeRequiredError as exc:
            if t is None and self.t is not None:  # say how to evaluate at the query's time
                raise TimeRequiredError(
                    f"{exc}; this derivation was made at t={_show_t(self.t)}: "
                    "d.evaluate(d.t, ...) evaluates it there") from None
            raise

    def budget(self, t: Any = None) -> Budget:
        """The uncertainty budget: each edge's and each dependency's share of the derived
        covariance at ``t`` (default: the query time). See :func:`gsv.budget`."""
        return compute_budget(self, t)

    def latest_common_time(self) -> float | None:
        """The latest time at which every edge of the path has data (tf2's ``Time(0)``);
        None for a path of constant edges. Raises TimelineRangeError if the edges' coverages
        do not overlap."""
        return latest_common_time(self.hops)

    def __repr__(self) -> str:
        hops = ", ".join(repr(h) for h in self.hops) or "identity"
        u = "" if self.utility is None else f", utility={self.utility:.6g}"
        return f"Derivation({' → '.join(map(str, self.path))}: {hops}{u})"


#: ``utility(d)``: a number (higher is better), or with ``per_time=True`` one per time
Utility = Callable[[Derivation], float | FloatArray]
#: ``accept(d)``: a bool, or with ``per_time=True`` one per time
Accept = Callable[[Derivation], bool | BoolArray]


def across_times(
    first: Derivation, t_first: Any, second: Derivation, t_second: Any
) -> Relationship:
    """``first`` (ending where ``second`` starts) at ``t_first`` composed with ``second`` at
    ``t_second``, as one walk with per-hop times: shared edges and dependencies between the two
    halves are accounted for (see :func:`_path_dependencies` for the rule across times)."""
    try:
        np.broadcast_shapes(np.shape(t_first), np.shape(t_second))
    except ValueError:
        raise BatchShapeError(
            f"time travel: the two times must broadcast together; got shapes "
            f"{np.shape(t_first)} and {np.shape(t_second)}"
        ) from None
    gsv = first.gsv
    hops = first.hops + second.hops
    for h in hops:
        if h.edge.gsv is None:
            raise UnknownEdgeError(
                f"edge {h.edge.label()} was removed from its GSV during the query"
            )
    times = (t_first,) * len(first.hops) + (t_second,) * len(second.hops)
    table = gsv._dependency_table()
    value = evaluate_hops(gsv.relation_type, hops, None, table, None, times,
                          validate_joint=bool(table))
    # the batch of both times, also when one half (or both) is the identity
    target = tuple(np.broadcast_shapes(value.shape, np.shape(t_first), np.shape(t_second)))
    return value if value.shape == target else value.broadcast_to(target)




def check_derivation(d: Any, what: str) -> None:
    """``d`` must be a Derivation (ArgumentTypeError naming ``what`` otherwise)."""
    if not isinstance(d, Derivation):
        raise ArgumentTypeError(
            f"{what} takes Derivations (from g.derivation or g.derivations); got "
            f"{type(d).__name__}"
        )


def budget(d: Derivation, t: Any = None) -> Budget:
    """The uncertainty budget of a derivation at ``t`` (default: its query time): the derived
    covariance split into one term per edge and one per dependency, largest first; the terms
    add up to the derived covariance. ``str()`` prints them in the type's units."""
    check_derivation(d, "budget")
    return compute_budget(d, t)


def _show_t(t: Any) -> str:
    """A query time for a message: the number, or a batch's shape and first time."""
    arr = np.asarray(t)
    if arr.ndim == 0:
        return f"{float(arr)!r}"
    return f"{arr.size} times from {float(arr.reshape(-1)[0])!r}" if arr.size else "no times"
