"""Search hints (paper section 5) and user search algorithms."""

from __future__ import annotations

import numpy as np
import pytest

import gsv
from gsv.search import shortest_path


def grid(k=5):
    g = gsv.BasisGSV("grid", gsv.Offset)
    for i in range(k):
        for j in range(k):
            if i + 1 < k:
                g.add_edge(f"{i},{j}", f"{i + 1},{j}", gsv.Offset(1.0, 0.01))
            if j + 1 < k:
                g.add_edge(f"{i},{j}", f"{i},{j + 1}", gsv.Offset(1.0, 0.01))
    return g


def test_screening_prunes_exploration_not_correctness():
    g = grid()
    free = g.derivations("0,0", "4,4", n=3, priority=lambda p: float(len(p)))
    # never through the centre block: fewer partial paths survive, answers still correct
    blocked = {"1,1", "1,2", "2,1", "2,2", "3,3"}
    screened = g.derivations("0,0", "4,4", n=3, screen=lambda p: p.node not in blocked,
                             priority=lambda p: float(len(p)))
    assert screened.search_stats.screened > 0
    assert screened.search_stats.generated < free.search_stats.generated
    for d in screened:
        assert not blocked & set(d.path)
        assert float(d.value.value) == pytest.approx(sum(
            1.0 if h.forward else -1.0 for h in d.hops))
    # a screen that rejects the target itself leaves no path, and the error says why; on a 3x3
    # grid, where 12 partial paths are screened out (on the 5x5 grid 8512, a second of search)
    with pytest.raises(gsv.NoPathError, match="screened out"):
        grid(3).derivations("0,0", "2,2", screen=lambda p: p.node != "2,2")


def test_prioritization_changes_the_order_of_exploration():
    g = grid()

    def manhattan(p):  # A*-style: hops so far plus the remaining Manhattan distance
        i, j = map(int, p.node.split(","))
        return len(p) + (4 - i) + (4 - j)

    plain = g.derivations("0,0", "4,4", n=1, priority=lambda p: float(len(p)))
    astar = g.derivations("0,0", "4,4", n=1, priority=manhattan)
    assert astar.search_stats.expanded < plain.search_stats.expanded
    assert len(astar[0]) == len(plain[0]) == 8  # both find a shortest path


def test_partial_path_value_drives_priority():
    g = gsv.BasisGSV("costs", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(5.0))
    g.add_edge("b", "d", gsv.Offset(5.0))
    g.add_edge("a", "c", gsv.Offset(1.0))
    g.add_edge("c", "d", gsv.Offset(1.0))
    ds = g.derivations("a", "d", n=1, priority=lambda p: float(p.value.value), max_paths=1)
    assert ds[0].path == ("a", "c", "d")


def test_avoid_and_prefer():
    arm_nav = gsv.BasisGSV("nav", gsv.Offset)
    earth = gsv.BasisGSV("earth-based", gsv.Offset)
    arm_nav.add_edge("rover", "site", gsv.Offset(1.0, 1.0))
    earth.add_edge("rover", "orbiter", gsv.Offset(0.5, 0.1))
    earth.add_edge("orbiter", "site", gsv.Offset(0.5, 0.1))
    c = gsv.CompositeGSV("all", [arm_nav, earth])
    assert c.derivation("rover", "site").path == ("rover", "orbiter", "site")  # most certain
    assert c.derivation("rover", "site", avoid=[earth]).path == ("rover", "site")
    assert c.derivation("rover", "site", avoid=["orbiter"]).path == ("rover", "site")
    ds = c.derivations("rover", "site", n=2, prefer=[earth], max_paths=1)
    assert ds[0].path == ("rover", "orbiter", "site")


def test_custom_search_algorithm_is_used():
    class TreeSearch:
        """Knows the graph is a kinematic tree: walk both nodes up to the common ancestor."""

        calls = 0

        def paths(self, g, frm, to, t=None, screen=None, priority=None):
            TreeSearch.calls += 1
            hops = shortest_path(g._adjacency(), frm, to)
            if hops is not None:
                yield tuple(hops)

    g = gsv.BasisGSV("tree", gsv.Transform)
    g.add_edge("base", "link1", gsv.Transform.from_components([1, 0, 0]))
    g.add_edge("link1", "link2", gsv.Transform.from_components([1, 0, 0]))
    g.add_edge("base", "camera", gsv.Transform.from_components([0, 0, 1]))
    v = g.relationship("camera", "link2")
    d = g.derivations("camera", "link2", search=TreeSearch())
    assert TreeSearch.calls == 1
    assert d[0].value.allclose(v)


