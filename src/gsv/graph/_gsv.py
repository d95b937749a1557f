"""Graph state variables: basis GSVs, composites, and the queries they share.

A GSV's nodes are names (points of reference); each direct relationship is an :class:`Edge`
from ``frm`` to ``to`` holding ``R_frm_to``. Queries derive the relationship between any two nodes
by composing along a path (inverting edges walked backwards), and arbitrate between alternative
derivations exactly as section 5 of Bennett & Rasmussen (2002): an optional pass/fail criterion
``accept``, a utility function (higher is better; default: the relationship type's
``default_utility``, e.g. :func:`most_certain` for Transform), and the ``n`` best, alone or
together. What user code returns (``accept``, ``utility``, ``search``, ``screen``, ``priority``)
is checked: anything unusable raises :class:`gsv.CallbackError`.

Candidate paths are simple paths, fewest hops first, at most ``max_paths`` of them: in a tree
component the only one (by a bidirectional search), otherwise by an A* enumeration with exact
hop distances (:func:`gsv.graph._search.fewest_hop_paths`), falling back to Yen's algorithm
(:func:`gsv.graph._search.simple_paths`) on graphs full of dead ends. The returned list says how
many were tried and whether the enumeration was exhaustive. Path lists and constant results
are cached per node pair in bounded LRU caches (:data:`CACHE_SIZE` entries each), keyed by the
topology version, so they never go stale; values are evaluated at every query.

Thread safety: see docs/concurrency.md (queries from any thread, topology changes from any
thread, one writer per state variable).

Every mutation validates first and changes nothing when it raises.
"""

from __future__ import annotations

import contextlib
import difflib
import itertools
import threading
import weakref
from abc import ABC, abstractmethod
from collections import OrderedDict, deque
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from ..errors import (
    ArgumentTypeError,
    CallbackError,
    CovarianceError,
    InvalidArgumentError,
    InvalidRelationshipError,
    NoAcceptableDerivationError,
    NoPathError,
    SearchBudgetError,
    TimelineRangeError,
    TopologyError,
    UnknownEdgeError,
    UnknownNodeError,
)
from ..relations import Relationship, Transform, check_quantity, express
from ..relations._checks import as_float_array, check_finite, check_spd
from ..timelines import MatrixTimeline, StateVariable, Timeline, as_times
from ..timelines._timeline import merge
from ._analysis import consistency_report, fuse
from ._derivation import (
    Accept,
    DependencyTable,
    Derivation,
    Utility,
    edge_span,
    latest_common_time,
)
from ._edge import Edge, Hop, Source
from ._search import (
    Adjacency,
    PartialPath,
    SearchStats,
    best_first_paths,
    component,
    fewest_hop_paths,
    simple_paths,
)

#: Default bound on the number of candidate paths a query enumerates and evaluates.
DEFAULT_MAX_PATHS = 64

#: Default budget of a hinted (best-first) search: partial paths it may expand before it stops
#: and says so (:class:`gsv.SearchBudgetError` when it found no path yet).
DEFAULT_SEARCH_BUDGET = 100_000

#: Entries each per-GSV cache keeps (path lists, constant results, checked joint covariances),
#: least recently used forgotten first. A cache entry is a few hundred bytes plus its paths.
CACHE_SIZE = 4096

_METHODS = ("first", "fourth", "monte_carlo")

def _enumeration_budget(max_paths: int) -> int:
    """Expansions the A* enumeration of candidate paths may take before Yen's algorithm is used
    instead (generous for a grid: a few per path; dead-end-rich graphs fall back quickly)."""
    return 2000 + 100 * max_paths


#: How many times a query restarts when a concurrent removal took an edge of its candidates.
_RETRIES = 4

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class LRUCache(Generic[K, V]):
    """A bounded mapping that forgets its least recently used entry beyond ``maxsize``.

    Every operation holds the cache's own lock, so concurrent queries may share it (an
    ``OrderedDict`` reordered by two threads at once is not safe). This is the one cache class of
    the graph module: path lists, constant results and joint-covariance checks all use it."""

    __slots__ = ("_data", "_lock", "maxsize")

    def __init__(self, maxsize: int = CACHE_SIZE) -> None:
        self.maxsize = maxsize
        self._data: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: K, default: V | None = None) -> V | None:
        with self._lock:
            try:
                value = self._data[key]
            except KeyError:
                return default
            self._data.move_to_end(key)
            return value

    def __setitem__(self, key: K, value: V) -> None:
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)

    def __contains__(self, key: object) -> bool:
        with self._lock:
            return key in self._data

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()


@dataclass
class _Forest:
    parent: dict[str, tuple[str, Edge, bool] | None]
    depth: dict[str, int]
    root_of: dict[str, str]
    extra: dict[str, int]


@dataclass
class Candidate:
    """One candidate path of a query and what arbitration made of it."""

    path: tuple[str, ...]
    hops: tuple[Hop, ...]
    status: str  # "accepted", "rejected by accept", "no data at t"
    utility: float | None
    detail: str
    rank: int | None = None


class Derivations(list[Derivation]):
    """The derivations a query returns, best first, with how the choice was made.

    ``tried``: candidate paths evaluated; ``rejected``: how many ``accept`` refused;
    ``unavailable``: how many had no value at the query time (outside a timeline's coverage);
    ``exhaustive``: True when every simple path was enumerated (False when the enumeration
    stopped at ``max_paths``, whether or not more paths exist); ``candidates``: every
    candidate with its status, utility and rank; ``search_stats``: what a hinted search explored.
    """

    tried: int
    rejected: int
    unavailable: int
    exhaustive: bool
    candidates: list[Candidate]
    search_stats: SearchStats | None = None
    #: what the utility measured: the type's ``default_utility_doc``, or "user utility"
    utility_doc: str = "user utility"

    def explain(self) -> str:
        """Why each candidate was accepted (and ranked), rejected, or had no data."""
        lines = [f"{self.tried} candidate paths (exhaustive: {self.exhaustive}); utility: "
                 f"{self.utility_doc}"]
        for c in getattr(self, "candidates", []):
            u = "" if c.utility is None else f"utility {c.utility:.6g}"
            rank = f"rank {c.rank}" if c.rank is not None else ""
            chosen = " ← chosen" if c.rank == 1 else ""
            extra = f" ({c.detail})" if c.detail else ""
            lines.append(f"  {' → '.join(c.path):40s} {c.status:20s} {u:22s} {rank}{chosen}{extra}")
        return "\n".join(lines)


