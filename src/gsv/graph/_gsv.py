"""Graph state variables: basis GSVs, composites, and the queries they share.

A GSV's nodes are names (points of reference); each direct relationship is an :class:`Edge`
from ``frm`` to ``to`` holding ``R_frm_to``. Queries derive the relationship between any two nodes
by composing along a path (inverting edges walked backwards), and arbitrate between alternative
derivations exactly as section 5 of Bennett & Rasmussen (2002): an optional pass/fail criterion
``accept``, a utility function (higher is better; default :func:`most_certain`), and the ``n``
best, alone or together.

Candidate paths come from :func:`gsv.graph._search.simple_paths` (Yen's algorithm, fewest hops
first), at most ``max_paths`` of them; the returned list says how many were tried and whether
the enumeration was exhaustive. Path lists are cached per node pair, keyed by the topology
version, so they never go stale; values are evaluated at every query.

Every mutation validates first and changes nothing when it raises.
"""

from __future__ import annotations

import difflib
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import (
    CovarianceError,
    InvalidRelationshipError,
    NoAcceptableDerivationError,
    NoPathError,
    TimelineRangeError,
    TopologyError,
    UnknownEdgeError,
    UnknownNodeError,
)
from ..relations import Relationship, Transform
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
    most_certain,
)
from ._edge import Edge, Hop, Source
from ._points import express
from ._search import (
    Adjacency,
    PartialPath,
    SearchStats,
    best_first_paths,
    component,
    simple_paths,
)

#: Default bound on the number of candidate paths a query enumerates and evaluates.
DEFAULT_MAX_PATHS = 64

