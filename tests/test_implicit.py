"""Implicit graphs: edges computed on demand; the traversability example on a small map."""

from __future__ import annotations

import numpy as np
import pytest
import traversability as tv

import gsv


class CountingProvider(tv.TraversabilityProvider):
    def __init__(self, emap):
        super().__init__(emap)
        self.calls = 0

    def edges_from(self, node):
        self.calls += 1
        return super().edges_from(node)


def small_map():
    """7×7 flat map with a wall of cliffs at row 3 except a gap at column 6."""
    h = np.zeros((7, 7))
    h[3, :6] = 10.0
    return tv.ElevationMap(h)


def test_known_best_route_around_a_wall():
    emap = small_map()
    provider = CountingProvider(emap)
    g = gsv.ImplicitGSV("trav", gsv.Traversability, provider)
    search = tv.GridAStar()
    d = g.derivation((0, 0), (6, 0), search=search)
    # straight down is blocked at row 3: go right to column 6, through the gap, and back
    assert (3, 6) in d.path
    assert len(d) == 6 + 6 + 6
    assert float(d.value.cost) == pytest.approx(18.0)  # flat: 1 per move
    # the generic best-first search with an A* prioritization hint finds the same cost
    def astar(p):
        i, j = p.node
        return float(p.value.cost) + abs(6 - i) + abs(0 - j)
    d2 = g.derivation((0, 0), (6, 0), priority=astar, max_paths=1)
    assert float(d2.value.cost) == pytest.approx(18.0)
    # only the cells the searches touched were asked for their edges
    assert provider.calls <= 49


def test_slope_costs_and_impassable_moves():
    h = np.zeros((3, 3))
    h[1, 1] = 0.3  # a gentle bump: passable, uphill costs more than downhill
    emap = tv.ElevationMap(h)
    g = gsv.ImplicitGSV("trav", gsv.Traversability, tv.TraversabilityProvider(emap))
    up = g.relationship((0, 1), (1, 1), search=tv.GridAStar())
    down = g.relationship((1, 1), (0, 1), search=tv.GridAStar())
    assert float(up.cost) > float(down.cost) > 1.0
    assert not gsv.Traversability(2.0).inv().is_known  # no general inverse
    emap.update(np.where(h > 0, 5.0, 0.0))  # the bump becomes a cliff: the graph follows
    with pytest.raises(gsv.NoPathError):
        g.relationship((0, 1), (1, 1), search=tv.GridAStar())


def test_implicit_graph_errors():
    g = gsv.ImplicitGSV("trav", gsv.Traversability, tv.TraversabilityProvider(small_map()))
    with pytest.raises(gsv.UnknownNodeError, match="implicit GSV"):
        g.relationship((0, 0), (9, 9), search=tv.GridAStar())
    with pytest.raises(TypeError, match="does not enumerate"):
        _ = g.nodes


def test_example_runs_on_a_larger_map():
    g, _ = tv.build(120)
    search = tv.GridAStar()
    d = g.derivation((0, 0), (119, 119), search=search)
    assert d.path[0] == (0, 0) and d.path[-1] == (119, 119)
    assert float(d.value.cost) >= 238.0  # at least the Manhattan distance on flat ground
    assert search.expanded < 120 * 120