class GSV(ABC):
    """What every graph state variable offers: its nodes and edges, and derivation queries."""

    name: str
    relation_type: type[Relationship]

    def __init__(self, name: str, relation_type: type[Relationship]) -> None:
        if not isinstance(name, str) or not name:
            raise TopologyError(f"a GSV name must be a non-empty string; got {name!r}")
        if not (isinstance(relation_type, type) and issubclass(relation_type, Relationship)):
            raise InvalidRelationshipError(
                f"GSV {name!r}: relation_type must be a Relationship subclass such as "
                f"gsv.Transform or gsv.Offset; got {relation_type!r}"
            )
        self.name = name
        self.relation_type = relation_type
        self._path_cache: LRUCache[tuple[str, str, int], tuple[Any, list[tuple[Hop, ...]], bool]]
        self._path_cache = LRUCache()
        #: joint covariances of constant paths already checked, keyed by edge ids -> version
        self._joint_checked: LRUCache[tuple[int, ...], Any] = LRUCache()
        self._result_cache: LRUCache[tuple[str, str, int, int], tuple[Any, Derivations]]
        self._result_cache = LRUCache()
        #: set False to bypass every cache (path lists, results, compiled plans), for testing
        self.cache = True
        self._forest_cache: tuple[Any, _Forest | None] | None = None

    # ------------------------------------------------------------------ to be provided
    @abstractmethod
    def _version_key(self) -> Any:
        """(abstract)"""

    @abstractmethod
    def _adjacency(self) -> Adjacency:
        """(abstract)"""

    @abstractmethod
    def _dependency_table(self) -> DependencyTable:
        """(abstract)"""

    @abstractmethod
    def _basis_gsvs(self) -> list[BasisGSV]:
        """(abstract)"""

    # ------------------------------------------------------------------ structure
    @property
    def nodes(self) -> tuple[str, ...]:
        """Node names, in the order they were first added."""
        return tuple(_snapshot(self._adjacency()))

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Every edge, in the order added (constituents in order for a composite)."""
        out: list[Edge] = []
        for b in self._basis_gsvs():
            out.extend(b._edges.copy().values())
        return tuple(out)

    def has_node(self, node: str) -> bool:
        _node_arg(node, "node")
        return node in self._adjacency()

    def __contains__(self, node: object) -> bool:
        return isinstance(node, str) and node in self._adjacency()

    def edges_of(self, node: str) -> tuple[Edge, ...]:
        """The edges touching ``node``."""
        self._check_node(node)
        return tuple(e for e, _, _ in self._adjacency().get(node, ()))

    def dependency(self, e1: Edge, e2: Edge, t: Any = None) -> Any:
        """The cross-covariance ``E[xi_e1 xi_e2^T]`` if one was set, else None; a time-varying
        one is evaluated at ``t`` (or returned as its MatrixTimeline when ``t`` is None)."""
        _edge_arg(e1, "dependency")
        _edge_arg(e2, "dependency")
        table = self._dependency_table()
        flip = e1.id > e2.id
        c = table.get((e2.id, e1.id) if flip else (e1.id, e2.id))
        if c is None:
            return None
        if isinstance(c, MatrixTimeline):
            if t is None:
                return c
            c = c.at(t)
        return np.swapaxes(c, -1, -2) if flip else c

    def _check_node(self, node: Any) -> None:
        adj = self._adjacency()
        if isinstance(node, str) and node in adj:
            return
        if not isinstance(node, str):
            raise ArgumentTypeError(
                f"a node of GSV {self.name!r} is a name (a string); got {_show(node)}"
            )
        close = _suggestions(node, adj)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        count = len(adj)
        try:
            first = list(itertools.islice(adj, 20))
        except RuntimeError:  # resized by another thread; the message only shows examples
            first = []
        shown = ", ".join(first) + (f" (+{count - len(first)} more)" if count > len(first) else "")
        raise UnknownNodeError(
            f"Unknown node {node!r} in GSV {self.name!r}{hint} "
            f"Known nodes: {shown if count else '(none)'}",
            node=node, suggestions=tuple(close),
        )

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
    ) -> Relationship:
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
        if (t is None and accept is None and utility is None and not hints and method == "first"
                and per_time is False and self.cache and type(max_paths) is int):
            # the cached answer of an all-constant query (only valid arguments were cached)
            try:
                hit = self._result_cache.get((frm, to, 1, max_paths))
            except TypeError:  # unhashable: refused below
                hit = None
            if hit is not None and hit[0] == self._version_key():
                return hit[1][0].value
        _node_arg(frm, "frm")
        _node_arg(to, "to")
        _check_hint_names(hints, "relationship")
        max_paths = _count(max_paths, "max_paths", "how many candidate paths to try")
        _check_method(method, samples)
        if not isinstance(per_time, bool | np.bool_):
            raise ArgumentTypeError(f"per_time must be True or False; got {_show(per_time)}")
        if per_time:
            if method != "first":
                raise InvalidArgumentError(
                    "per_time=True arbitrates with first-order covariances and merges the "
                    f"chosen values; it cannot recompute them with method={method!r}. Use "
                    "method='first', or choose one derivation (per_time=False)"
                )
            if t is not None and np.ndim(t) > 0:
                return self._relationship_per_time(frm, to, t, accept, utility, max_paths, hints)
        best = self.derivations(
            frm, to, t, n=1, accept=accept, utility=utility, max_paths=max_paths, **hints
        )[0]
        if method == "first":
            return best.value
        return best.evaluate(t, method=method, samples=samples, seed=seed)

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
        _check_hint_names(hints, "derivation")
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
    ) -> Derivations:
        """The ``n`` best derivations of ``R_frm_to`` at ``t``, best first.

        Candidates are simple paths, fewest hops first, at most ``max_paths``. Each is evaluated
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
        _node_arg(frm, "frm")
        _node_arg(to, "to")
        n = _count(n, "n", "how many derivations")
        max_paths = _count(max_paths, "max_paths", "how many candidate paths to try")
        search_budget = _count(search_budget, "search_budget", "partial paths a search expands")
        hinted = (search is not None or screen is not None or priority is not None
                  or _nonempty(avoid) or _nonempty(prefer))
        if hinted:
            return self._arbitrate(
                frm, to, n, accept, utility, max_paths,
                lambda hops: Derivation(self, frm, to, hops, t),
                self._hinted_paths(frm, to, t, max_paths, search, screen, priority, avoid,
                                   prefer, search_budget),
            )
        if t is None and accept is None and utility is None and self.cache:
            # t=None means every candidate is constant: the answer changes only with the GSV's
            # version, so it is cached under it.
            key = (frm, to, n, max_paths)
            version = self._version_key()
            hit = self._result_cache.get(key)
            if hit is not None and hit[0] == version:
                return _copy_derivations(hit[1])
            res = self._arbitrate(
                frm, to, n, None, None, max_paths,
                lambda hops: Derivation(self, frm, to, hops, None),
            )
            self._result_cache[key] = (version, res)
            return _copy_derivations(res)
        return self._arbitrate(
            frm, to, n, accept, utility, max_paths,
            lambda hops: Derivation(self, frm, to, hops, t),
        )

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
        time used for each hop (what ros2/geometry2#981 asks for)."""
        if not isinstance(per_edge, bool | np.bool_):
            raise ArgumentTypeError(f"per_edge must be True or False; got {_show(per_edge)}")

        def build(hops: tuple[Hop, ...]) -> Derivation:
            if per_edge:
                stamps = tuple(
                    None if (sp := edge_span(h.edge)) is None else sp[1] for h in hops
                )
                return Derivation(self, frm, to, hops, None, stamps)
            return Derivation(self, frm, to, hops, latest_common_time(hops))

        return self._arbitrate(frm, to, n, accept, utility, max_paths, build)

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
        from ._derivation import across_times

        self._check_node(fixed)
        t1 = None if t_frm is None else as_times(t_frm, "relationship_across_times t_frm")
        t2 = None if t_to is None else as_times(t_to, "relationship_across_times t_to")
        a = self.derivation(frm, fixed, t1, accept, utility)
        b = self.derivation(fixed, to, t2, accept, utility)
        return across_times(a, t1, b, t2)

    def fuse(
        self,
        frm: str,
        to: str,
        t: Any = None,
        n: int = DEFAULT_MAX_PATHS,
        accept: Accept | None = None,
        *,
        max_paths: int = DEFAULT_MAX_PATHS,
    ) -> Any:
        """Fuse up to ``n`` derivations of ``R_frm_to`` (those ``accept`` passes) into one
        estimate, accounting for shared edges and dependencies (see :func:`gsv.graph.fuse`)."""
        ds = self.derivations(frm, to, t, n=n, accept=accept, max_paths=max_paths)
        return fuse(list(ds))

    def express(
        self,
        quantity: Any,
        node: str,
        t: Any = None,
        accept: Accept | None = None,
        utility: Utility | None = None,
    ) -> Any:
        """A :class:`~gsv.Point`, :class:`~gsv.Vector` or :class:`~gsv.Tensor` given in its
        node's frame, expressed in ``node``'s frame at ``t`` with its uncertainty (the transform
        ``T_node_quantitynode`` comes from the best derivation)."""
        if self.relation_type is not Transform:
            raise InvalidRelationshipError(
                f"express needs a Transform GSV; {self.name!r} holds {self.relation_type.__name__}"
            )
        T = self.relationship(node, check_quantity(quantity).node, t, accept, utility)
        assert isinstance(T, Transform)
        return express(quantity, T, node)

    def consistency_report(self, t: Any = None, alpha: float = 0.01) -> Any:
        """Residuals of every independent cycle at ``t``, the inconsistent ones, and the edges
        most likely at fault (see :func:`gsv.graph.consistency_report`)."""
        return consistency_report(self, t, alpha)

    def _hinted_paths(
        self,
        frm: str,
        to: str,
        t: Any,
        max_paths: int,
        search: Any,
        screen: Callable[[PartialPath], bool] | None,
        priority: Callable[[PartialPath], float] | None,
        avoid: Iterable[Any],
        prefer: Iterable[Any],
        budget: int = DEFAULT_SEARCH_BUDGET,
    ) -> Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats]]:
        """The candidate paths of a hinted query, validated before any search starts."""
        self._check_node(frm)
        self._check_node(to)
        if search is not None and not callable(getattr(search, "paths", None)):
            raise ArgumentTypeError(
                "search must be an object with a paths(gsv, frm, to, t=..., screen=..., "
                f"priority=...) method yielding paths; got {_show(search)}"
            )
        for name, fn in (("screen", screen), ("priority", priority)):
            if fn is not None and not callable(fn):
                raise ArgumentTypeError(
                    f"{name} must be a function of a partial path; got {_show(fn)}"
                )
        banned = self._resolve_hint_items(avoid, "avoid")
        liked = self._resolve_hint_items(prefer, "prefer")
        for end in (frm, to):
            if end in banned.nodes:
                raise InvalidArgumentError(
                    f"avoid names {end!r}, an end of the query {frm!r}→{to!r}: every path "
                    "touches it"
                )
        user_screen = screen
        if user_screen is not None:
            def checked_screen(p: PartialPath) -> bool:
                return _bool_result(user_screen(p), "screen", p)
            screen = checked_screen
        user_priority = priority
        if user_priority is not None:
            def checked_priority(p: PartialPath) -> float:
                return _number_result(user_priority(p), "priority", p)
            priority = checked_priority

        scr = screen
        if banned:
            def scr(p: PartialPath) -> bool:
                assert p.hop is not None
                if banned.touches(p.hop):
                    return False
                return screen(p) if screen is not None else True
        prio = priority
        if liked:
            base = priority or (lambda p: float(len(p)))

            def prio(p: PartialPath) -> float:
                assert p.hop is not None
                parent = 0.0 if p.parent is None else p.parent.bonus
                p.bonus = parent + (1.0 if liked.touches(p.hop) else 0.0)
                return base(p) - p.bonus  # a preferred hop costs nothing

        def source() -> tuple[list[tuple[Hop, ...]], bool, SearchStats]:
            stats = SearchStats()
            gen: Iterable[Any]
            if search is not None:
                gen = search.paths(self, frm, to, t=t, screen=scr, priority=prio)
            elif screen is None and priority is None and not liked:
                # avoid only: exactly the paths through what it names are left out; fewest hops
                # first, by the A* enumeration (Yen's algorithm if that runs out of budget)
                adj = self._adjacency()
                fast = fewest_hop_paths(adj, frm, to, max_paths, _enumeration_budget(max_paths),
                                        banned.edge_ids, banned.nodes) \
                    if isinstance(adj, dict) else None
                if fast is not None:
                    return fast[0], fast[1], stats
                gen = simple_paths(adj, frm, to, banned.edge_ids, banned.nodes)
            else:
                adj = self._adjacency()
                both_ends = isinstance(adj, dict)
                # prefer without a user priority: order by non-preferred hops, with an exact
                # 0-1 lower bound (same order as before, far fewer expansions)
                by_cost = bool(liked) and priority is None and both_ends
                gen = best_first_paths(
                    adj, frm, to, t=t,
                    sample=lambda hop, tt: hop.edge.value_at(tt, inverted=not hop.forward),
                    screen=scr, priority=None if by_cost else prio, stats=stats,
                    max_expansions=budget,
                    # hops lower-bounded by the undirected distance to ``to`` (an admissible,
                    # consistent A* heuristic: same order, far fewer expansions); needs the
                    # edges listed at both ends, which an implicit graph does not do
                    heuristic=(prio is None or by_cost) and both_ends,
                    hop_cost=(lambda h: 0.0 if liked.touches(h) else 1.0) if by_cost else None,
                )
            paths: list[tuple[Hop, ...]] = []
            exhaustive = False
            try:
                iterator = iter(gen)
            except TypeError:
                raise CallbackError(
                    f"search.paths must return an iterable of paths; got {_show(gen)}"
                ) from None
            for p in iterator:
                paths.append(self._checked_path(p, frm, to) if search is not None else tuple(p))
                if len(paths) == max_paths:
                    break
            else:
                exhaustive = not stats.budget_hit
            if stats.budget_hit and not paths:
                raise SearchBudgetError(
                    f"the search from {frm!r} to {to!r} in GSV {self.name!r} stopped at its "
                    f"budget of {budget} expanded partial paths before finding a path "
                    f"({stats.screened} screened out); a path may exist: raise search_budget=, "
                    "or give a priority that leads to the goal (an A* cost)",
                    explored=stats.expanded, budget=budget,
                )
            return paths, exhaustive, stats

        return source

    def _resolve_hint_items(self, items: Any, what: str) -> _HintSet:
        """Check ``avoid``/``prefer`` items: node names of this GSV, its edges, or GSVs that are
        this one or its constituents; anything else is refused before the search starts."""
        if isinstance(items, str | Edge | GSV):
            items = (items,)
        try:
            seq = tuple(items)
        except TypeError:
            raise ArgumentTypeError(
                f"{what} takes a list of node names, edges or GSVs; got {_show(items)}"
            ) from None
        out = _HintSet()
        bases = None
        for x in seq:
            if isinstance(x, str):
                if x not in self:
                    try:
                        self._check_node(x)
                    except UnknownNodeError as exc:
                        raise UnknownNodeError(
                            f"{what}: {exc}", node=exc.node, suggestions=exc.suggestions
                        ) from None
                out.nodes.add(x)
            elif isinstance(x, Edge):
                bases = self._basis_gsvs() if bases is None else bases
                owner = x.gsv
                if owner is None or not any(owner is b for b in bases) or \
                        owner._edges.get(x.id) is not x:
                    raise UnknownEdgeError(
                        f"{what}: edge {x.label()} is not in GSV {self.name!r} (removed, or of "
                        "another GSV)"
                    )
                out.edge_ids.add(x.id)
            elif isinstance(x, GSV):
                bases = self._basis_gsvs() if bases is None else bases
                mine = x._basis_gsvs()
                if x is not self and not (mine and all(any(m is b for b in bases)
                                                       for m in mine)):
                    raise InvalidArgumentError(
                        f"{what}: GSV {x.name!r} is not part of GSV {self.name!r}; its "
                        "constituents are: " + ", ".join(repr(b.name) for b in bases)
                    )
                for b in mine:
                    out.edge_ids.update(b._edges.copy())
            else:
                raise ArgumentTypeError(
                    f"{what} takes node names, edges or GSVs; got {_show(x)}"
                )
        return out

    def _checked_path(self, p: Any, frm: str, to: str) -> tuple[Hop, ...]:
        """A path yielded by a user ``search``: a sequence of hops of this GSV, each starting
        where the previous one ended, from ``frm`` to ``to``."""
        try:
            raw = tuple(p)
        except TypeError:
            raise CallbackError(
                f"search.paths must yield paths (tuples of hops); got {_show(p)}"
            ) from None
        if not raw:
            raise CallbackError(
                f"search.paths yielded an empty path for {frm!r}→{to!r} (two different nodes)"
            )
        hops: list[Hop] = []
        bases = self._basis_gsvs()
        at = frm
        for k, h in enumerate(raw):
            if not isinstance(h, Hop):
                if (isinstance(h, tuple) and len(h) == 2 and isinstance(h[0], Edge)
                        and isinstance(h[1], bool | np.bool_)):
                    h = Hop(h[0], bool(h[1]))
                else:
                    raise CallbackError(
                        f"search.paths yielded a path whose hop {k} is {_show(h)}, not a "
                        "gsv.Hop (edge, forward)"
                    )
            e = h.edge
            if not isinstance(e, Edge):
                raise CallbackError(
                    f"search.paths: hop {k} holds {_show(e)}, not an edge of GSV {self.name!r}"
                )
            owner = e.gsv
            ok = owner is not None and (
                any(owner is b for b in bases) or owner is getattr(self, "_anchor", None))
            if not ok:
                raise CallbackError(
                    f"search.paths yielded hop {k}, {h!r}, whose edge is not in GSV "
                    f"{self.name!r} (removed, or of another GSV)"
                )
            if h.start != at:
                raise CallbackError(
                    f"search.paths yielded a path whose hops are not consecutive: hop {k}, "
                    f"{h!r}, starts at {h.start!r}, but the path so far ends at {at!r} "
                    f"(a path {frm!r}→{to!r})"
                )
            at = h.end
            hops.append(h)
        if at != to:
            raise CallbackError(
                f"search.paths yielded a path from {frm!r} that ends at {at!r}, not {to!r}"
            )
        return tuple(hops)

    def _arbitrate(
        self,
        frm: str,
        to: str,
        n: int,
        accept: Accept | None,
        utility: Utility | None,
        max_paths: int,
        build: Callable[[tuple[Hop, ...]], Derivation],
        source: Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats]] | None = None,
    ) -> Derivations:
        """Arbitrate among the candidates; if another thread removed an edge of a candidate
        while this query ran, the query runs again on the new topology (a few times at most)."""
        for attempt in range(_RETRIES):
            version = self._version_key()
            try:
                return self._arbitrate_once(frm, to, n, accept, utility, max_paths, build,
                                            source)
            except UnknownEdgeError:
                self._settle()
                if attempt == _RETRIES - 1 or self._version_key() == version:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def _settle(self) -> None:
        """Wait until no writer of this GSV's basis graphs is half-way through a change (they
        hold their lock while they write), so the version read next is the new one."""
        for b in self._basis_gsvs():
            with b._lock:
                pass

    def _arbitrate_once(
        self,
        frm: str,
        to: str,
        n: int,
        accept: Accept | None,
        utility: Utility | None,
        max_paths: int,
        build: Callable[[tuple[Hop, ...]], Derivation],
        source: Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats]] | None = None,
    ) -> Derivations:
        _node_arg(frm, "frm")
        _node_arg(to, "to")
        n = _count(n, "n", "how many derivations")
        max_paths = _count(max_paths, "max_paths", "how many candidate paths to try")
        for name, fn in (("accept", accept), ("utility", utility)):
            if fn is not None and not callable(fn):
                raise ArgumentTypeError(
                    f"{name} must be a function of a derivation; got {_show(fn)}"
                )
        self._check_node(frm)
        self._check_node(to)
        score = self._scorer(utility)
        if frm == to:
            d = build(())
            d.utility = score(d)
            out = Derivations([d])
            out.tried, out.rejected, out.unavailable, out.exhaustive = 1, 0, 0, True
            return out
        stats = None
        if source is None:
            paths, exhaustive = self._paths(frm, to, max_paths)
        else:
            paths, exhaustive, stats = source()
        if not paths:
            if source is not None and frm in self and to in self:
                raise NoPathError(
                    f"No path from {frm!r} to {to!r} in GSV {self.name!r} passes the search "
                    f"hints ({stats.screened if stats else 0} partial paths screened out)"
                )
            self._raise_no_path(frm, to)
        ranked: list[tuple[float, int, int, Derivation]] = []
        rejected = unavailable = 0
        first_range_error: TimelineRangeError | None = None
        log: list[Candidate] = []
        for idx, hops in enumerate(paths):
            nodes = (frm, *(h.end for h in hops))
            try:
                d = build(hops)
            except TimelineRangeError as exc:
                unavailable += 1
                first_range_error = first_range_error or exc
                log.append(Candidate(nodes, hops, "no data at t", None, str(exc)))
                continue
            if accept is not None and not _bool_result(accept(d), "accept", d):
                rejected += 1
                log.append(Candidate(nodes, hops, "rejected by accept", None, ""))
                continue
            u = score(d)
            d.utility = u
            ranked.append((-u, len(hops), idx, d))
            log.append(Candidate(nodes, hops, "accepted", u, ""))
        if not ranked:
            if rejected == 0 and first_range_error is not None:
                raise first_range_error
            more = "" if exhaustive else f" (the first {max_paths}; raise max_paths to try more)"
            skipped = f"; {unavailable} had no value at t" if unavailable else ""
            raise NoAcceptableDerivationError(
                f"accept rejected all {rejected} derivations tried from {frm!r} to {to!r} in "
                f"GSV {self.name!r}{more}{skipped}"
            )
        ranked.sort(key=lambda r: (r[0], r[1], r[2]))
        out = Derivations(r[3] for r in ranked[:n])
        out.tried, out.rejected, out.unavailable = len(paths), rejected, unavailable
        out.exhaustive = exhaustive
        rank_of = {id(r[3]): k + 1 for k, r in enumerate(ranked)}
        by_hops = {r[3].hops: r[3] for r in ranked}
        for c in log:
            if c.status == "accepted":
                c.rank = rank_of[id(by_hops[c.hops])]
        out.candidates = log
        out.search_stats = stats
        if utility is None:
            out.utility_doc = f"{self.relation_type.core.default_utility_doc} (default)"
        return out

    def _scorer(self, utility: Utility | None) -> Callable[[Derivation], float]:
        """One number per derivation, higher is better: the user's ``utility`` (checked), or the
        relationship type's ``default_utility`` averaged over the batch of times (an empty batch
        scores 0, so ties go to the fewest hops)."""
        if utility is not None:
            user = utility
            return lambda d: _number_result(user(d), "utility", d)
        rt = self.relation_type

        def default(d: Derivation) -> float:
            raw = rt.core.default_utility(d.value)
            # one per time of the batch (a constant path's value may carry the batch in its
            # covariance only): any shape is averaged
            u = _per_time_result(raw, f"{rt.__name__}.default_utility", np.shape(raw), d,
                                 number=True)
            if u.size == 0:
                return 0.0
            if np.all(u == -np.inf):
                return float("-inf")
            return float(np.mean(u))

        return default

    def _relationship_per_time(
        self,
        frm: str,
        to: str,
        t: Any,
        accept: Accept | None,
        utility: Utility | None,
        max_paths: int,
        hints: dict[str, Any] | None = None,
    ) -> Relationship:
        for name, fn in (("accept", accept), ("utility", utility)):
            if fn is not None and not callable(fn):
                raise ArgumentTypeError(
                    f"{name} must be a function of a derivation; got {_show(fn)}"
                )
        self._check_node(frm)
        self._check_node(to)
        tt = as_times(t, "relationship")
        source = None
        if hints:
            _check_hint_names(hints, "relationship")
            budget = _count(hints.get("search_budget", DEFAULT_SEARCH_BUDGET), "search_budget",
                            "partial paths a search expands")
            source = self._hinted_paths(
                frm, to, tt, max_paths, hints.get("search"), hints.get("screen"),
                hints.get("priority"), hints.get("avoid", ()), hints.get("prefer", ()), budget,
            )
        if frm == to:
            return self.relation_type.identity(tt.shape)
        for attempt in range(_RETRIES):
            version = self._version_key()
            try:
                return self._per_time_once(frm, to, tt, accept, utility, max_paths, source)
            except UnknownEdgeError:  # a concurrent removal took a candidate's edge
                self._settle()
                if attempt == _RETRIES - 1 or self._version_key() == version:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def _per_time_once(
        self,
        frm: str,
        to: str,
        tt: np.ndarray[Any, np.dtype[np.float64]],
        accept: Accept | None,
        utility: Utility | None,
        max_paths: int,
        source: Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats]] | None,
    ) -> Relationship:
        if source is None:
            paths, _ = self._paths(frm, to, max_paths)
        else:
            paths = source()[0]
        if not paths:
            self._raise_no_path(frm, to)
        rt = self.relation_type
        best_u = np.full(tt.shape, -np.inf)
        best_len = np.full(tt.shape, np.iinfo(np.int64).max)
        choice = np.full(tt.shape, -1)
        found: dict[int, tuple[np.ndarray[Any, np.dtype[np.bool_]], Relationship]] = {}
        for idx, hops in enumerate(paths):
            avail = np.ones(tt.shape, dtype=bool)
            for h in hops:
                avail &= h.edge.covers(tt)
            if not np.any(avail):
                continue
            d = Derivation(self, frm, to, hops, tt[avail])
            sub = (int(np.count_nonzero(avail)),)
            # a path of constant edges may answer with batch shape (): give it the times' axis
            value = d.value if d.value.shape == sub else d.value.broadcast_to(sub)
            ok = np.ones(sub, dtype=bool)
            if accept is not None:
                ok = _per_time_result(accept(d), "accept", sub, d, number=False)
            if utility is None:
                u = _per_time_result(rt.core.default_utility(value),
                                     f"{rt.__name__}.default_utility",
                                     sub, d, number=True)
            else:
                u = _per_time_result(utility(d), "utility", sub, d, number=True)
            u = np.where(ok, u, -np.inf)
            cur_u, cur_len = best_u[avail], best_len[avail]
            better = ok & ((u > cur_u) | ((u == cur_u) & (len(hops) < cur_len)))
            if not np.any(better):
                continue
            sub_choice = choice[avail]
            sub_choice[better] = idx
            choice[avail] = sub_choice
            cur_u[better] = u[better]
            best_u[avail] = cur_u
            cur_len[better] = len(hops)
            best_len[avail] = cur_len
            found[idx] = (avail, value)
        if np.any(choice < 0):
            missing = tt[choice < 0]
            raise NoAcceptableDerivationError(
                f"no acceptable derivation from {frm!r} to {to!r} has data at "
                f"t={float(np.ravel(missing)[0])!r} ({missing.size} of {tt.size} times); "
                f"{len(paths)} candidate paths tried"
            )
        parts = []
        for idx, (avail, value) in found.items():
            pick = choice[avail] == idx
            if np.any(pick):
                mask = np.zeros(tt.shape, dtype=bool)
                sub_mask = mask[avail]
                sub_mask[pick] = True
                mask[avail] = sub_mask
                parts.append((mask, value[pick]))
        return merge(self.relation_type, tt.shape, parts)

    def _paths(self, frm: str, to: str, max_paths: int) -> tuple[list[tuple[Hop, ...]], bool]:
        key = (frm, to, max_paths)
        version = self._version_key()
        hit = self._path_cache.get(key)
        if hit is not None and hit[0] == version and self.cache:
            return hit[1], hit[2]
        tree = self._tree_path(frm, to) if self.cache else None
        if tree is not None:
            found = [tree[0]] if tree[0] is not None else []
            self._path_cache[key] = (version, found, True)
            return found, True
        adj = self._adjacency()
        rank = self._cycle_rank(frm)
        at_most = None if rank is None or rank > 30 else 2**rank
        fast = fewest_hop_paths(adj, frm, to, max_paths, _enumeration_budget(max_paths),
                                at_most=at_most) if isinstance(adj, dict) else None
        if at_most is not None and fast is not None and (
                self._cycle_rank(frm) != rank or self._version_key() != version):
            # the topology moved during the enumeration: the bound may not hold for what it
            # saw, so enumerate again without it
            fast = fewest_hop_paths(adj, frm, to, max_paths, _enumeration_budget(max_paths))
        if fast is not None:
            paths, exhaustive = fast
        else:
            paths = []
            exhaustive = False  # True only when the enumeration ran out before max_paths
            for p in simple_paths(adj, frm, to):
                paths.append(p)
                if len(paths) == max_paths:
                    break
            else:
                exhaustive = True
        self._path_cache[key] = (version, paths, exhaustive)
        return paths, exhaustive

    def _forest(self) -> _Forest | None:
        """A breadth-first spanning forest of the graph, rebuilt when the version changes:
        parent pointers and depths, and for each component how many edges lie off the tree."""
        version = self._version_key()
        if self._forest_cache is not None and self._forest_cache[0] == version:
            return self._forest_cache[1]
        adj = self._adjacency()
        parent: dict[str, tuple[str, Edge, bool] | None] = {}
        depth: dict[str, int] = {}
        root_of: dict[str, str] = {}
        extra: dict[str, int] = {}
        for root in _snapshot(adj):
            if root in parent:
                continue
            parent[root] = None
            depth[root] = 0
            root_of[root] = root
            n_edges = 0
            n_nodes = 1
            queue = deque([root])
            while queue:
                u = queue.popleft()
                for e, v, fwd in adj[u]:
                    n_edges += 1
                    if v not in parent:
                        parent[v] = (u, e, fwd)
                        depth[v] = depth[u] + 1
                        root_of[v] = root
                        n_nodes += 1
                        queue.append(v)
            extra[root] = n_edges // 2 - (n_nodes - 1)  # each edge is listed at both ends
        forest = _Forest(parent, depth, root_of, extra)
        self._forest_cache = (version, forest)
        return forest

    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None:
        """When ``frm`` and ``to`` lie in a tree component (no cycles), its only simple path,
        walked up to the common ancestor and down (O(depth)); ``(None,)`` when they are in
        different components; None when the component has cycles (search needed)."""
        forest = self._forest()
        if forest is None:
            return None
        ra, rb = forest.root_of.get(frm), forest.root_of.get(to)
        if ra is None or rb is None:
            return None
        if ra != rb:
            return (None,)
        if forest.extra[ra] != 0:
            return None
        up: list[Hop] = []
        down: list[Hop] = []
        a, b = frm, to
        par, dep = forest.parent, forest.depth
        while dep[a] > dep[b]:
            pa = par[a]
            assert pa is not None
            up.append(Hop(pa[1], not pa[2]))
            a = pa[0]
        while dep[b] > dep[a]:
            pb = par[b]
            assert pb is not None
            down.append(Hop(pb[1], pb[2]))
            b = pb[0]
        while a != b:
            pa, pb = par[a], par[b]
            assert pa is not None and pb is not None
            up.append(Hop(pa[1], not pa[2]))
            down.append(Hop(pb[1], pb[2]))
            a, b = pa[0], pb[0]
        return (tuple(up + down[::-1]),)

    def _component_size(self, node: str) -> int | None:
        """The size of ``node``'s component when known without a search (else None)."""
        return None

    def _cycle_rank(self, node: str) -> int | None:
        """Independent cycles of ``node``'s component (edges - nodes + 1), when known."""
        return None

    def _raise_no_path(self, frm: str, to: str) -> None:
        adj = self._adjacency()
        a = self._component_size(frm)
        if a is None:
            a = len(component(adj, frm))
        b = self._component_size(to)
        if b is None:
            b = len(component(adj, to))
        raise NoPathError(
            f"No path from {frm!r} to {to!r} in GSV {self.name!r}: they are in different "
            f"components ({frm!r} in one of {a} node{'s' * (a != 1)}, {to!r} in one of "
            f"{b} node{'s' * (b != 1)}); add an edge joining them"
        )

    def components(self) -> list[set[str]]:
        """The connected components, as sets of node names."""
        adj = self._adjacency()
        seen: set[str] = set()
        out = []
        for node in _snapshot(adj):
            if node not in seen:
                c = component(adj, node)
                seen |= c
                out.append(c)
        return out

    # ------------------------------------------------------------------ dependencies
    def _validate_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> Any:
        for e in (e1, e2):
            _edge_arg(e, "set_dependency")
            if e.gsv is None or e.gsv not in self._basis_gsvs():
                raise UnknownEdgeError(
                    f"edge {e.label()} is not in GSV {self.name!r}; dependencies join edges of "
                    "the GSV they are set on"
                )
        if e1 is e2:
            raise TopologyError(
                f"set_dependency needs two different edges; {e1.label()} was given twice "
                "(an edge's own uncertainty is its covariance)"
            )
        d = self.relation_type.dof
        if isinstance(cross_covariance, MatrixTimeline):
            if cross_covariance.shape != (d, d):
                raise InvalidRelationshipError(
                    f"cross_covariance timeline: expected ({d}, {d}) matrices for "
                    f"{self.relation_type.__name__} edges, got {cross_covariance.shape}"
                )
            return cross_covariance
        c = as_float_array(cross_covariance, "cross_covariance")
        if d == 1 and c.shape == ():
            c = c.reshape(1, 1)
        if c.shape != (d, d):
            raise InvalidRelationshipError(
                f"cross_covariance: expected shape ({d}, {d}) for {self.relation_type.__name__} "
                f"edges, got {c.shape}"
            )
        check_finite(c, "cross_covariance")
        s1, s2 = e1.source, e2.source
        if isinstance(s1, Relationship) and isinstance(s2, Relationship):
            joint = np.block([[s1.covariance, c], [c.T, s2.covariance]])
            check_spd(joint, f"joint covariance of {e1.label()} and {e2.label()} with this "
                      "dependency")
        out = np.array(c)
        out.flags.writeable = False
        return out

    def _validate_group(
        self, table: dict[tuple[int, int], Any], new: list[tuple[Edge, Edge]]
    ) -> None:
        """With the dependencies in ``table``, the joint covariance of every constant edge linked
        by them to a new dependency's edges must be positive semi-definite."""
        by_id = {e.id: e for e in self.edges}
        for e1, e2 in new:
            self._check_group(table, by_id, e1, e2)

    def _check_group(
        self, table: dict[tuple[int, int], Any], by_id: dict[int, Edge], e1: Edge, e2: Edge
    ) -> None:
        group: list[int] = []
        queue = [e1.id]
        while queue:
            cur = queue.pop()
            if cur in group:
                continue
            group.append(cur)
            for a, b in table:
                if a == cur and b not in group:
                    queue.append(b)
                elif b == cur and a not in group:
                    queue.append(a)
        edges = [by_id[i] for i in group if i in by_id]
        if len(edges) <= 2 or not all(isinstance(e.source, Relationship) for e in edges):
            return
        d = self.relation_type.dof
        n = len(edges)
        joint = np.zeros((n * d, n * d))
        for i, e in enumerate(edges):
            src = e.source
            assert isinstance(src, Relationship)
            joint[i * d : (i + 1) * d, i * d : (i + 1) * d] = src.covariance
            for j in range(i + 1, n):
                f = edges[j]
                cij = table.get((e.id, f.id)) if e.id < f.id else None
                if cij is None and e.id > f.id:
                    cji = table.get((f.id, e.id))
                    cij = None if cji is None else np.asarray(cji).T
                if cij is not None and not isinstance(cij, MatrixTimeline):
                    joint[i * d : (i + 1) * d, j * d : (j + 1) * d] = cij
                    joint[j * d : (j + 1) * d, i * d : (i + 1) * d] = np.asarray(cij).T
        lo = float(np.linalg.eigvalsh(joint)[0])
        if lo < -1e-9 * max(1.0, float(np.max(np.abs(joint)))):
            raise CovarianceError(
                f"the dependency between {e1.label()} and {e2.label()} makes the joint "
                f"covariance of the {n} correlated edges indefinite (smallest eigenvalue "
                f"{lo:.3g}); edges: " + ", ".join(e.label() for e in edges)
            )

    def __repr__(self) -> str:
        adj = self._adjacency()
        return (
            f"{type(self).__name__}({self.name!r}, {self.relation_type.__name__}, "
            f"{len(adj)} nodes, {len(self.edges)} edges)"
        )