_PATH_CACHE_SIZE = 4096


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

    def explain(self) -> str:
        """Why each candidate was accepted (and ranked), rejected, or had no data."""
        lines = [f"{self.tried} candidate paths (exhaustive: {self.exhaustive})"]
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
        self._path_cache: dict[tuple[str, str, int], tuple[Any, list[tuple[Hop, ...]], bool]] = {}
        #: joint covariances of constant paths already checked, keyed by edge ids -> version
        self._joint_checked: dict[tuple[int, ...], Any] = {}
        self._result_cache: dict[tuple[str, str, int, int], tuple[Any, Derivations]] = {}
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
        return tuple(self._adjacency().keys())

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Every edge, in the order added (constituents in order for a composite)."""
        out: list[Edge] = []
        for b in self._basis_gsvs():
            out.extend(b._edges.values())
        return tuple(out)

    def has_node(self, node: str) -> bool:
        return node in self._adjacency()

    def __contains__(self, node: object) -> bool:
        return isinstance(node, str) and node in self._adjacency()

    def edges_of(self, node: str) -> tuple[Edge, ...]:
        """The edges touching ``node``."""
        self._check_node(node)
        return tuple(e for e, _, _ in self._adjacency()[node])

    def dependency(self, e1: Edge, e2: Edge, t: Any = None) -> Any:
        """The cross-covariance ``E[xi_e1 xi_e2^T]`` if one was set, else None; a time-varying
        one is evaluated at ``t`` (or returned as its MatrixTimeline when ``t`` is None)."""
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
        known = list(adj.keys())
        close = difflib.get_close_matches(str(node), known, n=3) if isinstance(node, str) else []
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        shown = ", ".join(known[:20]) + (f" (+{len(known) - 20} more)" if len(known) > 20 else "")
        raise UnknownNodeError(
            f"Unknown node {node!r} in GSV {self.name!r}{hint} "
            f"Known nodes: {shown if known else '(none)'}",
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
        ``accept`` and ``utility`` may return one value per time.

        ``method`` (``"first"``, ``"fourth"``, ``"monte_carlo"``) recomputes the chosen
        derivation's covariance (see :meth:`Derivation.evaluate`); arbitration itself uses the
        first-order covariance.
        """
        if (t is None and accept is None and utility is None and not hints and method == "first"
                and self.cache):
            hit = self._result_cache.get((frm, to, 1, max_paths))
            if hit is not None and hit[0] == self._version_key():
                return hit[1][0].value  # the cached answer of an all-constant query
        if per_time and t is not None and np.ndim(t) > 0:
            if method != "first":
                raise ValueError("per_time arbitration propagates covariance to first order only")
            return self._relationship_per_time(frm, to, t, accept, utility, max_paths)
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
        ``hints`` are those of :meth:`derivations` (search, screen, priority, avoid, prefer)."""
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
    ) -> Derivations:
        """The ``n`` best derivations of ``R_frm_to`` at ``t``, best first.

        Candidates are simple paths, fewest hops first, at most ``max_paths``. Each is evaluated
        at ``t``; ``accept(d) -> bool`` drops those that fail; the rest are ranked by
        ``utility(d) -> float`` (higher is better; default: most certain, i.e. smallest covariance
        trace), ties broken by fewer hops, then by enumeration order. A candidate with an edge
        that has no value at ``t`` (outside its timeline) is skipped. ``.explain()`` on the
        result says why each candidate was accepted, rejected or ranked.

        Search hints (paper section 5): ``screen(partial) -> bool`` drops partial paths (and all
        their extensions); ``priority(partial) -> float`` orders their exploration, lower first
        (an A* cost); ``avoid`` and ``prefer`` take nodes, edges or constituent GSVs (avoid
        screens them out; prefer explores through them first). ``search`` is a user algorithm:
        an object with ``paths(gsv, frm, to, t=..., screen=..., priority=...)`` yielding paths as
        tuples of hops.
        """
        hinted = search is not None or screen or priority or avoid or prefer
        if hinted:
            return self._arbitrate(
                frm, to, n, accept, utility, max_paths,
                lambda hops: Derivation(self, frm, to, hops, t),
                self._hinted_paths(frm, to, t, max_paths, search, screen, priority, avoid,
                                   prefer),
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
            if len(self._result_cache) >= _PATH_CACHE_SIZE:
                self._result_cache.clear()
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
        from ._points import check_quantity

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
    ) -> Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats]]:
        avoid_t = tuple(avoid)
        prefer_t = tuple(prefer)

        def touches(hop: Hop, items: tuple[Any, ...]) -> bool:
            e = hop.edge
            for x in items:
                if isinstance(x, str):
                    if x in (e.frm, e.to):
                        return True
                elif isinstance(x, Edge):
                    if x is e:
                        return True
                elif isinstance(x, GSV):
                    if e.gsv in x._basis_gsvs():
                        return True
                else:
                    raise TypeError(
                        f"avoid/prefer take node names, edges or GSVs; got {type(x).__name__}"
                    )
            return False

        scr = screen
        if avoid_t:
            def scr(p: PartialPath) -> bool:
                assert p.hop is not None
                if touches(p.hop, avoid_t):
                    return False
                return screen(p) if screen is not None else True
        prio = priority
        if prefer_t:
            base = priority or (lambda p: float(len(p)))

            def prio(p: PartialPath) -> float:
                bonus = sum(1 for h in p.hops if touches(h, prefer_t))
                return base(p) - 1.0 * bonus  # a preferred hop costs nothing

        def source() -> tuple[list[tuple[Hop, ...]], bool, SearchStats]:
            stats = SearchStats()
            if search is not None:
                gen: Iterable[tuple[Hop, ...]] = search.paths(
                    self, frm, to, t=t, screen=scr, priority=prio
                )
            else:
                gen = best_first_paths(
                    self._adjacency(), frm, to, t=t,
                    sample=lambda hop, tt: hop.edge.value_at(tt, inverted=not hop.forward),
                    screen=scr, priority=prio, stats=stats,
                )
            paths: list[tuple[Hop, ...]] = []
            exhaustive = False
            for p in gen:
                paths.append(tuple(p))
                if len(paths) == max_paths:
                    break
            else:
                exhaustive = True
            return paths, exhaustive, stats

        return source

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
        self._check_node(frm)
        self._check_node(to)
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive integer (how many derivations); got {n!r}")
        if isinstance(max_paths, bool) or not isinstance(max_paths, int) or max_paths < 1:
            raise ValueError(f"max_paths must be a positive integer; got {max_paths!r}")
        if frm == to:
            d = build(())
            d.utility = (utility or most_certain)(d)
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
        score = utility or most_certain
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
            if accept is not None and not accept(d):
                rejected += 1
                log.append(Candidate(nodes, hops, "rejected by accept", None, ""))
                continue
            u = _as_utility(score(d))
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
        return out

    def _relationship_per_time(
        self,
        frm: str,
        to: str,
        t: Any,
        accept: Accept | None,
        utility: Utility | None,
        max_paths: int,
    ) -> Relationship:
        self._check_node(frm)
        self._check_node(to)
        tt = as_times(t, "relationship")
        if frm == to:
            return self.relation_type.identity(tt.shape)
        paths, _ = self._paths(frm, to, max_paths)
        if not paths:
            self._raise_no_path(frm, to)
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
            ok = np.ones(d.value.shape, dtype=bool)
            if accept is not None:
                ok = np.broadcast_to(np.asarray(accept(d), dtype=bool), d.value.shape)
            if utility is None:
                u = _per_time_certainty(d.value)
            else:
                u = np.broadcast_to(np.asarray(utility(d), dtype=np.float64), d.value.shape)
                if np.any(np.isnan(u)):
                    raise ValueError("utility returned NaN; return -inf to rank a value last")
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
            found[idx] = (avail, d.value)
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
                parts.append((mask, value[pick] if value.shape != () else value))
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
        gen = simple_paths(self._adjacency(), frm, to)
        paths: list[tuple[Hop, ...]] = []
        exhaustive = False  # True only when the enumeration ran out before max_paths
        for p in gen:
            paths.append(p)
            if len(paths) == max_paths:
                break
        else:
            exhaustive = True
        if len(self._path_cache) >= _PATH_CACHE_SIZE:
            self._path_cache.clear()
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
        for root in adj:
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

    def _raise_no_path(self, frm: str, to: str) -> None:
        adj = self._adjacency()
        a = component(adj, frm)
        b = component(adj, to)
        raise NoPathError(
            f"No path from {frm!r} to {to!r} in GSV {self.name!r}: they are in different "
            f"components ({frm!r} in one of {len(a)} node{'s' * (len(a) != 1)}, {to!r} in one of "
            f"{len(b)} node{'s' * (len(b) != 1)}); add an edge joining them"
        )

    def components(self) -> list[set[str]]:
        """The connected components, as sets of node names."""
        adj = self._adjacency()
        seen: set[str] = set()
        out = []
        for node in adj:
            if node not in seen:
                c = component(adj, node)
                seen |= c
                out.append(c)
        return out

    # ------------------------------------------------------------------ dependencies
    def _validate_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> Any:
        for e in (e1, e2):
            if not isinstance(e, Edge):
                raise UnknownEdgeError(f"set_dependency takes edges; got {type(e).__name__}")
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
    the same two nodes. Nodes and edges can be added and removed at any time.
    """

    def __init__(self, name: str, relation_type: type[Relationship]) -> None:
        super().__init__(name, relation_type)
        self._adj: dict[str, list[tuple[Edge, str, bool]]] = {}
        self._edges: dict[int, Edge] = {}
        self._deps: dict[tuple[int, int], np.ndarray[Any, np.dtype[np.float64]]] = {}
        self._version = 0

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
        if node not in self._adj:
            self._adj[node] = []
            self._version += 1
        return node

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
        if frm == to:
            raise TopologyError(
                f"self-edge {frm!r}→{to!r} rejected: a node's relationship to itself is always "
                "the identity"
            )
        self._check_source(frm, to, source)
        edge = Edge(frm, to, source, self, name)
        self._adj.setdefault(frm, []).append((edge, to, True))
        self._adj.setdefault(to, []).append((edge, frm, False))
        self._edges[edge.id] = edge
        self._version += 1
        return edge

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
        if not isinstance(edge, Edge) or self._edges.get(edge.id) is not edge:
            what = edge.label() if isinstance(edge, Edge) else repr(edge)
            raise UnknownEdgeError(
                f"edge {what} is not in GSV {self.name!r} (already removed, or from another "
                f"GSV); it has {len(self._edges)} edges"
            )
        self._adj[edge.frm] = [x for x in self._adj[edge.frm] if x[0] is not edge]
        self._adj[edge.to] = [x for x in self._adj[edge.to] if x[0] is not edge]
        del self._edges[edge.id]
        for key in [k for k in self._deps if edge.id in k]:
            del self._deps[key]
        edge._owner = None
        self._version += 1

    def remove_node(self, node: str) -> None:
        """Remove a node and every edge touching it."""
        self._check_node(node)
        for edge, _, _ in list(self._adj[node]):
            if edge.id in self._edges:
                self.remove_edge(edge)
        del self._adj[node]
        self._version += 1

    def set_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
        """Set the cross-covariance ``E[xi_e1 xi_e2^T]`` between two of its edges (constant, or
        a :class:`~gsv.timelines.MatrixTimeline`). The pair's joint covariance is checked here;
        the joint covariance of a whole derivation is checked when it is assembled. To check a
        group of dependencies as a whole on insertion, use :meth:`set_dependencies`."""
        c = self._validate_dependency(e1, e2, cross_covariance)
        _store_dependency(self._deps, e1, e2, c)
        self._version += 1

    def set_dependencies(self, dependencies: dict[tuple[Edge, Edge], Any]) -> None:
        """Set several dependencies at once, validated together: every group of constant edges
        they correlate must have a positive semi-definite joint covariance. All or nothing."""
        checked = [(e1, e2, self._validate_dependency(e1, e2, c))
                   for (e1, e2), c in dependencies.items()]
        table = dict(self._dependency_table())
        for e1, e2, c in checked:
            _store_dependency(table, e1, e2, c)
        self._validate_group(table, [(e1, e2) for e1, e2, _ in checked])
        for e1, e2, c in checked:
            _store_dependency(self._deps, e1, e2, c)
        self._version += 1

    def remove_dependency(self, e1: Edge, e2: Edge) -> None:
        key = (min(e1.id, e2.id), max(e1.id, e2.id))
        if key not in self._deps:
            raise UnknownEdgeError(
                f"no dependency between {e1.label()} and {e2.label()} in GSV {self.name!r}"
            )
        del self._deps[key]
        self._version += 1


