"""Arbitration among alternative derivations (paper section 5): an optional pass/fail criterion
``accept``, a utility (higher is better; default: the relationship type's ``default_utility``),
the ``n`` best; or, with ``per_time=True``, the choice made at each time of a batch.

What user code returns is checked (:mod:`gsv.search`'s callback checks); a query that a
concurrent edge removal invalidated runs again on the new topology (a few times at most).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import BoolArray, FloatArray
from ..errors import (
    ArgumentTypeError,
    GSVError,
    NoAcceptableDerivationError,
    NoPathError,
    TimelineRangeError,
    TimeRequiredError,
    UnknownEdgeError,
)
from ..graph import GraphView, Hop, show
from ..relations import LinkCore, Relationship, TraversabilityCore
from ..search import (
    DEFAULT_SEARCH_BUDGET,
    PathCache,
    PathSource,
    SearchStats,
    best_route,
    best_routes,
    bool_result,
    candidate_paths,
    per_time_result,
    with_new_paths,
)
from ..timelines import merge
from ._derivation import Accept, Derivation, Utility
from ._sampling import edge_span
from ._utility import mean_utility, scorer

__all__ = [
    "Candidate", "Derivations", "arbitrate", "copy_derivations", "per_time", "routes_by_utility",
    "unhinted",
]

#: How many times a query restarts without locks when a concurrent removal took an edge of its
#: candidates (then it runs once more holding the writers off).
RETRIES = 4


@dataclass
class Candidate:
    """One candidate path of a query and what arbitration made of it."""

    path: tuple[str, ...]
    hops: tuple[Hop, ...]
    status: str  # "accepted", "rejected by accept", "no data at t", "time-varying (no t)"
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
        candidates = getattr(self, "candidates", [])
        # paths through the same nodes (parallel edges: two navigators of one frame pair) are
        # told apart by their hops
        seen: dict[tuple[Any, ...], int] = {}
        for c in candidates:
            seen[tuple(c.path)] = seen.get(tuple(c.path), 0) + 1
        for c in candidates:
            u = "" if c.utility is None else f"utility {c.utility:.6g}"
            rank = f"rank {c.rank}" if c.rank is not None else ""
            chosen = " ← chosen" if c.rank == 1 else ""
            extra = f" ({c.detail})" if c.detail else ""
            path = " → ".join(map(str, c.path))  # (an implicit graph's nodes: any hashable)
            if seen[tuple(c.path)] > 1:
                path += " via " + ", ".join(repr(h) for h in c.hops)
            lines.append(f"  {path:40s} {c.status:20s} {u:22s} {rank}{chosen}{extra}")
        return "\n".join(lines)


def copy_derivations(d: Derivations) -> Derivations:
    out = Derivations(d)
    out.tried, out.rejected, out.unavailable, out.exhaustive = (
        d.tried, d.rejected, d.unavailable, d.exhaustive
    )
    out.candidates = list(getattr(d, "candidates", []))
    out.search_stats = d.search_stats
    out.utility_doc = d.utility_doc
    return out


def check_callbacks(accept: Any, utility: Any) -> None:
    for name, fn in (("accept", accept), ("utility", utility)):
        if fn is not None and not callable(fn):
            raise ArgumentTypeError(f"{name} must be a function of a derivation; got {show(fn)}")


def retrying(view: GraphView, attempt_once: Callable[[], Any]) -> Any:
    """``attempt_once()``; if another thread removed an edge of a candidate meanwhile
    (UnknownEdgeError) and the topology moved, again on the new topology. After
    :data:`RETRIES` such losses (writers changing the topology faster than the query runs),
    once more with the graph's writers held off, so that a query always ends."""
    for _ in range(RETRIES):
        version = view._version_key()
        try:
            return attempt_once()
        except UnknownEdgeError:
            view._settle()
            if view._version_key() == version:
                raise
    with view._writers_held():
        return attempt_once()