def test_explain():
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 0.5))
    g.add_edge("A", "C", gsv.Offset(0.5, 0.1))
    g.add_edge("C", "B", gsv.Offset(0.5, 0.1))
    g.add_edge("A", "B", gsv.Offset(1.0, 9.0), name="bad sensor")
    ds = g.derivations("A", "B", n=3, accept=lambda d: d.value.variance < 5)
    text = ds.explain()
    assert "rejected by accept" in text and "← chosen" in text
    statuses = sorted(c.status for c in ds.candidates)
    assert statuses == ["accepted", "accepted", "rejected by accept"]
    assert [c.rank for c in ds.candidates if c.status == "accepted"] == [2, 1]
    assert np.isclose(ds[0].utility, -0.2)


# ---------------------------------------------------------------- hints never lose a path
def _all_paths(g, frm, to, **hints):
    ds = g.derivations(frm, to, n=10_000, max_paths=10_000, **hints)
    assert ds.exhaustive
    return {d.hops for d in ds}


@pytest.mark.parametrize("kind", ["avoid", "screen", "prefer"])
def test_a_hint_removes_exactly_the_paths_that_fail_it(kind):
    """On a small grid with a shortcut, every simple path is enumerated: a hint leaves out
    exactly the paths through what it names (prefer leaves out none)."""
    g = grid(3)
    g.add_edge("0,0", "2,2", gsv.Offset(2.0, 1.0), name="shortcut")
    everything = _all_paths(g, "0,0", "2,2")
    assert len(everything) > 10
    hint = {"avoid": {"avoid": ["1,1"]}, "screen": {"screen": lambda p: p.node != "1,1"},
            "prefer": {"prefer": ["1,1"]}}[kind]
    kept = _all_paths(g, "0,0", "2,2", **hint)
    through = {p for p in everything if any("1,1" in (h.edge.frm, h.edge.to) for h in p)}
    assert kept == (everything if kind == "prefer" else everything - through)


def test_harmless_hint_on_a_large_grid_finds_the_path():
    g = grid(12)
    g.add_edge("0,0", "11,11", gsv.Offset(22.0, 50.0), name="shortcut")
    for hint in ({"avoid": ["5,0"]}, {"screen": lambda p: p.node != "5,0"},
                 {"prefer": ["1,0"]}):
        ds = g.derivations("0,0", "11,11", **hint)
        assert ds.tried == 64 and not ds.exhaustive
        assert len(ds[0]) == 22 and float(ds[0].value.value) == pytest.approx(22.0)
        lengths = [len(c.path) - 1 for c in ds.candidates]
        assert lengths == sorted(lengths) and lengths[0] == 1  # fewest hops first
    ds = g.derivations("0,0", "11,11", prefer=["1,0"], max_paths=2)
    assert all(("1,0" in d.path) for d in ds if len(d) > 1)  # preferred explored first
    assert ds.search_stats.expanded < 1000


def test_search_budget_is_reported_not_taken_for_no_path():
    g = grid(6)
    away = lambda p: -float(len(p))  # noqa: E731 - a priority that wanders (deepest first)
    with pytest.raises(gsv.SearchBudgetError) as info:
        g.derivations("0,0", "5,5", priority=lambda p: 0.0, screen=lambda p: True,
                      search_budget=3)
    assert info.value.explored == 3 and info.value.budget == 3
    assert isinstance(info.value, LookupError) and not isinstance(info.value, gsv.NoPathError)
    ds = g.derivations("0,0", "5,5", priority=away, search_budget=200)
    assert len(ds) == 1 and not ds.exhaustive and ds.search_stats.budget_hit


