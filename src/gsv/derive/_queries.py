"""The query methods every GSV offers: relationship, derivations, latest data, time travel,
expressing quantities in other frames.

:class:`DerivationQueries` is a mixin assembled with a graph structure into the public classes
(:mod:`gsv.api`); it reads the structure only through :class:`gsv.graph.GraphView`. Path lists
and constant results are cached per node pair in bounded LRU caches (``CACHE_SIZE`` entries
each), keyed by the graph's version, so they never go stale; values are evaluated at every
query. A plain ``relationship(frm, to, t)`` whose pair has one candidate path takes the fast
lane: the path bound once per graph version (:mod:`._bound`), evaluated without arbitration,
with the same answers and errors.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable, Iterable
from typing import Any, Generic, TypeVar, cast

import numpy as np

from ..errors import (
    ArgumentTypeError,
    InvalidArgumentError,
    InvalidRelationshipError,
    NoAcceptableDerivationError,
    NoPathError,
    TimelineRangeError,
    TimeRequiredError,
    UnknownNodeError,
)
from ..graph import GraphView, Hop, LRUCache, count, node_arg, show
from ..relations import (
    Point,
    Relationship,
    Tensor,
    Transform,
    Twist,
    Vector,
    Wrench,
    check_quantity,
    express,
)
from ..search import (
    DEFAULT_MAX_PATHS,
    DEFAULT_SEARCH_BUDGET,
    PartialPath,
    PathCache,
    candidate_paths,
    check_hint_names,
    hinted_paths,
    nonempty,
)
from ..timelines import as_times
from ._arbitration import (
    Derivations,
    arbitrate,
    copy_derivations,
    per_time,
    retrying,
    routes_by_utility,
    unhinted,
)
from ._bound import (
    BOUND_PATHS,
    BoundPath,
    evaluate_bound,
    evaluate_bound_at,
    fixed_value,
    ranks_by_builtin_default,
)
from ._covariance import check_method
from ._derivation import Accept, Derivation, Utility, across_times
from ._sampling import edge_span, latest_common_time
from ._utility import mean_utility

#: a Point, Vector, Tensor, Twist or Wrench: express gives the same kind back
Q = TypeVar("Q", Point, Vector, Tensor, Twist, Wrench)
#: the relationship type of the GSV: what its queries give (``BasisGSV("arm", Transform)``
#: answers Transforms, for type checkers too)
R = TypeVar("R", bound=Relationship)

__all__ = ["DerivationQueries"]


class DerivationQueries(Generic[R]):
    """Derivation queries over a graph (a mixin: ``self`` provides :class:`GraphView`); ``R``,
    the graph's relationship type, is what ``relationship`` gives."""

    def _init_queries(self) -> None:
        self._path_cache: PathCache = LRUCache()
        #: joint covariances of constant paths already checked, keyed by edge ids -> version
        self._joint_checked: LRUCache[tuple[int, ...], Any] = LRUCache()
        self._result_cache: LRUCache[tuple[str, str, int, int, int], tuple[Any, Derivations]]
        self._result_cache = LRUCache()
        #: (frm, to, max_paths) -> the pair's only candidate path, bound (the fast lane)
        self._bound_paths: dict[tuple[Any, Any, int], BoundPath] = {}
        #: set False to bypass every cache (path lists, results, compiled plans), for testing
        self.cache = True

    def _view(self) -> GraphView:
        view: GraphView = self  # type: ignore[assignment]
        return view

    def _paths_cache(self) -> PathCache | None:
        return self._path_cache if self.cache else None

    # ------------------------------------------------------------------ queries
    def relationship(
        self,
        frm: str,
        to: str,
        t: Any = None,
        accept: Accept | None = None,
        utility: Utility | None = None,
        *,
        max_paths: int = DEFAULT_MAX_PATHS,
        per_time: bool = False,
        method: str = "first",
        samples: int = 100_000,
        seed: Any = None,
        **hints: Any,
    ) -> R:
        """``R_frm_to`` at ``t`` along the best derivation (see :meth:`derivations`).

        For an array of times, by default one derivation serves all the times (it must have data
        at every one; its utility is averaged over them). With ``per_time=True`` the choice is
        made at each time among the derivations with data there, and the values are merged; then
        ``accept`` and ``utility`` may return one value per time (a bool or number, or an array
        of the batch shape), and the default utility is the type's ``default_utility`` per time.

        ``method`` (``"first"``, ``"fourth"``, ``"monte_carlo"``) recomputes the chosen
        derivation's covariance (see :meth:`Derivation.evaluate`); arbitration itself uses the
        first-order covariance. An empty array of times gives a value of batch shape ``(0,)``.
        """
        plain = (accept is None and utility is None and not hints and method == "first"
                 and per_time is False and self.cache and type(max_paths) is int)
        if plain and t is not None:
            # the fast lane: the pair's only candidate path, bound at this version (only valid
            # arguments were bound); the time is checked once, as a derivation checks it
            try:
                bound = self._bound_paths.get((frm, to, max_paths))
            except TypeError:  # unhashable: refused below
                bound = None
            if bound is not None and bound.version == self._view()._version_key():
                if type(t) is float:  # checked by the kernel or, when it declines, by as_times
                    return evaluate_bound_at(bound, t)  # type: ignore[return-value]
                if type(t) is np.float64:  # a time read from an array: the same, as a float
                    return evaluate_bound_at(bound, float(t))  # type: ignore[return-value]
                return evaluate_bound(bound, as_times(t, bound.what))  # type: ignore[return-value]
        elif plain:
            # the cached answer of an all-constant query (only valid arguments were cached)
            try:
                hit = self._result_cache.get((frm, to, 1, max_paths, DEFAULT_SEARCH_BUDGET))
            except TypeError:  # unhashable: refused below
                hit = None
            if hit is not None and hit[0] == self._view()._version_key():
                return hit[1][0].value  # type: ignore[return-value]
            # the value of the pair's only candidate path, all constant, bound at this version
            try:
                bound = self._bound_paths.get((frm, to, max_paths))
            except TypeError:  # unhashable: refused below
                bound = None
            if (bound is not None and bound.fixed is not None
                    and bound.version == self._view()._version_key()):
                return bound.fixed  # type: ignore[return-value]
        node_arg(frm, "frm")
        node_arg(to, "to")
        check_hint_names(hints, "relationship")
        max_paths = count(max_paths, "max_paths", "how many candidate paths to try")
        check_method(method, samples, seed)
        if not isinstance(per_time, bool | np.bool_):
            raise ArgumentTypeError(f"per_time must be True or False; got {show(per_time)}")
        if per_time:
            if method != "first":
                raise InvalidArgumentError(
                    "per_time=True arbitrates with first-order covariances and merges the "
                    f"chosen values; it cannot recompute them with method={method!r}. Use "
                    "method='first', or choose one derivation (per_time=False)"
                )
            if t is not None and np.ndim(t) > 0:
                return self._per_time(frm, to, t, accept, utility, max_paths, hints)  # type: ignore[return-value]
        if plain and frm != to:
            bound = self._bind(frm, to, max_paths)
            if bound is not None and t is not None:
                return evaluate_bound(bound, as_times(t, bound.what))  # type: ignore[return-value]
            if bound is not None and bound.all_constant:
                # one candidate, nothing to arbitrate: its value, kept for the next queries
                return fixed_value(bound)  # type: ignore[return-value]
        best = self.derivations(
            frm, to, t, n=1, accept=accept, utility=utility, max_paths=max_paths, **hints
        )[0]
        if method == "first":
            return best.value  # type: ignore[return-value]
        return best.evaluate(t, method=method, samples=samples, seed=seed)  # type: ignore[return-value]

    def derivation(
        self,
        frm: str,
        to: str,
        t: Any = None,
        accept: Accept | None = None,
        utility: Utility | None = None,
        *,
        max_paths: int = DEFAULT_MAX_PATHS,
        **hints: Any,
    ) -> Derivation:
        """The best derivation from ``frm`` to ``to``; keep it to re-evaluate without search.
        ``hints`` are those of :meth:`derivations` (search, screen, priority, avoid, prefer,
        search_budget)."""
        check_hint_names(hints, "derivation")
        return self.derivations(
            frm, to, t, n=1, accept=accept, utility=utility, max_paths=max_paths, **hints
        )[0]

    def derivations(
        self,
        frm: str,
        to: str,
        t: Any = None,
        n: int = 1,
        accept: Accept | None = None,
        utility: Utility | None = None,
        *,
        max_paths: int = DEFAULT_MAX_PATHS,
        search: Any = None,
        screen: Callable[[PartialPath], bool] | None = None,
        priority: Callable[[PartialPath], float] | None = None,
        avoid: Iterable[Any] = (),
        prefer: Iterable[Any] = (),
        search_budget: int = DEFAULT_SEARCH_BUDGET,
        **unknown: Any,
    ) -> Derivations:
        """The ``n`` best derivations of ``R_frm_to`` at ``t``, best first.

        Candidates are simple paths, fewest hops first, at most ``max_paths``; for a route type
        (Link, Traversability) also the route of best default utility when those are not every
        path (Dijkstra's algorithm, at most ``search_budget`` nodes). Each is evaluated
        at ``t``; ``accept(d) -> bool`` drops those that fail; the rest are ranked by
        ``utility(d) -> float`` (higher is better; default: the relationship type's
        ``default_utility``, averaged over a batch of times: most certain for Transform, Offset
        and Gain, highest rate for Link, lowest cost for Traversability), ties broken by fewer
        hops, then by enumeration order. A candidate with an edge that has no value at ``t``
        (outside its timeline) is skipped. ``.explain()`` on the result says why each candidate
        was accepted, rejected or ranked. ``accept`` must return a bool and ``utility`` a number
        (not NaN, not None): anything else raises :class:`gsv.CallbackError`.

        Search hints (paper section 5): ``screen(partial) -> bool`` drops partial paths (and all
        their extensions); ``priority(partial) -> float`` orders their exploration, lower first
        (an A* cost); ``avoid`` and ``prefer`` take nodes, edges or constituent GSVs (avoid
        removes exactly the paths touching them; prefer explores through them first); names
        and edges the GSV does not hold are refused. ``search`` is a user algorithm: an object
        with ``paths(gsv, frm, to, t=..., screen=..., priority=...)`` yielding paths as tuples
        of hops joining ``frm`` to ``to`` (checked). A best-first search (screen, priority,
        prefer) expands at most ``search_budget`` partial paths; when it stops there before
        finding a path it raises :class:`gsv.SearchBudgetError` rather than claiming that no
        path exists (with paths found, they are returned with ``exhaustive=False``).
        """
        check_hint_names(unknown, "derivations")  # a misspelt hint: did you mean ...?
        node_arg(frm, "frm")
        node_arg(to, "to")
        n = count(n, "n", "how many derivations")
        max_paths = count(max_paths, "max_paths", "how many candidate paths to try")
        search_budget = count(search_budget, "search_budget", "partial paths a search expands")
        hinted = (search is not None or screen is not None or priority is not None
                  or nonempty(avoid) or nonempty(prefer))
        view = self._view()

        def build(hops: tuple[Hop, ...]) -> Derivation:
            return Derivation(view, frm, to, hops, t)

        if hinted:
            source = hinted_paths(view, frm, to, t, max_paths, search, screen, priority, avoid,
                                  prefer, search_budget, _route_utility(view))
            return arbitrate(view, frm, to, n, accept, utility, max_paths, build, source,
                             hinted=True, times=t)
        paths = unhinted(view, frm, to, max_paths, self._paths_cache(), t, search_budget, n)
        if t is None and accept is None and utility is None and self.cache:
            # t=None means every candidate is constant: the answer changes only with the GSV's
            # version, so it is cached under it.
            key = (frm, to, n, max_paths, search_budget)
            version = view._version_key()
            hit = self._result_cache.get(key)
            if hit is not None and hit[0] == version:
                return copy_derivations(hit[1])
            res = arbitrate(view, frm, to, n, None, None, max_paths, build, paths)
            self._result_cache[key] = (version, res)
            return copy_derivations(res)
        return arbitrate(view, frm, to, n, accept, utility, max_paths, build, paths, times=t)

    def derivations_latest(
        self,
        frm: str,
        to: str,
        n: int = 1,
        accept: Accept | None = None,
        utility: Utility | None = None,
        *,
        per_edge: bool = False,
        max_paths: int = DEFAULT_MAX_PATHS,
    ) -> Derivations:
        """Derivations from the latest data. With ``per_edge=False`` (tf2's ``Time(0)``), each
        candidate is evaluated at the latest time all its edges have data (``d.t``). With
        ``per_edge=True``, every edge gives its own latest value, and ``d.stamps`` reports the
        time used for each hop (what ros2/geometry2#981 asks for). Among derivations of equal
        utility, the one with the later data ranks first (its ``d.t``, or its oldest stamp):
        after a frame changed parent, tf2's answer through the current parent, not the data
        the old parent edge ended with."""
        if not isinstance(per_edge, bool | np.bool_):
            raise ArgumentTypeError(f"per_edge must be True or False; got {show(per_edge)}")
        node_arg(frm, "frm")
        node_arg(to, "to")
        n = count(n, "n", "how many derivations")
        max_paths = count(max_paths, "max_paths", "how many candidate paths to try")
        view = self._view()

        def build(hops: tuple[Hop, ...]) -> Derivation:
            if per_edge:
                spans = [edge_span(h.edge) for h in hops]
                # an edge without end: the latest time of the edges that end (none: refused)
                common = (latest_common_time(hops)
                          if any(sp is not None and not np.isfinite(sp[1]) for sp in spans)
                          else None)
                stamps = tuple(None if sp is None else sp[1] if np.isfinite(sp[1]) else common
                               for sp in spans)
                return Derivation(view, frm, to, hops, None, stamps)
            return Derivation(view, frm, to, hops, latest_common_time(hops))

        paths = unhinted(view, frm, to, max_paths, self._paths_cache())
        return arbitrate(view, frm, to, n, accept, utility, max_paths, build, paths,
                         tiebreak=_later_data_first)

    def can_relate(self, frm: str, to: str, t: Any = None, *, timeout: float | None = None,
                   latest: bool = False, **kwargs: Any) -> bool:
        """Whether :meth:`relationship` answers for ``frm`` → ``to`` at ``t`` (tf2's
        ``can_transform``): False where it would raise because the relationship is not
        available (unknown node, no path, no data at ``t``, a time needed, no acceptable
        derivation); a bad argument still raises. ``kwargs`` are :meth:`relationship`'s.
        ``latest=True`` asks the same of :meth:`relationship_latest` (tf2's ``Time(0)``; ``t``
        then None).

        ``timeout`` (seconds) waits up to that long for the answer to become available, as
        tf2's ``can_transform(..., timeout)`` does: data recorded meanwhile by another thread
        (a :class:`~gsv.io.TransformIngest` callback, a deployment's proxy, an estimator)
        counts. It asks again after 1 ms, then at intervals doubling to 20 ms (tf2's Python
        buffer polls at 20 Hz), and returns as soon as the answer is there. Then call
        :meth:`relationship` (or :meth:`relationship_latest`) for the value."""
        wait = _timeout(timeout)
        if not isinstance(latest, bool | np.bool_):
            raise ArgumentTypeError(f"latest must be True or False; got {show(latest)}")
        if latest and t is not None:
            raise InvalidArgumentError(
                f"can_relate(latest=True) asks about the latest data, at no given time; got "
                f"t={show(t)} (pass latest=False to ask about t)")

        def ask() -> bool:
            try:
                if latest:
                    self.relationship_latest(frm, to, **kwargs)
                else:
                    self.relationship(frm, to, t, **kwargs)
            except _UNAVAILABLE:
                return False
            return True

        if ask():
            return True
        if not wait:
            return False
        end = time.monotonic() + wait
        pause = 0.001
        while True:  # bounded by the deadline
            left = end - time.monotonic()
            if left <= 0:
                return ask()
            time.sleep(min(pause, left))
            if ask():
                return True
            pause = min(2 * pause, 0.02)

    def relationship_latest(
        self,
        frm: str,
        to: str,
        accept: Accept | None = None,
        utility: Utility | None = None,
        *,
        per_edge: bool = False,
        max_paths: int = DEFAULT_MAX_PATHS,
    ) -> tuple[Relationship, float | tuple[float | None, ...] | None]:
        """``(value, time)`` from the latest data: the latest common time of the chosen path,
        or with ``per_edge=True`` the per-hop stamps used."""
        if (accept is None and utility is None and per_edge is False and self.cache
                and type(max_paths) is int and max_paths >= 1 and isinstance(frm, str)
                and isinstance(to, str) and frm != to):
            # the fast lane (tf2's Time(0), its most common lookup): the pair's only candidate
            # path, bound at this version, at its latest common time
            bound = self._bound_paths.get((frm, to, max_paths))
            if bound is None or bound.version != self._view()._version_key():
                bound = self._bind(frm, to, max_paths)
            if bound is not None:
                t = latest_common_time(bound.hops)
                if t is None:  # constants only: their one value, at no time
                    return fixed_value(bound), None
                return evaluate_bound_at(bound, float(t)), float(t)
        d = self.derivations_latest(
            frm, to, 1, accept, utility, per_edge=per_edge, max_paths=max_paths
        )[0]
        return d.value, (d.stamps if per_edge else d.t)

    def relationship_across_times(
        self,
        frm: str,
        t_frm: Any,
        to: str,
        t_to: Any,
        fixed: str,
        accept: Accept | None = None,
        utility: Utility | None = None,
    ) -> Relationship:
        """"Time travel", like tf2's advanced lookup: ``to`` as it was at ``t_to`` relative to
        ``frm`` as it is at ``t_frm``, through the node ``fixed`` assumed not to move between the
        two times: ``R_frm_fixed(t_frm) @ R_fixed_to(t_to)``, each half the best derivation at its
        time (``accept``, ``utility``).

        The two halves are composed as one walk with a time per hop, so the covariance is exact
        to first order where they share edges: a constant edge on both halves (a camera's mount
        seen now and 10 s ago) is one random variable, perfectly correlated with itself, and the
        GSV's dependencies between the halves' edges count. A time-varying edge on both halves
        at two different times counts as two independent estimates (docs/uncertainty.md, "Time
        travel")."""
        self._view()._check_node(fixed)
        t1 = None if t_frm is None else as_times(t_frm, "relationship_across_times t_frm")
        t2 = None if t_to is None else as_times(t_to, "relationship_across_times t_to")

        def once() -> Relationship:
            a = self.derivation(frm, fixed, t1, accept, utility)
            b = self.derivation(fixed, to, t2, accept, utility)
            return across_times(a, t1, b, t2)

        # an edge of the first half removed while the second is derived: both again
        result: Relationship = retrying(self._view(), once)
        return result

    def express(
        self,
        quantity: Q,
        node: str,
        t: Any = None,
        accept: Accept | None = None,
        utility: Utility | None = None,
    ) -> Q:
        """A :class:`~gsv.Point`, :class:`~gsv.Vector`, :class:`~gsv.Tensor`,
        :class:`~gsv.Twist` or :class:`~gsv.Wrench` given in its node's frame, expressed in
        ``node``'s frame at ``t`` with its uncertainty (the transform ``T_node_quantitynode``
        comes from the best derivation)."""
        view = self._view()
        if view.relation_type is not Transform:
            raise InvalidRelationshipError(
                f"express needs a Transform GSV; {view.name!r} holds {view.relation_type.__name__}"
            )
        T = self.relationship(node, check_quantity(quantity).node, t, accept, utility)
        assert isinstance(T, Transform)
        out = express(quantity, T, node)
        return cast(Q, out)  # the same kind of quantity, in node's frame



    def _bind(self, frm: str, to: str, max_paths: int) -> BoundPath | None:
        """The pair's only candidate path bound at the current version (and kept for the next
        queries), or None when there is something to arbitrate: no path or several, a
        relationship type with its own default utility, or a topology that moved meanwhile
        (arguments checked by the caller)."""
        view = self._view()
        if not ranks_by_builtin_default(view.relation_type):
            return None
        view._check_node(frm)
        view._check_node(to)
        # the version first, then the table and the paths: a bound path made from newer
        # tables under an older version is merely made again on the next query
        version = view._version_key()
        table = view._dependency_table()
        paths, exhaustive = candidate_paths(view, frm, to, max_paths, self._paths_cache())
        if len(paths) != 1 or view._version_key() != version:
            return None
        if not exhaustive and routes_by_utility(view.relation_type):
            return None  # the best route may be another (found by the query's route search)
        if any(h.edge.gsv is None for h in paths[0]):
            return None  # removed meanwhile: the generic path retries on the new topology
        bound = BoundPath(view, frm, to, paths[0], version, table)
        cache = self._bound_paths
        if len(cache) >= BOUND_PATHS:
            # an eighth, at random: a workload cycling over a few more pairs than the cache
            # holds keeps most of them (clearing it all, or evicting the oldest, missed every
            # query of a round robin over 4200 pairs)
            for key in _EVICT.sample(list(cache), BOUND_PATHS // 8):
                cache.pop(key, None)
        cache[(frm, to, max_paths)] = bound
        return bound

    def _per_time(
        self,
        frm: str,
        to: str,
        t: Any,
        accept: Accept | None,
        utility: Utility | None,
        max_paths: int,
        hints: dict[str, Any],
    ) -> Relationship:
        """``relationship(..., per_time=True)`` at an array of times."""
        view = self._view()
        tt = as_times(t, "relationship")
        source = None
        if hints:
            budget = count(hints.get("search_budget", DEFAULT_SEARCH_BUDGET), "search_budget",
                           "partial paths a search expands")
            source = hinted_paths(
                view, frm, to, tt, max_paths, hints.get("search"), hints.get("screen"),
                hints.get("priority"), hints.get("avoid", ()), hints.get("prefer", ()), budget,
                _route_utility(view),
            )
        return per_time(view, frm, to, tt, accept, utility, max_paths, source,
                        self._paths_cache(), routes=_route_utility(view))


def _route_utility(view: GraphView) -> Callable[[Any], float] | None:
    """A route type's default utility of a value, for a query's best-route search (as the
    unhinted query searches it); None: not a route type."""
    rt = view.relation_type
    if not routes_by_utility(rt):
        return None

    def utility(value: Any) -> float:
        return mean_utility(rt.core.default_utility(value))

    return utility


#: the bound-path cache's eviction draws (seeded: the same evictions in every run)
_EVICT = random.Random(0)


def _later_data_first(d: Derivation) -> float:
    """The tie-break of latest-data queries: the later the data a derivation answers from (its
    time, or its oldest per-hop stamp), the lower (the earlier it ranks); all constant: valid
    at every time (-inf, which the ranking reads as the latest other candidate's time: the
    two then rank by hops, as a query at that time ranks them)."""
    if d.stamps is not None:
        times = [s for s in d.stamps if s is not None]
        return -min(times) if times else -math.inf
    return -math.inf if d.t is None else -float(d.t)


#: what makes :meth:`DerivationQueries.can_relate` answer False (the relationship is not
#: available, as opposed to a bad argument)
_UNAVAILABLE = (UnknownNodeError, NoPathError, TimelineRangeError, TimeRequiredError,
                NoAcceptableDerivationError)


def _timeout(timeout: Any) -> float:
    """``timeout`` (None, or a number of seconds >= 0) as seconds (None: 0)."""
    if timeout is None:
        return 0.0
    if isinstance(timeout, bool) or not isinstance(timeout, int | float | np.integer
                                                   | np.floating):
        raise ArgumentTypeError(f"timeout must be a number of seconds or None; got "
                                f"{show(timeout)}")
    if not (math.isfinite(timeout) and timeout >= 0):
        raise InvalidArgumentError(f"timeout must be a finite number of seconds >= 0; got "
                                   f"{show(timeout)}")
    return float(timeout)