def arbitrate(
    view: GraphView,
    frm: str,
    to: str,
    n: int,
    accept: Accept | None,
    utility: Utility | None,
    max_paths: int,
    build: Callable[[tuple[Hop, ...]], Derivation],
    paths: Callable[[], tuple[list[tuple[Hop, ...]], bool, SearchStats | None]],
    hinted: bool = False,
    tiebreak: Callable[[Derivation], float] | None = None,
    times: Any = None,
) -> Derivations:
    """The ``n`` best of the candidates ``paths()`` gives, each built by ``build``, ranked by
    utility, then ``tiebreak`` (lower first; none: 0), then fewer hops, then enumeration order
    (arguments checked by the caller)."""
    check_callbacks(accept, utility)
    view._check_node(frm)
    view._check_node(to)
    score = scorer(view.relation_type, utility)

    def once() -> Derivations:
        if frm == to:
            d = build(())
            d.utility = score(d)
            out = Derivations([d])
            out.tried, out.rejected, out.unavailable, out.exhaustive = 1, 0, 0, True
            return out
        found, exhaustive, stats = paths()
        if not found:
            if hinted and frm in view and to in view:
                why = (f"{stats.screened} partial paths screened out" if stats and
                       stats.screened else "every path there is goes through what avoid= "
                       "names, or the hinted search found none")
                raise NoPathError(
                    f"No path from {frm!r} to {to!r} in GSV {view.name!r} passes the search "
                    f"hints ({why})"
                )
            view._raise_no_path(frm, to)
        out = _rank(view, frm, to, n, found, exhaustive, accept, score, build, max_paths,
                    tiebreak, times)
        out.search_stats = stats
        if utility is None:
            out.utility_doc = f"{view.relation_type.core.default_utility_doc} (default)"
        return out

    result: Derivations = retrying(view, once)
    return result


def _rank(
    view: GraphView,
    frm: str,
    to: str,
    n: int,
    paths: list[tuple[Hop, ...]],
    exhaustive: bool,
    accept: Accept | None,
    score: Callable[[Derivation], float],
    build: Callable[[tuple[Hop, ...]], Derivation],
    max_paths: int,
    tiebreak: Callable[[Derivation], float] | None = None,
    times: Any = None,
) -> Derivations:
    """Build, screen and rank every candidate; the log says what became of each."""
    ranked: list[tuple[float, float, int, int, Derivation]] = []
    rejected = unavailable = 0
    first_range_error: TimelineRangeError | None = None
    first_time_error: TimeRequiredError | None = None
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
        except TimeRequiredError as exc:  # t=None: a path of constants may still answer
            unavailable += 1
            first_time_error = first_time_error or exc
            log.append(Candidate(nodes, hops, "time-varying (no t)", None, str(exc)))
            continue
        if accept is not None and not bool_result(accept(d), "accept", d):
            rejected += 1
            log.append(Candidate(nodes, hops, "rejected by accept", None, ""))
            continue
        u = score(d)
        d.utility = u
        ranked.append((-u, 0.0 if tiebreak is None else tiebreak(d), len(hops), idx, d))
        log.append(Candidate(nodes, hops, "accepted", u, ""))
    if not ranked:
        if rejected == 0 and first_range_error is not None:
            raise _with_per_time_advice(first_range_error, log, times)
        if rejected == 0 and first_time_error is not None:
            raise first_time_error
        more = "" if exhaustive else f" (the first {max_paths}; raise max_paths to try more)"
        skipped = f"; {unavailable} had no value at t" if unavailable else ""
        raise NoAcceptableDerivationError(
            f"accept rejected all {rejected} derivations tried from {frm!r} to {to!r} in "
            f"GSV {view.name!r}{more}{skipped}"
        )
    if tiebreak is not None and ranked:
        # a tie-break of -inf (valid at every time: a path of constants) ties with the latest
        # of the others, whose time it also covers: hop count then decides, as at that time
        finite = [r[1] for r in ranked if math.isfinite(r[1])]
        latest = min(finite) if finite else 0.0
        ranked = [(r[0], latest if r[1] == -math.inf else r[1], *r[2:]) for r in ranked]
    ranked.sort(key=lambda r: r[:4])
    out = Derivations(r[4] for r in ranked[:n])
    out.tried, out.rejected, out.unavailable = len(paths), rejected, unavailable
    out.exhaustive = exhaustive
    rank_of = {id(r[4]): k + 1 for k, r in enumerate(ranked)}
    by_hops = {r[4].hops: r[4] for r in ranked}
    for c in log:
        if c.status == "accepted":
            c.rank = rank_of[id(by_hops[c.hops])]
    out.candidates = log
    return out


#: The built-in default utilities of route types that Dijkstra's algorithm can maximize: a
#: route's cost is a sum of non-negative costs, its rate the bottleneck of its hops' rates.
_ROUTE_UTILITIES = frozenset({LinkCore.default_utility, TraversabilityCore.default_utility})

_NO_TIME = object()


def routes_by_utility(rt: type[Relationship]) -> bool:
    """True for a route type (its paths do not agree) ranked by a built-in route utility: its
    default query also searches for the route of best utility."""
    core = rt.core
    return not core.paths_agree and type(core).default_utility in _ROUTE_UTILITIES


