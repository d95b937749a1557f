"""Search hints (paper section 5): screen, priority, avoid, prefer and user search algorithms.

:func:`hinted_paths` validates a query's hints before any search starts and returns the function
that produces its candidate paths: a user ``search`` (each path it yields checked), the
fewest-hops enumeration without the avoided items, or a best-first search ordered by
``priority`` (and by ``prefer``), within a budget of expansions.
"""

from __future__ import annotations

import difflib
import inspect
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from ..errors import (
    ArgumentTypeError,
    CallbackError,
    InvalidArgumentError,
    SearchBudgetError,
    UnknownEdgeError,
    UnknownNodeError,
)
from ..graph import Edge, Graph, GraphView, Hop, show
from ._best_first import PartialPath, SearchStats, best_first_paths, fewest_hop_paths
from ._blocks import chain_paths
from ._callbacks import bool_result, number_result
from ._collect import take
from ._routes import best_route
from ._simple import (
    SPUR_FACTOR,
    SPUR_FLOOR,
    VisitBudget,
    search_adjacency,
    simple_paths,
    with_new_paths,
)

__all__ = [
    "DEFAULT_SEARCH_BUDGET",
    "HINTS",
    "PathSource",
    "check_hint_names",
    "enumeration_budget",
    "hinted_paths",
    "nonempty",
]

#: Default budget of a hinted (best-first) search: partial paths it may expand before it stops
#: and says so (:class:`gsv.SearchBudgetError` when it found no path yet).
DEFAULT_SEARCH_BUDGET = 100_000


def enumeration_budget(max_paths: int) -> int:
    """Expansions the A* enumeration of candidate paths may take before Yen's algorithm is used
    instead (generous for a grid: a few per path; dead-end-rich graphs fall back quickly)."""
    return 2000 + 100 * max_paths


HINTS = ("search", "screen", "priority", "avoid", "prefer", "search_budget")


def check_hint_names(hints: dict[str, Any], where: str) -> None:
    for k in hints:
        if k not in HINTS:
            close = difflib.get_close_matches(k, HINTS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ArgumentTypeError(
                f"{where}() got an unexpected keyword argument {k!r}{hint} (search hints: "
                f"{', '.join(HINTS)})"
            )


def nonempty(items: Any) -> bool:
    if items is None:
        return False
    if isinstance(items, tuple | list | set | frozenset):
        return len(items) > 0
    return True  # anything else is resolved (and checked) as hints


@dataclass
class HintSet:
    """What ``avoid`` or ``prefer`` names: node names, edge ids, ids of basis GSVs."""

    nodes: set[str] = field(default_factory=set)
    edge_ids: set[int] = field(default_factory=set)

    def __bool__(self) -> bool:
        return bool(self.nodes or self.edge_ids)

    def touches(self, hop: Hop) -> bool:
        e = hop.edge
        return e.id in self.edge_ids or e.frm in self.nodes or e.to in self.nodes


#: What produces a hinted query's candidates: ``(paths, exhaustive, stats)``.
PathSource = Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats]]


def hinted_paths(
    view: GraphView,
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
    route: Callable[[Any], float] | None = None,
) -> PathSource:
    """The candidate paths of a hinted query, validated before any search starts. ``route``
    (a route type's default utility of a value, for a query at a time without a user search
    or priority): the best route that satisfies ``screen`` and ``avoid`` is among the
    candidates (hints change what is explored, not which route is best)."""
    view._check_node(frm)
    view._check_node(to)
    if search is not None and not callable(getattr(search, "paths", None)):
        raise ArgumentTypeError(
            "search must be an object with a paths(gsv, frm, to, t=..., screen=..., "
            f"priority=...) method yielding paths; got {show(search)}"
        )
    if search is not None:
        try:
            inspect.signature(search.paths).bind(view, frm, to, t=t, screen=None, priority=None)
        except TypeError as exc:
            raise ArgumentTypeError(
                f"search.paths of {show(search)} cannot be called as paths(gsv, frm, to, t=..., "
                f"screen=..., priority=...) ({exc}): give it those keyword parameters (it may "
                "ignore screen and priority)"
            ) from None
        except ValueError:  # no signature to read (a builtin): it is called as it is
            pass
    for name, fn in (("screen", screen), ("priority", priority)):
        if fn is not None and not callable(fn):
            raise ArgumentTypeError(
                f"{name} must be a function of a partial path; got {show(fn)}"
            )
    banned = resolve_hint_items(view, avoid, "avoid")
    liked = resolve_hint_items(view, prefer, "prefer")
    for end in (frm, to):
        if end in banned.nodes:
            raise InvalidArgumentError(
                f"avoid names {end!r}, an end of the query {frm!r}→{to!r}: every path "
                "touches it"
            )
    return _HintedSearch(view, frm, to, t, max_paths, search, _checked_screen(screen),
                         _checked_priority(priority), banned, liked, budget,
                         route if search is None and priority is None else None)