class BasisGSV(GSV):
    """A graph of direct relationships estimated in this deployment.

    ``add_edge(frm, to, source)`` adds ``R_frm_to`` (a constant value of the GSV's relationship
    type, or a :class:`~gsv.StateVariable` of it) and creates missing nodes; several edges may join
    the same two nodes. Nodes and edges can be added and removed at any time, from any thread
    (see docs/concurrency.md).

    Concurrency by design: mutations hold the GSV's lock (one at a time) and publish every change
    by replacing, never mutating, what readers read: a node's adjacency is a tuple replaced whole,
    the dependency table a dict replaced whole; the version is bumped last. Queries take no lock.

    Scale: the connected components (their nodes and edge counts) are maintained as edges come
    and go, at the cost of the smaller side of a merge or split, so a query in a tree component
    takes its only path by a bidirectional search, whatever the size of the graph.
    """

    def __init__(self, name: str, relation_type: type[Relationship]) -> None:
        super().__init__(name, relation_type)
        self._adj: dict[str, tuple[tuple[Edge, str, bool], ...]] = {}
        self._edges: dict[int, Edge] = {}
        self._deps: dict[tuple[int, int], np.ndarray[Any, np.dtype[np.float64]]] = {}
        self._version = 0
        self._lock = threading.RLock()
        #: writers in progress (0 or 1): readers trust the component tables only when it is 0
        #: and the version did not move while they looked
        self._busy = 0
        self._comp_of: dict[str, int] = {}
        self._comps: dict[int, _Component] = {}
        self._comp_ids = itertools.count()
        #: a spanning forest kept with the components: node -> (neighbour towards the root, edge,
        #: whether the hop neighbour -> node is forward), and depths (consistent differences)
        self._parent: dict[str, tuple[str, Edge, bool] | None] = {}
        self._depth: dict[str, int] = {}
        #: work counters (nodes visited by topology maintenance and tree searches), for tests
        self.stats = {"component_visits": 0, "tree_searches": 0}
        #: the composites holding this GSV (directly or through nested composites), weakly: each
        #: is told of every node and edge added or removed, under this lock, before the version
        #: bump (a tuple replaced whole; dead references are dropped at the next change)
        self._listeners: tuple[weakref.ref[CompositeGSV], ...] = ()

    def _version_key(self) -> Any:
        # caches keyed by it live on this GSV, so the counter alone identifies a state
        return self._version

    def _adjacency(self) -> Adjacency:
        return self._adj

    def _dependency_table(self) -> DependencyTable:
        return self._deps

    def _basis_gsvs(self) -> list[BasisGSV]:
        return [self]

    def add_node(self, node: str) -> str:
        """Add an isolated node (no-op if present); edges create their nodes themselves."""
        _check_node_name(node)
        with self._lock:
            if node not in self._adj:
                self._busy += 1
                try:
                    self._new_node(node)
                finally:
                    self._version += 1
                    self._busy -= 1
        return node

    def _new_node(self, node: str) -> None:
        cid = next(self._comp_ids)
        self._comps[cid] = _Component({node}, 0)
        self._comp_of[node] = cid
        self._parent[node] = None
        self._depth[node] = 0
        self._adj[node] = ()
        if self._listeners:
            self._tell("_node_added", node)

    def _tell(self, what: str, item: Any) -> None:
        """Pass a change to the composites holding this GSV (called under the lock)."""
        dead = False
        for ref in self._listeners:
            comp = ref()
            if comp is None:
                dead = True
            else:
                getattr(comp, what)(self, item)
        if dead:
            self._listeners = tuple(r for r in self._listeners if r() is not None)

    def _link(self, edge: Edge) -> None:
        """Put ``edge`` into the adjacency and the component tables (under the lock, busy)."""
        frm, to = edge.frm, edge.to
        for node in (frm, to):
            if node not in self._adj:
                self._new_node(node)
        self._edges[edge.id] = edge
        adj = self._adj
        adj[frm] = (*adj[frm], (edge, to, True))
        adj[to] = (*adj[to], (edge, frm, False))
        self._join(frm, to, edge)

    def _unlink(self, edge: Edge) -> None:
        """Take ``edge`` out of the adjacency and the component tables (under the lock, busy)."""
        adj = self._adj
        adj[edge.frm] = tuple(x for x in adj[edge.frm] if x[0] is not edge)
        adj[edge.to] = tuple(x for x in adj[edge.to] if x[0] is not edge)
        del self._edges[edge.id]
        self._split(edge.frm, edge.to, edge)

    def _copy_tables(self, b: BasisGSV) -> None:
        """Become a copy of ``b``'s graph (adjacency, components, forest), this GSV being empty
        (both locks held, busy): dict copies instead of one insertion per edge."""
        self._adj.update(b._adj)
        self._edges.update(b._edges)
        remap: dict[int, int] = {}
        for cid, comp in b._comps.items():
            remap[cid] = new = next(self._comp_ids)
            self._comps[new] = _Component(set(comp.nodes), comp.edges, comp.dirty)
        self._comp_of.update({n: remap[c] for n, c in b._comp_of.items()})
        self._parent.update(b._parent)
        self._depth.update(b._depth)

    def _forget_node(self, node: str) -> None:
        """Take an isolated node out of the adjacency and the component tables."""
        del self._adj[node]
        self._parent.pop(node, None)
        self._depth.pop(node, None)
        cid = self._comp_of.pop(node)
        comp = self._comps[cid]
        comp.nodes.discard(node)
        if not comp.nodes:
            del self._comps[cid]

    def add_edge(
        self,
        frm: str,
        to: str,
        source: Source,
        *,
        name: str | None = None,
    ) -> Edge:
        """Add the direct relationship ``R_frm_to`` (the state of ``to`` relative to ``frm``)."""
        _check_node_name(frm)
        _check_node_name(to)
        if name is not None and not isinstance(name, str):
            raise ArgumentTypeError(f"an edge's name must be a string or None; got {_show(name)}")
        if frm == to:
            raise TopologyError(
                f"self-edge {frm!r}→{to!r} rejected: a node's relationship to itself is always "
                "the identity"
            )
        self._check_source(frm, to, source)
        edge = Edge(frm, to, source, self, name)
        with self._lock:
            self._busy += 1
            try:
                self._link(edge)
                if self._listeners:
                    self._tell("_edge_added", edge)
            finally:
                self._version += 1
                self._busy -= 1
        return edge

    def _join(self, a: str, b: str, edge: Edge) -> None:
        """Component bookkeeping for a new edge a–b: one more edge inside a component, or two
        components merged (the smaller relabelled and re-rooted under the new edge)."""
        ca, cb = self._comp_of[a], self._comp_of[b]
        if ca == cb:
            self._comps[ca].edges += 1
            return
        if len(self._comps[ca].nodes) >= len(self._comps[cb].nodes):
            big, small, g_end, s_end = ca, cb, a, b
        else:
            big, small, g_end, s_end = cb, ca, b, a
        moved = self._comps.pop(small)
        keep = self._comps[big]
        for node in moved.nodes:
            self._comp_of[node] = big
        self.stats["component_visits"] += len(moved.nodes)
        keep.nodes |= moved.nodes
        keep.edges += moved.edges + 1
        keep.dirty = keep.dirty or moved.dirty
        if not keep.dirty:
            # hang the smaller part from the new edge: a breadth-first spanning tree of it
            self._parent[s_end] = (g_end, edge, edge.frm == g_end)
            self._depth[s_end] = self._depth[g_end] + 1
            self._span(s_end, edge)

    def _span(self, start: str, skip: Edge | None) -> None:
        """Parent pointers and depths for the nodes reachable from ``start`` (already placed),
        breadth first, not through ``skip``."""
        seen = {start}
        queue = deque([start])
        parent, depth = self._parent, self._depth
        while queue:
            u = queue.popleft()
            for e, v, fwd in self._adj[u]:
                if e is skip or v in seen:
                    continue
                seen.add(v)
                parent[v] = (u, e, fwd)
                depth[v] = depth[u] + 1
                queue.append(v)

    def _split(self, a: str, b: str, edge: Edge) -> None:
        """Component bookkeeping after removing an edge a–b: still connected (one edge fewer), or
        split, the side found first to be closed off moving to a new component. Two
        breadth-first searches take turns, so the work is bounded by the smaller side (or by
        the detour that keeps a and b connected)."""
        cid = self._comp_of[a]
        comp = self._comps[cid]
        pa, pb = self._parent.get(a), self._parent.get(b)
        child = a if pa is not None and pa[1] is edge else (
            b if pb is not None and pb[1] is edge else None)
        if child is None and not comp.dirty:
            comp.edges -= 1  # an edge off the spanning tree: never a bridge
            return
        side, visits = _closed_side(self._adj, a, b)
        self.stats["component_visits"] += visits
        if side is None:
            comp.edges -= 1
            comp.dirty = True  # a tree edge with a detour: the forest needs a repair
            return
        inner = sum(len(self._adj[n]) for n in side) // 2
        new = next(self._comp_ids)
        self._comps[new] = _Component(side, inner, comp.dirty)
        for node in side:
            self._comp_of[node] = new
        comp.nodes -= side
        comp.edges -= inner + 1
        # the child's subtree is its own tree now, rooted at the child (depths stay consistent)
        if child is not None:
            self._parent[child] = None

    def _check_source(self, frm: str, to: str, source: Any) -> None:
        rt = self.relation_type
        if isinstance(source, StateVariable | Timeline):
            if source.relation_type is not rt:
                kind = "state variable" if isinstance(source, StateVariable) else "timeline"
                raise InvalidRelationshipError(
                    f"GSV {self.name!r} holds {rt.__name__} relationships; {kind} "
                    f"{source.name!r} for edge {frm}→{to} holds {source.relation_type.__name__}"
                )
            return
        if not isinstance(source, Relationship):
            raise InvalidRelationshipError(
                f"edge {frm}→{to}: the source must be a {rt.__name__} value, a "
                f"gsv.StateVariable or a timeline; got {type(source).__name__}"
            )
        if type(source) is not rt:
            raise InvalidRelationshipError(
                f"GSV {self.name!r} holds {rt.__name__} relationships; got "
                f"{type(source).__name__} for edge {frm}→{to}"
            )
        if not source.single:
            raise InvalidRelationshipError(
                f"edge {frm}→{to}: a constant source must be a single value (batch shape ()), "
                f"got batch shape {source.shape}; use a StateVariable for values over time"
            )
        if not source.is_known:
            raise InvalidRelationshipError(
                f"edge {frm}→{to}: a direct relationship must be known; leave the edge out instead"
            )

    def remove_edge(self, edge: Edge) -> None:
        """Remove an edge (and its dependencies); its nodes stay."""
        _edge_arg(edge, "remove_edge")
        with self._lock:
            if self._edges.get(edge.id) is not edge:
                raise UnknownEdgeError(
                    f"edge {edge.label()} is not in GSV {self.name!r} (already removed, or from "
                    f"another GSV); it has {len(self._edges)} edges"
                )
            self._busy += 1
            try:
                self._drop_edge(edge)
            finally:
                self._version += 1
                self._busy -= 1

    def _drop_edge(self, edge: Edge) -> None:
        if any(edge.id in k for k in self._deps):
            self._deps = {k: v for k, v in self._deps.items() if edge.id not in k}
        self._unlink(edge)
        if self._listeners:
            self._tell("_edge_removed", edge)
        edge._owner = None

    def remove_node(self, node: str) -> None:
        """Remove a node and every edge touching it."""
        self._check_node(node)
        with self._lock:
            if node not in self._adj:
                self._check_node(node)  # removed meanwhile by another thread
            self._busy += 1
            try:
                for edge, _, _ in self._adj[node]:
                    if self._edges.get(edge.id) is edge:
                        self._drop_edge(edge)
                self._forget_node(node)
                if self._listeners:
                    self._tell("_node_removed", node)
            finally:
                self._version += 1
                self._busy -= 1

    def set_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
        """Set the cross-covariance ``E[xi_e1 xi_e2^T]`` between two of its edges (constant, or
        a :class:`~gsv.timelines.MatrixTimeline`). The pair's joint covariance is checked here;
        the joint covariance of a whole derivation is checked when it is assembled. To check a
        group of dependencies as a whole on insertion, use :meth:`set_dependencies`."""
        c = self._validate_dependency(e1, e2, cross_covariance)
        with self._lock:
            deps = dict(self._deps)
            _store_dependency(deps, e1, e2, c)
            self._deps = deps
            self._version += 1

    def set_dependencies(self, dependencies: dict[tuple[Edge, Edge], Any]) -> None:
        """Set several dependencies at once, validated together: every group of constant edges
        they correlate must have a positive semi-definite joint covariance. All or nothing."""
        if not isinstance(dependencies, dict):
            raise ArgumentTypeError(
                "set_dependencies takes a dict {(edge1, edge2): cross_covariance}; got "
                f"{_show(dependencies)}"
            )
        for key in dependencies:
            if not (isinstance(key, tuple) and len(key) == 2):
                raise ArgumentTypeError(
                    f"set_dependencies: each key must be a pair of edges; got {_show(key)}"
                )
        checked = [(e1, e2, self._validate_dependency(e1, e2, c))
                   for (e1, e2), c in dependencies.items()]
        with self._lock:
            table = dict(self._deps)
            for e1, e2, c in checked:
                _store_dependency(table, e1, e2, c)
            self._validate_group(table, [(e1, e2) for e1, e2, _ in checked])
            self._deps = table
            self._version += 1

    def remove_dependency(self, e1: Edge, e2: Edge) -> None:
        _edge_arg(e1, "remove_dependency")
        _edge_arg(e2, "remove_dependency")
        key = (min(e1.id, e2.id), max(e1.id, e2.id))
        with self._lock:
            if key not in self._deps:
                raise UnknownEdgeError(
                    f"no dependency between {e1.label()} and {e2.label()} in GSV {self.name!r}"
                )
            self._deps = {k: v for k, v in self._deps.items() if k != key}
            self._version += 1

    # ------------------------------------------------------------------ paths in trees
    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None:
        """From the component tables: ``(None,)`` when ``frm`` and ``to`` are in different
        components, ``(path,)`` when they share a tree component (its only simple path, by a
        bidirectional search), None when their component has cycles (or a writer is busy)."""
        version = self._version
        if self._busy:
            return None
        ca, cb = self._comp_of.get(frm), self._comp_of.get(to)
        comp = self._comps.get(ca) if ca is not None else None
        if ca is None or cb is None or comp is None:
            return None
        if ca != cb:
            out: tuple[tuple[Hop, ...] | None] | None = (None,)
        elif comp.edges == len(comp.nodes) - 1:
            if comp.dirty:
                self._repair(ca)
                return None
            self.stats["tree_searches"] += 1
            out = self._walk(frm, to, len(comp.nodes))
        else:
            out = None
        if self._busy or self._version != version:
            return None  # the tables moved while we read them: search instead
        return out

    def _walk(self, frm: str, to: str, bound: int) -> tuple[tuple[Hop, ...]] | None:
        """Up the spanning forest from both nodes to their common ancestor (O(depth)); None if
        the pointers do not lead there within ``bound`` steps (a writer moved them)."""
        par, dep = self._parent, self._depth
        up: list[Hop] = []
        down: list[Hop] = []
        a, b = frm, to
        try:
            for _ in range(2 * bound + 2):
                if a == b:
                    return (tuple(up + down[::-1]),)
                da, db = dep[a], dep[b]
                if da >= db:
                    pa = par[a]
                    if pa is None:
                        return None
                    up.append(Hop(pa[1], not pa[2]))
                    a = pa[0]
                if db > da or (da == db and a != b):
                    pb = par[b]
                    if pb is None:
                        return None
                    down.append(Hop(pb[1], pb[2]))
                    b = pb[0]
        except KeyError:
            return None
        return None

    def _repair(self, cid: int) -> None:
        """Rebuild the spanning forest of a component whose tree edge was removed while a detour
        kept it connected (O(component), once, when it is next queried as a tree)."""
        with self._lock:
            comp = self._comps.get(cid)
            if comp is None or not comp.dirty:
                return
            self._busy += 1
            try:
                root = next(iter(comp.nodes))
                self._parent[root] = None
                self._depth[root] = 0
                self._span(root, None)
                self.stats["component_visits"] += len(comp.nodes)
                comp.dirty = False
            finally:
                self._version += 1
                self._busy -= 1

    def _cycle_rank(self, node: str) -> int | None:
        version = self._version
        if self._busy:
            return None
        cid = self._comp_of.get(node)
        comp = None if cid is None else self._comps.get(cid)
        rank = None if comp is None else comp.edges - len(comp.nodes) + 1
        if self._busy or self._version != version:
            return None
        return rank

    def _component_size(self, node: str) -> int | None:
        cid = self._comp_of.get(node)
        comp = None if cid is None else self._comps.get(cid)
        return None if comp is None else len(comp.nodes)