def _with_per_time_advice(
    exc: TimelineRangeError, log: list[Candidate], times: Any
) -> TimelineRangeError:
    """``exc`` (the first candidate's range error), saying so when no candidate has data at
    every time of a batch but together they cover them all: ``per_time=True`` is the answer
    (a frame that changed parent, a relay that came up). At one time, with other candidates
    (all without data there too), it says how many and what they cover: the first one's
    coverage alone read as if no data were anywhere near."""
    if len(log) >= 2 and times is not None and np.ndim(times) == 0:
        spans = []
        for c in log[1:4]:
            try:
                ends = [sp for h in c.hops if (sp := edge_span(h.edge)) is not None]
            except GSVError:  # (an edge with no data yet)
                continue
            if ends:
                lo, hi = max(s[0] for s in ends), min(s[1] for s in ends)
                spans.append(f"{' → '.join(c.path)} [{lo!r}, {hi!r}]" if lo <= hi else
                             f"{' → '.join(c.path)} (its edges' data do not overlap)")
        more = "" if len(log) <= 4 else f", and {len(log) - 4} more"
        out = type(exc)(
            f"{exc}; the {len(log) - 1} other candidate "
            f"{'derivation has' if len(log) == 2 else 'derivations have'} no data there either"
            + (f" (their edges' common coverage: {'; '.join(spans)}{more})" if spans else ""),
            timeline=exc.timeline, coverage=exc.coverage, times=exc.times)
        out.__cause__ = exc
        return out
    if times is None or np.ndim(times) == 0 or len(log) < 2:
        return exc
    tt = np.asarray(times, dtype=np.float64)
    covered = np.zeros(tt.shape, dtype=bool)
    for c in log:
        mask = np.ones(tt.shape, dtype=bool)
        for h in c.hops:
            mask &= h.edge.covers(tt)
        covered |= mask
    if not covered.all():
        return exc
    out = type(exc)(
        f"{exc}; no candidate derivation has data at every time of this batch, but the "
        f"{len(log)} candidates together cover them all: relationship(..., per_time=True) "
        "chooses one per time", timeline=exc.timeline, coverage=exc.coverage, times=exc.times)
    out.__cause__ = exc
    return out


def unhinted(
    view: GraphView, frm: str, to: str, max_paths: int, cache: PathCache | None,
    t: Any = _NO_TIME, budget: int = DEFAULT_SEARCH_BUDGET, n: int = 1,
) -> Callable[[], tuple[list[tuple[Hop, ...]], bool, None]]:
    """The candidates of a query without hints (see :func:`gsv.search.candidate_paths`); for
    a route type (:func:`routes_by_utility`) queried at ``t``, when they are not every path,
    also the ``n`` routes of best default utility (:func:`gsv.search.best_routes`): the best
    routes need not have the fewest hops, and are then among the candidates whatever
    ``max_paths``, so that the ``n`` best derivations are the ``n`` best routes."""
    rt = view.relation_type
    route = t is not _NO_TIME and routes_by_utility(rt)

    def utility(value: Any) -> float:
        return mean_utility(rt.core.default_utility(value))

    def paths() -> tuple[list[tuple[Hop, ...]], bool, None]:
        found, exhaustive = candidate_paths(view, frm, to, max_paths, cache, budget)
        if route and not exhaustive:
            # (an implicit graph may be infinite: a spur search with no route left would
            # spend its whole budget, so there only the best route)
            implicit = getattr(view._adjacency(), "directed", False)
            best = ([] if (b := best_route(view, frm, to, t, utility, budget)) is None else [b]
                    ) if n == 1 or implicit else best_routes(view, frm, to, t, utility, budget,
                                                             n)
            found = with_new_paths(found, best)
        return found, exhaustive, None

    return paths


def per_time(
    view: GraphView,
    frm: str,
    to: str,
    tt: FloatArray,
    accept: Accept | None,
    utility: Utility | None,
    max_paths: int,
    source: PathSource | None,
    cache: PathCache | None,
    routes: Callable[[Any], float] | None = None,
) -> Relationship:
    """``R_frm_to`` at each time of ``tt`` along the best derivation with data at that time
    (``accept`` and ``utility`` may answer per time); the chosen values merged. ``routes``
    (a route type's default utility, when the query has no user utility): the best route at
    each of the times (at most ``PER_TIME_ROUTES`` of them, spread over the batch) is among the
    candidates, as at one time."""
    check_callbacks(accept, utility)
    view._check_node(frm)
    view._check_node(to)
    if frm == to:
        return view.relation_type.identity(tt.shape)

    def once() -> Relationship:
        if source is None:
            paths, _ = candidate_paths(view, frm, to, max_paths, cache)
        else:
            paths = source()[0]
        if routes is not None and utility is None and not getattr(view._adjacency(),
                                                                   "directed", False):
            # (not in an implicit graph, perhaps infinite: a search per time could each spend
            # the whole budget)
            paths = _with_routes(view, frm, to, tt, paths, routes)
        if not paths:
            view._raise_no_path(frm, to)
        choice, found = _choose_per_time(view, frm, to, tt, paths, accept, utility)
        return _merge_choices(view.relation_type, tt, choice, found)

    result: Relationship = retrying(view, once)
    return result


