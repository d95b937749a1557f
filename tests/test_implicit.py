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


class ForwardGrid:
    """A 3x3 grid whose moves go +i and +j only (a directed graph: no move back)."""

    def has_node(self, n):
        return isinstance(n, tuple) and len(n) == 2 and all(0 <= v < 3 for v in n)

    def edges_from(self, n):
        i, j = n
        for a, b in ((i + 1, j), (i, j + 1)):
            if a < 3 and b < 3:
                yield (a, b), gsv.Offset(1.0, 0.01)


class Ring:
    """Six cells in a ring: clockwise costs 1, counter-clockwise 5."""

    def has_node(self, x):
        return isinstance(x, int) and 0 <= x < 6

    def edges_from(self, i):
        yield (i + 1) % 6, gsv.Offset(1.0, 0.01)
        yield (i - 1) % 6, gsv.Offset(5.0, 0.01)


def _monotone_paths(frm, to):
    """Every path of +i/+j moves from frm to to (brute force)."""
    if frm == to:
        return [[frm]]
    out = []
    for nxt in ((frm[0] + 1, frm[1]), (frm[0], frm[1] + 1)):
        if nxt[0] <= to[0] and nxt[1] <= to[1]:
            out += [[frm, *p] for p in _monotone_paths(nxt, to)]
    return out


def test_the_default_search_walks_provided_edges_forward_only():
    """An implicit graph lists only the edges leaving a node: the default search (Yen over a
    breadth-first search) goes forward from the start, so it finds every path that exists
    (a search back from the target walked provided edges backwards, inverted, and missed
    them) and never inverts an edge."""
    g = gsv.ImplicitGSV("grid", gsv.Offset, ForwardGrid())
    for to in [(2, 0), (0, 2), (2, 1), (1, 2), (2, 2)]:
        ds = g.derivations((0, 0), to, n=10)
        want = sorted(map(tuple, _monotone_paths((0, 0), to)))
        assert sorted(tuple(d.path) for d in ds) == want
        for d in ds:
            assert all(h.forward for h in d.hops)
            assert float(d.value.value) == pytest.approx(len(d.hops))
    with pytest.raises(gsv.NoPathError):
        g.relationship((2, 2), (0, 0))  # no move back
    ring = gsv.ImplicitGSV("ring", gsv.Offset, Ring())
    d = ring.derivation(0, 2)
    assert tuple(d.path) == (0, 1, 2) and float(d.value.value) == 2.0
    assert "0 → 1 → 2" in ring.derivations(0, 2, n=2).explain()  # any hashable nodes


def test_a_basis_gsvs_methods_on_an_implicit_or_composite_gsv_say_where_the_change_belongs():
    """add_edge & co. on an implicit GSV (its provider gives the edges) or a composite (its
    constituents hold them) raise gsv.UnsupportedOperationError, also an AttributeError (so
    hasattr is False), saying where the change belongs; other missing attributes stay plain
    AttributeErrors."""

    class Provider:
        def edges_from(self, node):
            return []

        def has_node(self, node):
            return True

    g = gsv.ImplicitGSV("grid", gsv.Traversability, Provider())
    with pytest.raises(gsv.UnsupportedOperationError, match="provider's has_node and edges_from"):
        g.add_edge("a", "b", gsv.Traversability(1.0))
    with pytest.raises(gsv.UnsupportedOperationError, match="holds no dependencies"):
        g.set_dependency(None, None, 0.0)
    b = gsv.BasisGSV("roads", gsv.Traversability)
    c = gsv.CompositeGSV("map", [b])
    with pytest.raises(AttributeError,
                       match=r"constituents \('roads'\).*call remove_node on the constituent"):
        c.remove_node("a")
    assert not hasattr(c, "add_edge") and not hasattr(g, "remove_edge")
    assert hasattr(c, "set_dependency")  # a composite's own dependencies between constituents
    with pytest.raises(AttributeError) as info:
        c.no_such_thing  # noqa: B018
    assert not isinstance(info.value, gsv.GSVError)


