"""Search hints (paper section 5) and user search algorithms."""

from __future__ import annotations

import numpy as np
import pytest

import gsv
from gsv.graph._search import shortest_path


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
    with pytest.raises(gsv.NoPathError, match="screened out"):
        g.derivations("0,0", "4,4", screen=lambda p: p.node != "4,4")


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