def _checked_screen(
    screen: Callable[[PartialPath], bool] | None,
) -> Callable[[PartialPath], bool] | None:
    if screen is None:
        return None
    user = screen

    def checked(p: PartialPath) -> bool:
        return bool_result(user(p), "screen", p)

    return checked


def _checked_priority(
    priority: Callable[[PartialPath], float] | None,
) -> Callable[[PartialPath], float] | None:
    if priority is None:
        return None
    user = priority

    def checked(p: PartialPath) -> float:
        got = user(p)
        if isinstance(got, float | np.floating) and np.isnan(got) and not p.value.is_known:
            return math.inf  # a partial route whose value is unknown (walked where it has no
            # inverse): explored last, as it scores -inf once complete
        return number_result(got, "priority", p, lower_first=True)

    return checked


@dataclass
class _HintedSearch:
    """A hinted query's candidate paths (validated hints; called once per attempt)."""

    view: GraphView
    frm: str
    to: str
    t: Any
    max_paths: int
    search: Any
    screen: Callable[[PartialPath], bool] | None
    priority: Callable[[PartialPath], float] | None
    banned: HintSet
    liked: HintSet
    budget: int
    route: Callable[[Any], float] | None = None

    def scr(self, p: PartialPath) -> bool:
        """The user's screen, and avoid: a partial path through an avoided item is dropped."""
        assert p.hop is not None
        if self.banned.touches(p.hop):
            return False
        return self.screen(p) if self.screen is not None else True

    def prio(self, p: PartialPath) -> float:
        """The user's priority (or the hop count), a preferred hop costing nothing."""
        assert p.hop is not None
        parent = 0.0 if p.parent is None else p.parent.bonus
        p.bonus = parent + (1.0 if self.liked.touches(p.hop) else 0.0)
        base = self.priority(p) if self.priority is not None else float(len(p))
        return base - p.bonus

    def __call__(self) -> tuple[list[tuple[Hop, ...]], bool, SearchStats]:
        routed = self.route is not None and (self.screen is not None or bool(self.banned))
        try:
            paths, ended, stats = self._candidates()
        except SearchBudgetError:
            # the hinted enumeration ran out of budget: the best route may still be found
            # (each node expanded once), and answers alone
            best = self._best_route() if routed else None
            if best is None:
                raise
            return [best], False, SearchStats(budget_hit=True)
        if routed and not ended:
            best = self._best_route()
            if best is not None:
                paths = with_new_paths(paths, [best])
        return paths, ended, stats

    def _best_route(self) -> tuple[Hop, ...] | None:
        """The best route (of the route type's default utility) through what the screen and
        avoid leave."""
        assert self.route is not None
        return best_route(self.view, self.frm, self.to, self.t, self.route, self.budget,
                          screen=self.scr if self.banned else self.screen,
                          banned_nodes=self.banned.nodes, banned_edges=self.banned.edge_ids)

    def _candidates(self) -> tuple[list[tuple[Hop, ...]], bool, SearchStats]:
        stats = SearchStats()
        scr = self.scr if self.banned else self.screen
        prio = self.prio if self.liked else self.priority
        view, frm, to = self.view, self.frm, self.to
        gen: Iterable[Any]
        if self.search is not None:
            gen = self.search.paths(view, frm, to, t=self.t, screen=scr, priority=prio)
        elif self.screen is None and self.priority is None and not self.liked:
            # avoid only: exactly the paths through what it names are left out; fewest hops
            # first, by the A* enumeration (Yen's algorithm if that runs out of budget)
            # (within the blocks between frm and to, which hold every path: the same paths)
            adj = search_adjacency(view)
            fast = None
            if isinstance(adj, dict):
                expansions = enumeration_budget(self.max_paths)
                fast = chain_paths(view, adj, frm, to, self.max_paths, expansions, view.cache,
                                   self.banned.edge_ids, self.banned.nodes)
                if fast is None:  # a writer was busy: the whole graph
                    fast = fewest_hop_paths(adj, frm, to, self.max_paths, expansions,
                                            self.banned.edge_ids, self.banned.nodes)
            if fast is not None:
                return fast[0], fast[1], stats
            visits = VisitBudget(self.budget) if not isinstance(adj, dict) else None
            gen = simple_paths(adj, frm, to, self.banned.edge_ids, self.banned.nodes, visits)
            paths, ended, stats = self._collect(gen, stats)
            if visits is not None and (visits.hit or visits.cut):
                stats.budget_hit = True
                stats.expanded = visits.used
                if not paths:
                    raise SearchBudgetError(
                        f"the search from {frm!r} to {to!r} in GSV {view.name!r} stopped at "
                        f"its budget of {self.budget} expanded nodes before finding a path; a "
                        "path may exist: raise search_budget=, or give a priority that leads "
                        "to the goal (an A* cost)",
                        explored=visits.total, budget=self.budget,
                    )
                ended = False
            return paths, ended, stats
        else:
            gen = self._best_first(scr, prio, stats)
        return self._collect(gen, stats)

    def _best_first(
        self,
        scr: Callable[[PartialPath], bool] | None,
        prio: Callable[[PartialPath], float] | None,
        stats: SearchStats,
    ) -> Iterable[tuple[Hop, ...]]:
        adj = search_adjacency(self.view)
        both_ends = isinstance(adj, dict)
        liked = self.liked
        # prefer without a user priority: order by non-preferred hops, with an exact 0-1 lower
        # bound (same order as before, far fewer expansions)
        by_cost = bool(liked) and self.priority is None and both_ends
        return best_first_paths(
            adj, self.frm, self.to, t=self.t,
            sample=lambda hop, tt: hop.edge.value_at(tt, inverted=not hop.forward),
            screen=scr, priority=None if by_cost else prio, stats=stats,
            max_expansions=self.budget,
            # hops lower-bounded by the undirected distance to ``to`` (an admissible, consistent
            # A* heuristic: same order, far fewer expansions); needs the edges listed at both
            # ends, which an implicit graph does not do
            heuristic=(prio is None or by_cost) and both_ends,
            hop_cost=(lambda h: 0.0 if liked.touches(h) else 1.0) if by_cost else None,
            # one candidate wanted, ordered by the user's priority: A* proper, each node
            # expanded once (the first path found is the best for a consistent priority, cost
            # so far plus an admissible heuristic), not every partial path to it
            first_visit_only=self.max_paths == 1 and self.priority is not None,
            # an implicit graph may be infinite: no further path within a multiple of the
            # first's work ends the enumeration (not exhaustive)
            stall=None if both_ends else (SPUR_FACTOR, SPUR_FLOOR),
        )

    def _collect(
        self, gen: Any, stats: SearchStats
    ) -> tuple[list[tuple[Hop, ...]], bool, SearchStats]:
        """Up to ``max_paths`` of what the search yields (a user search's paths checked)."""
        view, frm, to = self.view, self.frm, self.to
        try:
            iterator = iter(gen)
        except TypeError:
            raise CallbackError(
                f"search.paths must return an iterable of paths; got {show(gen)}"
            ) from None
        if self.search is not None:
            banned = self.banned
            if banned:  # avoid holds for a user search too, whether or not it reads screen=
                iterator = (p for p in map(lambda p: checked_path(view, p, frm, to), iterator)
                            if not any(banned.touches(h) for h in p))
                paths, ended = take(iterator, self.max_paths)
            else:
                paths, ended = take(iterator, self.max_paths,
                                    lambda p: checked_path(view, p, frm, to))
            seen: set[tuple[tuple[int, bool], ...]] = set()
            distinct = []
            for path in paths:  # a path yielded twice is one candidate
                key = tuple((h.edge.id, h.forward) for h in path)
                if key not in seen:
                    seen.add(key)
                    distinct.append(path)
            paths = distinct
        else:
            paths, ended = take(iterator, self.max_paths)
        if stats.budget_hit and not paths:
            how = ("or give a priority that leads to the goal (an A* cost)"
                   if self.priority is None else
                   f"or pass max_paths=1: with max_paths={self.max_paths} the priority search "
                   "extends every partial path (alternatives through a node included); with "
                   "one it is A*, each node expanded once")
            raise SearchBudgetError(
                f"the search from {frm!r} to {to!r} in GSV {view.name!r} stopped at its "
                f"budget of {self.budget} expanded partial paths before finding a path "
                f"({stats.screened} screened out); a path may exist: raise search_budget=, "
                + how,
                explored=stats.expanded, budget=self.budget,
            )
        return paths, ended and not stats.budget_hit, stats