class CompositeGSV(GSV):
    """A GSV made of other GSVs of the same relationship type, linked by nodes they share.

    Constituents may be basis GSVs or composites, to any depth. Changes in a constituent are
    visible at once. Dependencies between edges of *different* constituents are none by default
    (separate estimators); ``set_dependency`` on the composite adds them.

    Scale: the composite keeps a private merged graph (a *shadow* basis GSV holding the very
    edges of its basis GSVs, their owner unchanged) with its own components and spanning
    forest. Each basis GSV tells the composites holding it (weakly referenced) of every node
    and edge it adds or removes, inside its lock and before its version bump, so a topology
    change costs the composite what it costs the basis, not a rebuild; adding or removing a
    constituent costs the edges of the basis GSVs entering or leaving (or, when fewer, of those
    staying: the merged graph is then built anew and swapped in). Nodes are listed in the order
    they entered the merged graph. Lock order: constituent changes (one module lock) → a basis
    GSV's lock → the shadow's lock, never the reverse.
    """

    def __init__(self, name: str, constituents: Iterable[GSV]) -> None:
        if isinstance(constituents, GSV):
            raise ArgumentTypeError(
                f"composite {name!r}: constituents must be a list of GSVs; got one GSV "
                f"({constituents.name!r}): write [{constituents.name}]"
            )
        try:
            cons = list(constituents)
        except TypeError:
            raise ArgumentTypeError(
                f"composite {name!r}: constituents must be a list of GSVs; got "
                f"{_show(constituents)}"
            ) from None
        rt = _common_type(name, cons)
        super().__init__(name, rt)
        _check_constituents(self, cons)
        self._constituents: list[GSV] = cons
        self._lock = threading.RLock()
        self._deps: dict[tuple[int, int], np.ndarray[Any, np.dtype[np.float64]]] = {}
        self._version = 0
        self._dep_cache: tuple[Any, DependencyTable] | None = None
        #: the merged graph of the basis GSVs: their edges, its own components and forest
        self._shadow = BasisGSV(name, rt)
        #: how many attached basis GSVs hold each node (it leaves the shadow at 0)
        self._node_refs: dict[str, int] = {}
        #: the basis GSVs whose edges are in the shadow (each once)
        self._attached: tuple[BasisGSV, ...] = ()
        #: the composites holding this one directly (weakly), told when its constituents change
        self._parents: tuple[weakref.ref[CompositeGSV], ...] = ()
        #: work counters of the merged graph (as BasisGSV.stats), for tests
        self.stats = self._shadow.stats
        with _STRUCTURE_LOCK:
            for c in cons:
                if isinstance(c, CompositeGSV):
                    c._parents = (*c._parents, weakref.ref(self))
            self._resync()

    @property
    def constituents(self) -> tuple[GSV, ...]:
        return tuple(self._constituents)

    def add_constituent(self, gsv: GSV) -> None:
        """Link another GSV of the same relationship type into this composite."""
        if not isinstance(gsv, GSV):
            raise ArgumentTypeError(f"a constituent must be a GSV; got {_show(gsv)}")
        if gsv.relation_type is not self.relation_type:
            raise InvalidRelationshipError(
                f"composite {self.name!r} holds {self.relation_type.__name__} relationships; "
                f"GSV {gsv.name!r} holds {gsv.relation_type.__name__}"
            )
        with _STRUCTURE_LOCK, self._lock:
            _check_constituents(self, [*self._constituents, gsv])
            self._constituents = [*self._constituents, gsv]
            if isinstance(gsv, CompositeGSV):
                gsv._parents = (*gsv._parents, weakref.ref(self))
            self._resync()
            self._version += 1

    def remove_constituent(self, gsv: GSV) -> None:
        if not isinstance(gsv, GSV):
            raise ArgumentTypeError(f"a constituent is a GSV; got {_show(gsv)}")
        with _STRUCTURE_LOCK, self._lock:
            if not any(gsv is c for c in self._constituents):
                raise TopologyError(f"GSV {gsv.name!r} is not a constituent of {self.name!r}")
            self._constituents = [c for c in self._constituents if c is not gsv]
            if isinstance(gsv, CompositeGSV):
                gsv._parents = tuple(r for r in gsv._parents
                                     if r() is not self and r() is not None)
            self._resync()
            self._version += 1

    # ------------------------------------------------------------------ the merged graph
    def _resync(self) -> None:
        """After a constituent change (under the module lock): attach the basis GSVs that
        entered this composite and detach those that left, here and in every composite that
        holds it; versions are bumped by the caller afterwards."""
        todo: list[CompositeGSV] = [self]
        done: list[CompositeGSV] = []
        while todo:
            comp = todo.pop()
            if any(comp is d for d in done):
                continue
            done.append(comp)
            new = comp._basis_gsvs()
            old = comp._attached
            leaving = [b for b in old if not any(b is x for x in new)]
            entering = [b for b in new if not any(b is x for x in old)]
            staying = sum(len(b._edges) for b in new if any(b is x for x in old))
            if sum(len(b._edges) for b in (*leaving, *entering)) > staying:
                comp._rebuild(old, new)  # cheaper than edge by edge: build a new merged graph
            else:
                for b in leaving:
                    comp._detach(b)
                for b in entering:
                    comp._attach(b)
            comp._attached = tuple(new)
            todo.extend(p for p in (r() for r in comp._parents) if p is not None)

    def _rebuild(self, old: Sequence[BasisGSV], new: Sequence[BasisGSV]) -> None:
        """Replace the merged graph by one built from ``new``: the largest basis GSV's tables
        copied, the others' edges inserted. All the basis GSVs' locks are held meanwhile (no
        change can be told half-way); readers keep the old graph until the new one is
        published by one assignment. Only called under the module lock, so no other thread
        holds two basis locks at once."""
        sh = BasisGSV(self.name, self.relation_type)
        sh.stats = self.stats
        refs: dict[str, int] = {}
        both = [*old, *(b for b in new if not any(b is x for x in old))]
        with contextlib.ExitStack() as stack:
            for b in both:
                stack.enter_context(b._lock)
            for b in both:
                b._listeners = tuple(r for r in b._listeners
                                     if r() is not self and r() is not None)
            first = max(new, key=lambda b: len(b._edges), default=None)
            if first is not None:
                sh._copy_tables(first)
                refs.update(dict.fromkeys(first._adj, 1))
            for b in new:
                b._listeners = (*b._listeners, weakref.ref(self))
                if b is first:
                    continue
                for node in b._adj:
                    n = refs.get(node, 0)
                    refs[node] = n + 1
                    if n == 0:
                        sh._new_node(node)
                for edge in b._edges.values():
                    sh._link(edge)
            self._node_refs = refs
            self._shadow = sh

    def _attach(self, b: BasisGSV) -> None:
        """Put a basis GSV's nodes and edges into the shadow and listen to its changes."""
        sh = self._shadow
        with b._lock, sh._lock:
            b._listeners = (*(r for r in b._listeners if r() is not None), weakref.ref(self))
            sh._busy += 1
            try:
                if not sh._adj:  # the first basis GSV (a new composite): copy its tables
                    sh._copy_tables(b)
                    self._node_refs.update(dict.fromkeys(b._adj, 1))
                    return
                for node in b._adj:
                    self._count_node(node)
                for edge in b._edges.values():
                    sh._link(edge)
            finally:
                sh._version += 1
                sh._busy -= 1

    def _detach(self, b: BasisGSV) -> None:
        """Take a basis GSV's edges (and the nodes no other basis GSV holds) out of the shadow
        and stop listening to it."""
        sh = self._shadow
        with b._lock, sh._lock:
            b._listeners = tuple(r for r in b._listeners if r() is not self and r() is not None)
            sh._busy += 1
            try:
                for edge in b._edges.values():
                    sh._unlink(edge)
                for node in b._adj:
                    self._uncount_node(node)
            finally:
                sh._version += 1
                sh._busy -= 1

    def _count_node(self, node: str) -> None:
        n = self._node_refs.get(node, 0)
        self._node_refs[node] = n + 1
        if n == 0:
            self._shadow._new_node(node)

    def _uncount_node(self, node: str) -> None:
        n = self._node_refs[node] - 1
        if n:
            self._node_refs[node] = n
        else:
            del self._node_refs[node]
            self._shadow._forget_node(node)

    def _shadow_change(self, fn: Callable[[Any], None], item: Any) -> None:
        sh = self._shadow
        with sh._lock:
            sh._busy += 1
            try:
                fn(item)
            finally:
                sh._version += 1
                sh._busy -= 1

    # what a basis GSV tells its composites (under its lock, before its version bump)
    def _node_added(self, basis: BasisGSV, node: str) -> None:
        self._shadow_change(self._count_node, node)

    def _node_removed(self, basis: BasisGSV, node: str) -> None:
        self._shadow_change(self._uncount_node, node)

    def _edge_added(self, basis: BasisGSV, edge: Edge) -> None:
        self._shadow_change(self._shadow._link, edge)

    def _edge_removed(self, basis: BasisGSV, edge: Edge) -> None:
        self._shadow_change(self._shadow._unlink, edge)

    def _version_key(self) -> Any:
        return (self._version, tuple(c._version_key() for c in self._constituents))

    def _basis_gsvs(self) -> list[BasisGSV]:
        out: list[BasisGSV] = []
        for c in self._constituents:
            for b in c._basis_gsvs():
                if not any(b is x for x in out):
                    out.append(b)
        return out

    def _adjacency(self) -> Adjacency:
        return self._shadow._adj

    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None:
        return self._shadow._tree_path(frm, to)

    def _cycle_rank(self, node: str) -> int | None:
        return self._shadow._cycle_rank(node)

    def _component_size(self, node: str) -> int | None:
        return self._shadow._component_size(node)

    def _dependency_table(self) -> DependencyTable:
        key = self._version_key()
        if self._dep_cache is not None and self._dep_cache[0] == key:
            return self._dep_cache[1]
        table: dict[tuple[int, int], np.ndarray[Any, np.dtype[np.float64]]] = {}
        for c in self._constituents:
            table.update(c._dependency_table())
        table.update(self._deps)
        self._dep_cache = (key, table)
        return table

    def set_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
        """Set a cross-covariance between two edges anywhere in this composite."""
        c = self._validate_dependency(e1, e2, cross_covariance)
        with self._lock:
            deps = dict(self._deps)
            _store_dependency(deps, e1, e2, c)
            self._deps = deps
            self._version += 1