def test_default_enumeration_matches_yen():
    """The A* enumeration of candidates gives the same paths as Yen's algorithm, fewest hops
    first, on random multigraphs (every path, in nondecreasing length)."""
    from gsv.search import fewest_hop_paths, simple_paths

    rng = np.random.default_rng(7)
    for _ in range(15):
        g = gsv.BasisGSV("r", gsv.Offset)
        n = int(rng.integers(4, 8))
        for _ in range(int(rng.integers(n, 2 * n))):
            a, b = rng.choice(n, 2, replace=False)
            g.add_edge(f"v{a}", f"v{b}", gsv.Offset(1.0))
        if "v0" not in g or f"v{n - 1}" not in g:
            continue
        yen = list(simple_paths(g._adjacency(), "v0", f"v{n - 1}"))
        fast = fewest_hop_paths(g._adjacency(), "v0", f"v{n - 1}", 10_000, 100_000)
        assert fast is not None and fast[1]
        assert {tuple(p) for p in fast[0]} == {tuple(p) for p in yen}
        assert [len(p) for p in fast[0]] == sorted(len(p) for p in yen)


def test_a_user_search_may_not_revisit_a_node_and_its_duplicates_count_once():
    """Candidates are simple paths: a user search's path through a node twice is refused (it
    was ranked, walking an edge twice); a path yielded twice is one candidate."""
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 0.1))
    g.add_edge("B", "A", gsv.Offset(-1.2, 0.05))
    g.add_edge("A", "C", gsv.Offset(3.5, 0.5))
    g.add_edge("C", "D", gsv.Offset(1.0, 0.1))

    class Given:
        def __init__(self, paths):
            self.given = paths

        def paths(self, gsv_, frm, to, t=None, screen=None, priority=None):
            yield from self.given

    h_ab = next(d.hops for d in g.derivations("A", "B", n=9) if len(d) == 1)
    h_ba = g.derivations("B", "A")[0].hops
    h_ad = next(d.hops for d in g.derivations("A", "D", n=9) if tuple(d.path) == ("A", "C", "D"))
    with pytest.raises(gsv.CallbackError, match="visits 'A' twice"):
        g.derivations("A", "D", n=9, search=Given([h_ab + h_ba + h_ad]))
    assert len(g.derivations("A", "D", n=9, search=Given([h_ad, h_ad]))) == 1
    with pytest.raises(gsv.ArgumentTypeError, match="did you mean 'screen'"):
        g.derivations("A", "D", screeen=lambda p: True)


def test_avoid_holds_for_a_user_search_that_ignores_screen():
    """A user search= that yields a path through an avoided node: the path is left out (it was
    returned; hints never change the correctness of what is returned)."""
    g = gsv.BasisGSV("g", gsv.Offset)
    ab = g.add_edge("A", "B", gsv.Offset(1.0))
    bc = g.add_edge("B", "C", gsv.Offset(1.0))
    g.add_edge("A", "C", gsv.Offset(2.0))

    class Search:
        def paths(self, gsv_, frm, to, t=None, screen=None, priority=None):
            yield (gsv.Hop(ab, True), gsv.Hop(bc, True))
            yield tuple(gsv_.derivation("A", "C", max_paths=1).hops)

    d = g.derivation("A", "C", search=Search(), avoid=["B"])
    assert d.path == ("A", "C")
    assert [d.path for d in g.derivations("A", "C", n=2, search=Search())] == [
        ("A", "C"), ("A", "B", "C")]
    assert [d.path for d in g.derivations("A", "C", n=2, search=Search(), avoid=["B"])] == [
        ("A", "C")]


def test_a_users_utility_and_priority_are_not_asked_about_unknown_values():
    """Unknown values score -inf whatever the utility: a one-way link walked backwards is
    unknown, and a natural utility (its rate) would return NaN for it (a CallbackError that
    ended the query before); a priority returning NaN for an unknown partial path explores it
    last."""
    g = gsv.BasisGSV("comms", gsv.Link)
    g.add_edge("rover", "DSN", gsv.Link(1e3))  # one-way
    g.add_edge("DSN", "orbiter", gsv.Link(1e6))  # one-way, towards the orbiter
    g.add_edge("rover", "orbiter", gsv.Link(2e6, symmetric=True))
    asked = []

    def rate(d):
        asked.append(d.path)
        return float(d.value.rate)

    ds = g.derivations("rover", "DSN", n=2, utility=rate)
    assert ds[0].path == ("rover", "DSN") and float(ds[0].value.rate) == 1e3
    assert ds[1].utility == -np.inf and asked == [("rover", "DSN")]
    d = g.derivation("rover", "DSN", priority=lambda p: -float(p.value.rate))
    assert d.path == ("rover", "DSN")