class _Costs:
    """A 1-D chain 0 → 1 → 2 → ... whose move costs the provider may change (with version)."""

    def __init__(self, cost=5.0, batch=False):
        self.cost, self.batch, self.version = cost, batch, 0

    def has_node(self, node):
        return isinstance(node, int) and node >= 0

    def edges_from(self, node):
        c = [self.cost, self.cost] if self.batch else self.cost
        return [(node + 1, gsv.Traversability(c))]


def test_a_kept_derivation_of_an_implicit_gsv_is_invalid_once_its_provider_changes():
    """After the provider's version changes, a derivation kept from before is no longer valid
    and evaluating it raises (it went on giving the old cost, 5, where a new query gives 7)."""
    p = _Costs()
    g = gsv.ImplicitGSV("chain", gsv.Traversability, p)
    d = g.derivation(0, 1)
    assert d.is_valid and float(d.value.cost) == 5.0
    p.cost, p.version = 7.0, 1
    assert float(g.relationship(0, 1).cost) == 7.0
    assert not d.is_valid
    with pytest.raises(gsv.UnknownEdgeError, match="query the GSV again"):
        d.evaluate(None)


def test_a_provider_giving_a_batch_of_values_is_a_callback_error():
    g = gsv.ImplicitGSV("chain", gsv.Traversability, _Costs(batch=True))
    with pytest.raises(gsv.CallbackError, match=r"a batch of values \(shape \(2,\)\).*one value"):
        g.relationship(0, 2)


def test_an_implicit_gsv_is_refused_as_a_constituent_of_a_composite():
    """It was accepted and invisible: the composite's queries did not see its nodes."""
    b = gsv.BasisGSV("dock", gsv.Traversability)
    b.add_edge("dock", "x", gsv.Traversability(1.0))
    imp = gsv.ImplicitGSV("chain", gsv.Traversability, _Costs())
    with pytest.raises(gsv.TopologyError, match="implicit GSV 'chain' cannot be a constituent"):
        gsv.CompositeGSV("c", [b, imp])
    c = gsv.CompositeGSV("c", [b])
    with pytest.raises(gsv.TopologyError, match="cannot be a constituent"):
        c.add_constituent(imp)
    assert c.constituents == (b,)


def test_an_implicit_gsvs_edges_are_refused_as_its_nodes_are():
    """.edges gave () (as if it had none) while .nodes raised: both say edges are on demand."""
    g = gsv.ImplicitGSV("chain", gsv.Traversability, _Costs())
    for what in ("nodes", "edges"):
        with pytest.raises(gsv.ArgumentTypeError, match="does not enumerate"):
            getattr(g, what)
    assert [e.to for e in g.edges_of(3)] == [4]


class _Grid3:
    """A 3×3 grid, moves +i and +j of cost 0.1 ± 0.1 (sd)."""

    version = 0

    def has_node(self, node):
        return isinstance(node, tuple) and all(0 <= x < 3 for x in node)

    def edges_from(self, node):
        i, j = node
        return [((a, b), gsv.Traversability(1.0, 0.01)) for a, b in ((i + 1, j), (i, j + 1))
                if a < 3 and b < 3]


@pytest.mark.parametrize("cache_nodes", [1, 2, 1_000_000])
def test_a_small_edge_cache_changes_no_answer(cache_nodes):
    """A node that fell out of the edge cache was provided again with new edge ids: Yen's
    search then gave one route 64 times (not exhaustive), and fusion took the copies for
    independent estimates. A move keeps its id: 6 distinct routes, exhaustive, one fusion."""
    g = gsv.ImplicitGSV("grid", gsv.Traversability, _Grid3(), cache_nodes=cache_nodes)
    ds = g.derivations((0, 0), (2, 2), n=64)
    assert len({d.path for d in ds}) == len(ds) == 6 and ds.exhaustive


def test_a_kept_implicit_derivation_knows_its_provider_changed_without_another_query():
    """is_valid and evaluate see a provider's new version themselves (they waited for some
    other query to release the old edges)."""
    p = _Costs()
    g = gsv.ImplicitGSV("chain", gsv.Traversability, p)
    d = g.derivation(0, 1)
    p.cost, p.version = 7.0, 1
    assert not d.is_valid
    with pytest.raises(gsv.UnknownEdgeError):
        d.evaluate(None)