#: Serializes changes of composites' constituents (rare), so that the basis GSVs attached to
#: every composite, nested or not, follow them without lock-order cycles.
_STRUCTURE_LOCK = threading.RLock()


@dataclass
class _Component:
    """A connected component of a basis GSV: its nodes and how many edges it holds."""

    nodes: set[str]
    edges: int
    #: its part of the spanning forest is stale (rebuilt when next needed)
    dirty: bool = False


def _closed_side(adj: Adjacency, a: str, b: str) -> tuple[set[str] | None, int]:
    """Whether ``a`` and ``b`` are connected: ``(None, visits)`` if so, else ``(side, visits)``
    with the nodes of the side that was closed off first. Two breadth-first searches take one
    node each in turn, so the work is at most twice the smaller side (or the detour)."""
    seen = ({a}, {b})
    queues = (deque([a]), deque([b]))
    visits = 0
    while True:
        for k in (0, 1):
            mine, other, q = seen[k], seen[1 - k], queues[k]
            u = q.popleft()
            visits += 1
            for _, v, _ in adj.get(u, ()):
                if v in other:
                    return None, visits
                if v not in mine:
                    mine.add(v)
                    q.append(v)
            if not q:
                return mine, visits


def _snapshot(adj: Any) -> list[Any]:
    """The keys of an adjacency mapping, copied at once (``dict.copy`` is atomic, also on
    free-threaded CPython); iterating a dict another thread grows would raise."""
    if isinstance(adj, dict):
        return list(adj.copy())
    return list(adj)