def test_a_priority_with_one_candidate_wanted_is_a_star_each_node_expanded_once():
    """priority= with max_paths=1 expands each node once (A* with a closed set: the first path
    found is the best for a consistent priority); it expanded every partial path reaching a
    node, thousands on a 4-connected lattice, and never stopped on an infinite one."""

    class Lattice:
        def has_node(self, node):
            return isinstance(node, tuple)

        def edges_from(self, node):
            i, j = node
            return [((i + 1, j), gsv.Traversability(1.0)), ((i, j + 1), gsv.Traversability(2.0)),
                    ((i - 1, j), gsv.Traversability(1.0)), ((i, j - 1), gsv.Traversability(2.0))]

    g = gsv.ImplicitGSV("lattice", gsv.Traversability, Lattice())
    goal = (6, 6)

    def a_star(p):
        return float(p.value.cost) + abs(goal[0] - p.node[0]) + 2 * abs(goal[1] - p.node[1])

    ds = g.derivations((0, 0), goal, priority=a_star, max_paths=1, search_budget=500)
    assert float(ds[0].value.cost) == 18.0
    assert ds.search_stats.expanded <= 13 * 13


def test_a_user_search_without_the_keyword_parameters_is_refused_before_searching():
    """A search.paths(gsv, frm, to) without t=, screen=, priority= was a raw TypeError."""

    class Search:
        def paths(self, g, frm, to):
            yield ()

    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(1.0))
    with pytest.raises(gsv.ArgumentTypeError, match=r"cannot be called as paths\(gsv, frm, "
                       r"to, t=\.\.\., screen=\.\.\., priority=\.\.\.\).*'t'"):
        g.relationship("a", "b", search=Search())
    with pytest.raises(gsv.ArgumentTypeError, match="got None"):
        gsv.Offset(None)


def test_avoid_searches_only_the_blocks_between_the_ends(monkeypatch):
    """avoid= alone keeps the fewest-hops enumeration, restricted to the blocks every path
    crosses: the same paths in the same order as over the whole graph, every one brute force
    finds that touches no avoided node or edge; on a star of 2000 leaves with one loop it reads
    the adjacency of the loop's block only."""
    from helpers import brute_force_paths

    from gsv.search import _blocks, fewest_hop_paths

    rng = np.random.default_rng(3)
    for _ in range(40):
        g = gsv.BasisGSV("r", gsv.Offset)
        n = int(rng.integers(3, 12))
        for i in range(1, n):
            g.add_edge(f"v{int(rng.integers(0, i))}", f"v{i}", gsv.Offset(1.0))
        for _ in range(int(rng.integers(0, 5))):
            a, b = rng.choice(n, 2, replace=False)
            g.add_edge(f"v{a}", f"v{b}", gsv.Offset(1.0))
        adj = g._adjacency()
        frm, to, away = (f"v{int(k)}" for k in rng.choice(n, 3, replace=False))
        edge = g.edges[int(rng.integers(0, len(g.edges)))]
        whole = fewest_hop_paths(adj, frm, to, 1000, 100_000, {edge.id}, {away})
        assert whole is not None
        if not whole[0]:
            with pytest.raises(gsv.NoPathError):
                g.derivations(frm, to, avoid=[away, edge])
            assert not any(all(eid != edge.id for eid, _ in p)
                           and all(away not in (e.frm, e.to)
                                   for e in (g._edge_map()[eid] for eid, _ in p))
                           for p in brute_force_paths(adj, frm, to))
            continue
        ds = g.derivations(frm, to, n=1000, max_paths=1000, avoid=[away, edge])
        assert [d.path for d in ds] == [(frm, *(h.end for h in p)) for p in whole[0]]
        expected = {p for p in brute_force_paths(adj, frm, to)
                    if all(eid != edge.id for eid, _ in p)
                    and all(away not in (e.frm, e.to) for e in (g._edge_map()[eid]
                                                                for eid, _ in p))}
        got = {tuple((h.edge.id, h.forward) for h in d.hops) for d in ds}
        assert got == expected and ds.exhaustive

    g = gsv.BasisGSV("star", gsv.Offset)
    for i in range(2000):
        g.add_edge("root", f"n{i}", gsv.Offset(1.0))
    g.add_edge("n0", "n1", gsv.Offset(1.0))
    read = []
    real = _blocks.Within.__getitem__
    monkeypatch.setattr(_blocks.Within, "__getitem__",
                        lambda self, node: read.append(node) or real(self, node))
    ds = g.derivations("n0", "n7", n=5, avoid=["n9"])
    assert [d.path for d in ds] == [("n0", "root", "n7"), ("n0", "n1", "root", "n7")]
    assert ds.exhaustive and set(read) <= {"n0", "n1", "root", "n7"}
    assert [d.path for d in g.derivations("n0", "n7", n=5, avoid=["n1"])] == [
        ("n0", "root", "n7")]
    assert len(g.derivations("n4", "n7", n=5, avoid=["n1"])) == 1