def resolve_hint_items(view: GraphView, items: Any, what: str) -> HintSet:
    """Check ``avoid``/``prefer`` items: node names of this GSV, its edges, or GSVs that are
    this one or its constituents; anything else is refused before the search starts."""
    if isinstance(items, str | Edge | Graph):
        items = (items,)
    try:
        seq = tuple(items)
    except TypeError:
        raise ArgumentTypeError(
            f"{what} takes a list of node names, edges or GSVs; got {show(items)}"
        ) from None
    out = HintSet()
    bases = None
    for x in seq:
        if isinstance(x, str):
            if x not in view:
                try:
                    view._check_node(x)
                except UnknownNodeError as exc:
                    raise UnknownNodeError(
                        f"{what}: {exc}", node=exc.node, suggestions=exc.suggestions
                    ) from None
            out.nodes.add(x)
        elif isinstance(x, Edge):
            if not view._holds(x):
                raise UnknownEdgeError(
                    f"{what}: edge {x.label()} is not in GSV {view.name!r} (removed, or of "
                    "another GSV)"
                )
            out.edge_ids.add(x.id)
        elif isinstance(x, Graph):
            bases = view._basis_graphs() if bases is None else bases
            mine = x._basis_graphs()
            if x is not cast(object, view) and not (mine and all(any(m is b for b in bases)
                                                   for m in mine)):
                raise InvalidArgumentError(
                    f"{what}: GSV {x.name!r} is not part of GSV {view.name!r}; its "
                    "constituents are: " + ", ".join(repr(b.name) for b in bases)
                )
            for b in mine:
                out.edge_ids.update(b._edge_map())
        elif _implicit_node(view, x):
            out.nodes.add(x)  # an implicit graph's node: any hashable its provider has
        else:
            raise ArgumentTypeError(
                f"{what} takes node names, edges or GSVs; got {show(x)}"
            )
    return out