class CompositeGSV(GSV):
    """A GSV made of other GSVs of the same relationship type, linked by nodes they share.

    Constituents may be basis GSVs or composites, to any depth. Changes in a constituent are
    visible at once. Dependencies between edges of *different* constituents are none by default
    (separate estimators); ``set_dependency`` on the composite adds them.
    """

    def __init__(self, name: str, constituents: Iterable[GSV]) -> None:
        cons = list(constituents)
        rt = _common_type(name, cons)
        super().__init__(name, rt)
        _check_constituents(self, cons)
        self._constituents: list[GSV] = cons
        self._deps: dict[tuple[int, int], np.ndarray[Any, np.dtype[np.float64]]] = {}
        self._version = 0
        self._adj_cache: tuple[Any, Adjacency] | None = None
        self._dep_cache: tuple[Any, DependencyTable] | None = None

    @property
    def constituents(self) -> tuple[GSV, ...]:
        return tuple(self._constituents)

    def add_constituent(self, gsv: GSV) -> None:
        """Link another GSV of the same relationship type into this composite."""
        if not isinstance(gsv, GSV):
            raise TopologyError(f"a constituent must be a GSV; got {type(gsv).__name__}")
        if gsv.relation_type is not self.relation_type:
            raise InvalidRelationshipError(
                f"composite {self.name!r} holds {self.relation_type.__name__} relationships; "
                f"GSV {gsv.name!r} holds {gsv.relation_type.__name__}"
            )
        _check_constituents(self, [*self._constituents, gsv])
        self._constituents.append(gsv)
        self._version += 1

    def remove_constituent(self, gsv: GSV) -> None:
        if gsv not in self._constituents:
            raise TopologyError(f"GSV {gsv.name!r} is not a constituent of {self.name!r}")
        self._constituents.remove(gsv)
        self._version += 1

    def _version_key(self) -> Any:
        return (self._version, tuple(c._version_key() for c in self._constituents))

    def _basis_gsvs(self) -> list[BasisGSV]:
        out: list[BasisGSV] = []
        for c in self._constituents:
            for b in c._basis_gsvs():
                if b not in out:
                    out.append(b)
        return out

    def _adjacency(self) -> Adjacency:
        key = self._version_key()
        if self._adj_cache is not None and self._adj_cache[0] == key:
            return self._adj_cache[1]
        adj: dict[str, list[tuple[Edge, str, bool]]] = {}
        for b in self._basis_gsvs():
            for node, lst in b._adj.items():
                adj.setdefault(node, []).extend(lst)
        self._adj_cache = (key, adj)
        return adj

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
        _store_dependency(self._deps, e1, e2, c)
        self._version += 1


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
            raise TopologyError(
                f"composite {name!r}: constituents must be GSVs; got {type(c).__name__}"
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
    return out


def _per_time_certainty(v: Relationship) -> np.ndarray[Any, np.dtype[np.float64]]:
    """Per-time default utility: minus the covariance trace; -inf where unknown."""
    u = np.zeros(v.shape) if v._cov is None else -np.trace(v._cov, axis1=-2, axis2=-1)
    out: np.ndarray[Any, np.dtype[np.float64]] = np.where(v.known, u, -np.inf)
    return out


def _as_utility(u: Any) -> float:
    arr = np.asarray(u, dtype=np.float64)
    if arr.size != 1:
        raise ValueError(
            f"utility must return one number per derivation; got an array of shape {arr.shape} "
            "(reduce it over the batch, e.g. with np.mean)"
        )
    val = float(arr.reshape(()))
    if np.isnan(val):
        raise ValueError("utility returned NaN; return -inf for a derivation to rank last")
    return val


__all__ = [
    "DEFAULT_MAX_PATHS",
    "GSV",
    "BasisGSV",
    "CompositeGSV",
    "Derivations",
]