def _store_dependency(
    table: dict[tuple[int, int], np.ndarray[Any, np.dtype[np.float64]]],
    e1: Edge,
    e2: Edge,
    c: np.ndarray[Any, np.dtype[np.float64]],
) -> None:
    if e1.id < e2.id:
        table[(e1.id, e2.id)] = c
    else:
        t = np.array(c.T)
        t.flags.writeable = False
        table[(e2.id, e1.id)] = t


def _check_node_name(node: Any) -> None:
    if not isinstance(node, str) or not node:
        raise TopologyError(f"a node name must be a non-empty string; got {node!r}")


def _common_type(name: str, cons: Sequence[GSV]) -> type[Relationship]:
    if not cons:
        raise TopologyError(f"composite {name!r} needs at least one constituent GSV")
    for c in cons:
        if not isinstance(c, GSV):
            raise ArgumentTypeError(
                f"composite {name!r}: constituents must be GSVs; got {_show(c)}"
            )
    rt = cons[0].relation_type
    for c in cons[1:]:
        if c.relation_type is not rt:
            raise InvalidRelationshipError(
                f"composite {name!r}: constituents must share one relationship type; "
                f"{cons[0].name!r} holds {rt.__name__}, {c.name!r} holds "
                f"{c.relation_type.__name__}"
            )
    return rt