def _implicit_node(view: GraphView, x: Any) -> bool:
    """``x`` is a node of ``view`` that is not a name: the nodes of an implicit graph may be
    any hashable (a grid cell's tuple) its provider has; a basis graph holds names only."""
    try:
        hash(x)
    except TypeError:
        return False
    return bool(x in view)


def checked_path(view: GraphView, p: Any, frm: str, to: str) -> tuple[Hop, ...]:
    """A path yielded by a user ``search``: a sequence of hops of this GSV, each starting
    where the previous one ended, from ``frm`` to ``to``."""
    try:
        raw = tuple(p)
    except TypeError:
        raise CallbackError(
            f"search.paths must yield paths (tuples of hops); got {show(p)}"
        ) from None
    if not raw:
        raise CallbackError(
            f"search.paths yielded an empty path for {frm!r}→{to!r} (two different nodes)"
        )
    hops: list[Hop] = []
    at = frm
    visited = {frm}
    for k, h in enumerate(raw):
        if not isinstance(h, Hop):
            if (isinstance(h, tuple) and len(h) == 2 and isinstance(h[0], Edge)
                    and isinstance(h[1], bool | np.bool_)):
                h = Hop(h[0], bool(h[1]))
            else:
                raise CallbackError(
                    f"search.paths yielded a path whose hop {k} is {show(h)}, not a "
                    "gsv.Hop (edge, forward)"
                )
        e = h.edge
        if not isinstance(e, Edge):
            raise CallbackError(
                f"search.paths: hop {k} holds {show(e)}, not an edge of GSV {view.name!r}"
            )
        if not view._holds(e):
            raise CallbackError(
                f"search.paths yielded hop {k}, {h!r}, whose edge is not in GSV "
                f"{view.name!r} (removed, or of another GSV)"
            )
        if h.start != at:
            raise CallbackError(
                f"search.paths yielded a path whose hops are not consecutive: hop {k}, "
                f"{h!r}, starts at {h.start!r}, but the path so far ends at {at!r} "
                f"(a path {frm!r}→{to!r})"
            )
        at = h.end
        if at in visited:  # candidates are simple paths: a loop only adds uncertainty
            raise CallbackError(
                f"search.paths yielded a path that visits {at!r} twice (hop {k}, {h!r}); "
                "derivations are simple paths, no node twice"
            )
        visited.add(at)
        hops.append(h)
    if at != to:
        raise CallbackError(
            f"search.paths yielded a path from {frm!r} that ends at {at!r}, not {to!r}"
        )
    return tuple(hops)