def _detour():
    """s -> t costs 100 directly, 100 through x, 3 through a and b."""
    T = gsv.Traversability
    g = gsv.BasisGSV("g", T)
    g.add_edge("s", "t", T(100.0))
    g.add_edge("s", "x", T(50.0))
    g.add_edge("x", "t", T(50.0))
    g.add_edge("s", "a", T(1.0))
    return g


def test_avoid_and_screen_keep_the_cheapest_route_of_a_route_type():
    """'Hints change what is explored, never the correctness': for a route type avoid= and
    screen= switched off the best-route search, so the cheapest route that satisfies them was
    missed (cost 100 instead of 3; on a 20 x 20 grid behind a wall 205.58 instead of
    networkx's 130.57). The best route under the hints is now among the candidates."""
    T = gsv.Traversability
    g = _detour()
    g.add_edge("a", "b", T(1.0))
    g.add_edge("b", "t", T(1.0))
    for hints in ({}, {"avoid": ["x"]}, {"screen": lambda p: p.node != "x"}):
        d = g.derivation("s", "t", max_paths=1, **hints)
        assert d.path == ("s", "a", "b", "t") and float(d.value.cost) == 3.0, hints
    d = g.derivation("s", "t", max_paths=1, avoid=["a"])  # the hint still binds
    assert "a" not in d.path and float(d.value.cost) == 100.0


def test_per_time_searches_the_best_route_at_its_times():
    """per_time=True dropped the best-route search: at t=0 it answered 100 where a query at
    t=0 answers 3."""
    T = gsv.Traversability
    g = _detour()
    ab = gsv.StateVariable("ab", T)
    ab.update_many([0.0, 10.0], T([1.0, 200.0]))
    g.add_edge("a", "b", ab)
    g.add_edge("b", "t", T(1.0))
    tt = np.array([0.0, 5.0, 10.0])
    one = [float(g.relationship("s", "t", t=t, max_paths=1).cost) for t in tt]
    assert one == [3.0, 100.0, 100.0]
    per = g.relationship("s", "t", t=tt, max_paths=1, per_time=True)
    assert per.cost.tolist() == one


def test_the_hinted_cheapest_route_on_a_grid_against_dijkstra():
    """A 12 x 12 grid of random costs behind a wall: avoid= and screen= against a plain
    Dijkstra of the graph without the wall."""
    import heapq

    rng = np.random.default_rng(4)
    n = 12
    T = gsv.Traversability
    g = gsv.BasisGSV("grid", T)
    cost = {}
    for i in range(n):
        for j in range(n):
            for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                a, b = (i, j), (i + di, j + dj)
                if 0 <= b[0] < n and 0 <= b[1] < n:
                    c = float(rng.uniform(1, 10))
                    cost[(a, b)] = c
                    g.add_edge(f"{a[0]},{a[1]}", f"{b[0]},{b[1]}", T(c))
    wall = {f"{i},6" for i in range(n - 1)}

    def dijkstra(src, dst):
        best, heap = {src: 0.0}, [(0.0, src)]
        while heap:
            c, u = heapq.heappop(heap)
            if u == dst:
                return c
            if c > best[u]:
                continue
            for (a, b), w in cost.items():
                if a == u and f"{b[0]},{b[1]}" not in wall and c + w < best.get(b, np.inf):
                    best[b] = c + w
                    heapq.heappush(heap, (c + w, b))
        return None

    want = dijkstra((0, 0), (0, n - 1))
    # (the screened enumeration of every partial path runs out of its budget; the best route,
    # each node expanded once, then answers)
    for hints in ({"avoid": sorted(wall)}, {"screen": lambda p: p.node not in wall,
                                            "search_budget": 2000}):
        d = g.derivation("0,0", f"0,{n - 1}", **hints)
        assert float(d.value.cost) == pytest.approx(want, abs=1e-9), hints