def _descendants(g: GSV) -> list[GSV]:
    out: list[GSV] = []
    if isinstance(g, CompositeGSV):
        for c in g._constituents:
            out.append(c)
            out.extend(_descendants(c))
    return out


def _check_constituents(self: CompositeGSV, cons: Sequence[GSV]) -> None:
    for i, c in enumerate(cons):
        if c is self or self in _descendants(c):
            raise TopologyError(
                f"composite {self.name!r} cannot contain itself (through {c.name!r})"
            )
        if any(c is d for d in cons[:i]):
            raise TopologyError(f"composite {self.name!r}: GSV {c.name!r} is listed twice")


def _copy_derivations(d: Derivations) -> Derivations:
    out = Derivations(d)
    out.tried, out.rejected, out.unavailable, out.exhaustive = (
        d.tried, d.rejected, d.unavailable, d.exhaustive
    )
    out.candidates = list(getattr(d, "candidates", []))
    out.search_stats = d.search_stats
    out.utility_doc = d.utility_doc
    return out


#: Graphs of at most this many nodes are searched whole for did-you-mean suggestions (difflib);
#: larger ones only for names one edit away (bounded work whatever the graph's size).
_SUGGEST_ALL = 2000
_ALPHABET = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./: "


def _suggestions(name: str, adj: Any) -> list[str]:
    """Up to three known names close to ``name``."""
    if len(adj) <= _SUGGEST_ALL:
        try:
            known = list(adj)
        except RuntimeError:
            return []
        return difflib.get_close_matches(name, known, n=3)
    if len(name) > 64:
        return []
    letters = sorted(set(_ALPHABET) | set(name))
    cands = {name.lower(), name.upper(), name.title(), name.swapcase()}
    for i in range(len(name) + 1):
        head, tail = name[:i], name[i:]
        if tail:
            cands.add(head + tail[1:])  # deletion
            if len(tail) > 1:
                cands.add(head + tail[1] + tail[0] + tail[2:])  # transposition
        for c in letters:
            cands.add(head + c + tail)  # insertion
            if tail:
                cands.add(head + c + tail[1:])  # substitution
    found = [c for c in cands if c != name and c in adj]
    return difflib.get_close_matches(name, found, n=3, cutoff=0.0)