#: per-time queries of a route type search the best route at up to this many of their times
PER_TIME_ROUTES = 64


def _with_routes(view: GraphView, frm: str, to: str, tt: FloatArray,
                 paths: list[tuple[Hop, ...]], utility: Callable[[Any], float]
                 ) -> list[tuple[Hop, ...]]:
    """``paths`` and the best route at each distinct time of ``tt`` (spread over at most
    ``PER_TIME_ROUTES`` of them), each once."""
    times = np.unique(np.asarray(tt, dtype=np.float64).reshape(-1))
    if len(times) > PER_TIME_ROUTES:
        times = times[np.linspace(0, len(times) - 1, PER_TIME_ROUTES).round().astype(int)]
    routes = [best_route(view, frm, to, t, utility, DEFAULT_SEARCH_BUDGET)
              for t in times.tolist()]
    return with_new_paths(paths, [r for r in routes if r is not None])


def _choose_per_time(
    view: GraphView,
    frm: str,
    to: str,
    tt: FloatArray,
    paths: list[tuple[Hop, ...]],
    accept: Accept | None,
    utility: Utility | None,
) -> tuple[np.ndarray[Any, np.dtype[np.int64]], dict[int, tuple[BoolArray, Relationship]]]:
    """For each time, the index of the best candidate with data there (utility, then fewer
    hops), and each chosen candidate's availability mask and values."""
    rt = view.relation_type
    best_u = np.full(tt.shape, -np.inf)
    best_len = np.full(tt.shape, np.iinfo(np.int64).max)
    choice = np.full(tt.shape, -1)
    found: dict[int, tuple[BoolArray, Relationship]] = {}
    covered = np.zeros(tt.shape, dtype=bool)  # times some candidate has data at
    for idx, hops in enumerate(paths):
        avail = np.ones(tt.shape, dtype=bool)
        for h in hops:
            avail &= h.edge.covers(tt)
        covered |= avail
        if not np.any(avail):
            continue
        d = Derivation(view, frm, to, hops, tt[avail])
        sub = (int(np.count_nonzero(avail)),)
        # a path of constant edges may answer with batch shape (): give it the times' axis
        value = d.value if d.value.shape == sub else d.value.broadcast_to(sub)
        ok = np.ones(sub, dtype=bool)
        if accept is not None:
            ok = per_time_result(accept(d), "accept", sub, d, number=False)
        if utility is None:
            u = per_time_result(rt.core.default_utility(value), f"{rt.__name__}.default_utility",
                                sub, d, number=True)
        else:
            u = per_time_result(utility(d), "utility", sub, d, number=True)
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
    if not covered.all():
        # no candidate has data there: the range error a query of the preferred candidate
        # there raises (as without per_time), not a refusal of acceptable derivations
        Derivation(view, frm, to, paths[0], tt[~covered])
    if np.any(choice < 0):
        missing = tt[choice < 0]
        raise NoAcceptableDerivationError(
            f"no acceptable derivation from {frm!r} to {to!r} at "
            f"t={float(np.ravel(missing)[0])!r} ({missing.size} of {tt.size} times): accept "
            f"refused every candidate with data there; {len(paths)} candidate paths tried"
        )
    return choice, found


def _merge_choices(
    rt: type[Relationship],
    tt: FloatArray,
    choice: np.ndarray[Any, np.dtype[np.int64]],
    found: dict[int, tuple[BoolArray, Relationship]],
) -> Relationship:
    """One value of the batch shape of ``tt`` from each time's chosen candidate."""
    parts = []
    for idx, (avail, value) in found.items():
        pick = choice[avail] == idx
        if np.any(pick):
            mask = np.zeros(tt.shape, dtype=bool)
            sub_mask = mask[avail]
            sub_mask[pick] = True
            mask[avail] = sub_mask
            parts.append((mask, value[pick]))
    out: Relationship = merge(rt, tt.shape, parts)
    return out