def test_a_priority_search_out_of_budget_suggests_max_paths_1():
    """With a priority and the default max_paths the search extends every partial path; the
    budget error told the user to give a priority (which they had), not max_paths=1 (A*)."""
    T = gsv.Traversability
    g = gsv.BasisGSV("grid", T)
    n = 8
    for i in range(n):
        for j in range(n):
            if i + 1 < n:
                g.add_edge(f"{i},{j}", f"{i + 1},{j}", T(1.0))
            if j + 1 < n:
                g.add_edge(f"{i},{j}", f"{i},{j + 1}", T(1.0))

    def cost(p):
        return float(p.value.cost)

    with pytest.raises(gsv.SearchBudgetError, match="pass max_paths=1: with max_paths=64"):
        g.derivation("0,0", f"{n - 1},{n - 1}", priority=cost, search_budget=50)
    d = g.derivation("0,0", f"{n - 1},{n - 1}", priority=cost, search_budget=5000, max_paths=1)
    assert float(d.value.cost) == 2 * (n - 1)


def test_traversability_edges_are_walked_forward_only():
    """Traversability has no inverse: the search walked its edges backwards too, so most
    candidates were unknown (a -> b beside b -> a gave a second, unknown, derivation; 62 of 64
    on a two-way 10 x 10 grid) and a reversed one-way query answered "unknown"."""
    T = gsv.Traversability
    g = gsv.BasisGSV("g", T)
    g.add_edge("a", "b", T(1.0))
    g.add_edge("b", "a", T(2.0))
    found = g.derivations("a", "b", n=2)
    assert [(d.path, float(d.value.cost)) for d in found] == [(("a", "b"), 1.0)]
    h = gsv.BasisGSV("h", T)
    h.add_edge("a", "b", T(1.0))
    with pytest.raises(gsv.NoPathError, match="walking its edges forward: Traversability has "
                       "no inverse"):
        h.relationship("b", "a")
    n = 6
    grid = gsv.BasisGSV("grid", T)
    rng = np.random.default_rng(2)
    for i in range(n):
        for j in range(n):
            for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                if 0 <= i + di < n and 0 <= j + dj < n:
                    grid.add_edge(f"{i},{j}", f"{i + di},{j + dj}", T(float(rng.uniform(1, 9))))
    ds = grid.derivations("0,0", f"{n - 1},{n - 1}", n=8)
    assert len(ds) == 8 and all(d.value.is_known for d in ds)


def test_the_n_best_routes_are_the_n_cheapest_simple_paths():
    """The n best derivations of a route type were the cheapest of the 64 fewest-hop
    candidates (8x8 grid: 54.28, 71.42, 72.35 where the cheapest simple paths cost 54.28,
    55.65, 56.26): Yen's algorithm over best-route spurs now puts the n best routes among the
    candidates. Against every simple path of a 4 x 4 two-way grid, enumerated here."""
    T = gsv.Traversability
    n = 4
    rng = np.random.default_rng(9)
    g = gsv.BasisGSV("grid", T)
    cost: dict[tuple[str, str], float] = {}
    for i in range(n):
        for j in range(n):
            for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                if 0 <= i + di < n and 0 <= j + dj < n:
                    a, b = f"{i},{j}", f"{i + di},{j + dj}"
                    cost[(a, b)] = float(rng.uniform(1, 9))
                    g.add_edge(a, b, T(cost[(a, b)]))
    out: dict[str, list[str]] = {}
    for a, b in cost:
        out.setdefault(a, []).append(b)
    totals = []

    def walk(node, seen, c):
        if node == f"{n - 1},{n - 1}":
            totals.append(c)
            return
        for nxt in out[node]:
            if nxt not in seen:
                walk(nxt, seen | {nxt}, c + cost[(node, nxt)])

    walk("0,0", {"0,0"}, 0.0)
    want = sorted(totals)[:6]
    got = [float(d.value.cost) for d in g.derivations("0,0", f"{n - 1},{n - 1}", n=6,
                                                       max_paths=4)]
    assert got == pytest.approx(want, abs=1e-9)