@dataclass
class _HintSet:
    """What ``avoid`` or ``prefer`` names: node names, edge ids, ids of basis GSVs."""

    nodes: set[str] = field(default_factory=set)
    edge_ids: set[int] = field(default_factory=set)

    def __bool__(self) -> bool:
        return bool(self.nodes or self.edge_ids)

    def touches(self, hop: Hop) -> bool:
        e = hop.edge
        return e.id in self.edge_ids or e.frm in self.nodes or e.to in self.nodes


def _show(x: Any) -> str:
    """A short description of a value for an error message."""
    if isinstance(x, np.ndarray):
        return f"an array of shape {x.shape} and dtype {x.dtype}"
    text = repr(x)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(x).__name__} {text}"


def _node_arg(node: Any, what: str) -> None:
    """A node argument must be hashable (a name); the GSV checks that it holds it."""
    if isinstance(node, str):
        return
    try:
        hash(node)
    except TypeError:
        raise ArgumentTypeError(
            f"{what} must be a node name (a string); got {_show(node)}"
        ) from None


_HINTS = ("search", "screen", "priority", "avoid", "prefer", "search_budget")


def _check_hint_names(hints: dict[str, Any], where: str) -> None:
    for k in hints:
        if k not in _HINTS:
            close = difflib.get_close_matches(k, _HINTS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ArgumentTypeError(
                f"{where}() got an unexpected keyword argument {k!r}{hint} (search hints: "
                f"{', '.join(_HINTS)})"
            )


def _edge_arg(e: Any, where: str) -> None:
    if not isinstance(e, Edge):
        raise ArgumentTypeError(
            f"{where} takes edges (what add_edge returned, or from gsv.edges); got {_show(e)}"
        )


def _count(x: Any, name: str, what: str) -> int:
    """A positive integer argument (numpy integers welcome, bools refused)."""
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | np.integer):
        raise ArgumentTypeError(f"{name} must be a positive integer ({what}); got {_show(x)}")
    if x < 1:
        raise InvalidArgumentError(f"{name} must be a positive integer ({what}); got {x!r}")
    return int(x)


def _check_method(method: Any, samples: Any) -> None:
    if not isinstance(method, str) or method not in _METHODS:
        raise InvalidArgumentError(
            f"method must be one of {', '.join(repr(m) for m in _METHODS)}; got {method!r}"
        )
    if method == "monte_carlo" and (
        isinstance(samples, bool | np.bool_) or not isinstance(samples, int | np.integer)
        or samples < 2
    ):
        raise InvalidArgumentError(
            f"samples must be an integer >= 2 (Monte Carlo draws); got {samples!r}"
        )


def _nonempty(items: Any) -> bool:
    if items is None:
        return False
    if isinstance(items, tuple | list | set | frozenset):
        return len(items) > 0
    return True  # anything else is resolved (and checked) as hints


def _bool_result(r: Any, who: str, about: Any) -> bool:
    """What ``accept`` or ``screen`` returned, as a bool; NaN, None, numbers other than 0 and 1
    and arrays of more than one value are refused."""
    if isinstance(r, bool | np.bool_):
        return bool(r)
    if isinstance(r, int | np.integer) and r in (0, 1):
        return bool(r)
    if isinstance(r, np.ndarray) and r.dtype == np.bool_ and r.size == 1:
        return bool(r.reshape(()))
    raise CallbackError(
        f"{who} must return True or False; it returned {_show(r)} for {about!r}"
    )


def _number_result(r: Any, who: str, about: Any) -> float:
    """What ``utility`` or ``priority`` returned, as one float; None, NaN, strings and arrays of
    more than one value are refused (-inf ranks a derivation last)."""
    if r is None or isinstance(r, str | bytes):
        raise CallbackError(
            f"{who} must return a number (higher is better; -inf ranks last); it returned "
            f"{_show(r)} for {about!r}"
        )
    try:
        arr = np.asarray(r, dtype=np.float64)
    except (TypeError, ValueError):
        raise CallbackError(
            f"{who} must return a number; it returned {_show(r)} for {about!r}"
        ) from None
    if arr.size != 1:
        raise CallbackError(
            f"{who} must return one number per derivation; got an array of shape {arr.shape} "
            f"for {about!r} (reduce it over the batch, e.g. with np.mean, or use per_time=True)"
        )
    val = float(arr.reshape(()))
    if np.isnan(val):
        raise CallbackError(
            f"{who} returned NaN for {about!r}; return -inf for a derivation to rank last"
        )
    return val


def _per_time_result(
    r: Any, who: str, shape: tuple[int, ...], about: Any, *, number: bool
) -> np.ndarray[Any, Any]:
    """A per-time callback result (a scalar, or an array broadcasting to the batch ``shape``
    without changing it) as an array of ``shape``: floats without NaN, or bools."""
    if r is None or isinstance(r, str | bytes):
        raise CallbackError(f"{who} returned {_show(r)} for {about!r}")
    try:
        arr = np.asarray(r)
    except (TypeError, ValueError):
        raise CallbackError(f"{who} returned {_show(r)} for {about!r}") from None
    try:
        ok_shape = np.broadcast_shapes(arr.shape, shape) == shape
    except ValueError:
        ok_shape = False
    if not ok_shape:
        raise CallbackError(
            f"{who} returned an array of shape {arr.shape}; expected one value, or one per time "
            f"(shape {shape}), for {about!r}"
        )
    if number:
        if arr.dtype.kind not in "biuf":
            raise CallbackError(f"{who} must return numbers; it returned {_show(r)}")
        out = np.broadcast_to(arr.astype(np.float64, copy=False), shape)
        if np.any(np.isnan(out)):
            raise CallbackError(
                f"{who} returned NaN for {about!r}; return -inf to rank a value last"
            )
        return out
    if arr.dtype == np.bool_ or (arr.dtype.kind in "iu" and np.all((arr == 0) | (arr == 1))):
        return np.broadcast_to(arr.astype(bool, copy=False), shape)
    raise CallbackError(
        f"{who} must return True or False (or one per time); it returned {_show(r)} for "
        f"{about!r}"
    )


__all__ = [
    "CACHE_SIZE",
    "DEFAULT_MAX_PATHS",
    "DEFAULT_SEARCH_BUDGET",
    "GSV",
    "BasisGSV",
    "CompositeGSV",
    "Derivations",
]
