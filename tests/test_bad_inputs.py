"""The bad-input catalogue, part one: queries and graph structure (see ``catalogue.py``)."""

from __future__ import annotations

from collections.abc import Callable

import catalogue
import numpy as np
import pytest
from catalogue import Row, World, check, fresh_snapshot, rows_params

import gsv

IAE, ATE, CBE = gsv.InvalidArgumentError, gsv.ArgumentTypeError, gsv.CallbackError


class _Search:
    """A user search algorithm that yields one given path."""

    def __init__(self, make):
        self.make = make

    def paths(self, g, frm, to, t=None, screen=None, priority=None):
        yield self.make(g)


def _hop(w: World, name: str, forward: bool = True) -> gsv.Hop:
    return gsv.Hop(getattr(w, name), forward)


class _Provider:
    """A three-node implicit chain 0 -> 1 -> 2 whose edges_from returns ``moves(node)``."""

    def __init__(self, moves=None):
        self.moves = moves or (lambda n: [(n + 1, gsv.Offset(1.0))] if n < 2 else [])

    def has_node(self, n):
        return n in (0, 1, 2)

    def edges_from(self, n):
        return self.moves(n)


def _implicit(moves=None) -> gsv.ImplicitGSV:
    return gsv.ImplicitGSV("chain", gsv.Offset, _Provider(moves))


def _remove_twice() -> None:
    g = gsv.BasisGSV("scratch", gsv.Offset)
    e = g.add_edge("a", "b", gsv.Offset(1.0))
    g.remove_edge(e)
    g.remove_edge(e)


def _astar(p):
    return float(len(p))

ROWS: list[Row] = [
    Row("unknown node", lambda w: w.g.relationship("A", "Z", t=1.0), gsv.UnknownNodeError,
        "unknown node 'Z'", KeyError),
    Row("unknown node typo suggests", lambda w: w.g.relationship("A", "DD", t=1.0),
        gsv.UnknownNodeError, "did you mean 'D'", KeyError),
    Row("time outside coverage", lambda w: w.sv.at(50.0),
        gsv.TimelineForwardError, "after its coverage", ValueError),
    # ------------------------------------------------------------ query arguments
    Row("n=0", lambda w: w.g.derivations("A", "D", t=1.0, n=0), IAE,
        "n must be a positive integer (how many derivations); got 0", ValueError),
    Row("n float", lambda w: w.g.derivations("A", "D", t=1.0, n=1.5), ATE,
        "n must be a positive integer", TypeError),
    Row("n bool", lambda w: w.g.derivations("A", "D", t=1.0, n=True), ATE,
        "got bool", TypeError),
    Row("max_paths=0", lambda w: w.g.relationship("A", "D", t=1.0, max_paths=0), IAE,
        "max_paths must be a positive integer", ValueError),
    Row("max_paths string", lambda w: w.links.derivations("ground", "rover", max_paths="8"),
        ATE, "max_paths must be a positive integer", TypeError),
    Row("method bogus", lambda w: w.g.relationship("A", "D", t=1.0, method="bogus"), IAE,
        "method must be one of 'first'", ValueError),
    Row("per_time with fourth", lambda w: w.g.relationship(
        "A", "D", t=[1.0, 2.0], per_time=True, method="fourth"), IAE,
        "cannot recompute them with method='fourth'", ValueError),
    Row("per_time not bool", lambda w: w.g.relationship("A", "D", t=[1.0], per_time="yes"),
        ATE, "per_time must be True or False", TypeError),
    Row("monte carlo samples=1", lambda w: w.g.relationship(
        "A", "D", t=1.0, method="monte_carlo", samples=1), IAE, "samples must be an integer",
        ValueError),
    Row("node given as a list", lambda w: w.g.relationship(["A"], "D", t=1.0), ATE,
        "frm must be a node: a name (a string; in an implicit GSV, any hashable", TypeError),
    Row("node given as an int", lambda w: w.volts.relationship("bus", 3), ATE,
        "is a name (a string); got int 3", TypeError),
    Row("unknown node in a composite", lambda w: w.comp.relationship("A", "EE", t=1.0),
        gsv.UnknownNodeError, "did you mean 'E'", KeyError),
    Row("accept not callable", lambda w: w.g.relationship("A", "D", t=1.0, accept=True), ATE,
        "accept must be a function", TypeError),
    Row("utility not callable", lambda w: w.links.relationship("ground", "rover", utility=3),
        ATE, "utility must be a function", TypeError),
    Row("misspelt hint keyword", lambda w: w.g.relationship("A", "D", t=1.0, avoids=["B"]),
        ATE, "did you mean 'avoid'", TypeError),
    Row("derivations_latest per_edge not bool", lambda w: w.g.derivations_latest(
        "A", "D", per_edge="yes"), ATE, "per_edge must be True or False", TypeError),
    Row("fuse n=0", lambda w: w.g.fuse("A", "D", t=1.0, n=0), IAE, "n must be a positive",
        ValueError),
    Row("express a list", lambda w: w.g.express([1.0, 2.0, 3.0], "A", t=1.0), ATE,
        "express takes a gsv", TypeError),
    Row("has_node of a list", lambda w: w.g.has_node(["A"]), ATE, "must be a node: a name",
        TypeError),
    Row("edges_of unknown node", lambda w: w.g.edges_of("Q"), gsv.UnknownNodeError,
        "unknown node 'Q'", KeyError),
    # ------------------------------------------------------------ callbacks (arbitration)
    Row("accept returns NaN", lambda w: w.g.relationship(
        "A", "D", t=1.0, accept=lambda d: float("nan")), CBE, "accept must return True or False",
        ValueError),
    Row("accept returns None", lambda w: w.links.relationship(
        "ground", "rover", accept=lambda d: None), CBE, "returned NoneType None", ValueError),
    Row("accept returns an array of two", lambda w: w.g.relationship(
        "A", "D", t=[1.0, 2.0], accept=lambda d: np.array([True, False])), CBE,
        "accept must return True or False", ValueError),
    Row("per-time accept of the wrong shape", lambda w: w.g.relationship(
        "A", "D", t=[1.0, 2.0], per_time=True, accept=lambda d: np.ones(5, dtype=bool)), CBE,
        "expected one value, or one per time", ValueError),
    Row("utility returns None", lambda w: w.g.relationship(
        "A", "D", t=1.0, utility=lambda d: None), CBE, "utility must return a number",
        ValueError),
    Row("utility returns NaN", lambda w: w.volts.relationship(
        "bus", "sensor", t=1.0, utility=lambda d: float("nan")), CBE, "utility returned NaN",
        ValueError),
    Row("utility returns a string", lambda w: w.g.relationship(
        "A", "D", t=1.0, utility=lambda d: "best"), CBE, "utility must return a number",
        ValueError),
    Row("per-time utility returns NaN", lambda w: w.g.relationship(
        "A", "D", t=[1.0, 2.0], per_time=True, utility=lambda d: np.full(2, np.nan)), CBE,
        "NaN", ValueError),
    # ------------------------------------------------------------ search hints
    Row("avoid a typo", lambda w: w.g.relationship("A", "D", t=1.0, avoid=["BB"]),
        gsv.UnknownNodeError, "avoid: unknown node 'BB' in GSV 'arm'; did you mean 'B'",
        KeyError),
    Row("prefer an unknown node", lambda w: w.g.relationship("A", "D", t=1.0, prefer=["Z"]),
        gsv.UnknownNodeError, "prefer: unknown node 'Z'", KeyError),
    Row("avoid another graph's edge", lambda w: w.g.relationship(
        "A", "D", t=1.0, avoid=[w.g2.edges[0]]), gsv.UnknownEdgeError, "is not in GSV 'arm'",
        KeyError),
    Row("avoid a GSV that is not a constituent", lambda w: w.comp.relationship(
        "A", "E", t=1.0, avoid=[w.volts]), IAE, "GSV 'volts' is not part of GSV 'frames'",
        ValueError),
    Row("avoid an int", lambda w: w.g.relationship("A", "D", t=1.0, avoid=[3]), ATE,
        "avoid takes node names, edges or GSVs; got int", TypeError),
    Row("avoid not a list", lambda w: w.g.relationship("A", "D", t=1.0, avoid=3), ATE,
        "avoid takes a list", TypeError),
    Row("avoid an end of the query", lambda w: w.g.relationship("A", "D", t=1.0, avoid=["A"]),
        IAE, "an end of the query", ValueError),
    Row("screen not callable", lambda w: w.g.relationship("A", "D", t=1.0, screen="B"), ATE,
        "screen must be a function", TypeError),
    Row("screen returns None", lambda w: w.g.relationship(
        "A", "D", t=1.0, screen=lambda p: None), CBE, "screen must return True or False",
        ValueError),
    Row("priority returns NaN", lambda w: w.g.relationship(
        "A", "D", t=1.0, priority=lambda p: float("nan")), CBE,
        "; return inf for it to rank last (lower is extended first)",
        ValueError),
    Row("priority returns a string", lambda w: w.g.relationship(
        "A", "D", t=1.0, priority=lambda p: "x"), CBE,
        "priority must return a number (lower is extended first; inf ranks last)", ValueError),
    Row("search_budget=0", lambda w: w.g.relationship(
        "A", "D", t=1.0, priority=_astar, search_budget=0), IAE,
        "search_budget must be a positive integer", ValueError),
    Row("search budget exhausted", lambda w: w.g.relationship(
        "A", "C", t=1.0, screen=lambda p: True, priority=lambda p: -float(len(p)),
        search_budget=1), gsv.SearchBudgetError, "stopped at its budget of 1", LookupError),
    Row("search without paths()", lambda w: w.g.relationship("A", "D", t=1.0, search=object()),
        ATE, "search must be an object with a paths", TypeError),
    Row("search path does not reach to", lambda w: w.g.relationship(
        "A", "D", t=1.0, search=_Search(lambda g: (gsv.Hop(g.edges[0], True),))), CBE,
        "ends at 'B', not 'D'", ValueError),
    Row("search path hops not consecutive", lambda w: w.g.relationship(
        "A", "D", t=1.0, search=_Search(lambda g: (_hop(w, "e_ab"), _hop(w, "e_cd")))), CBE,
        "not consecutive: hop 1", ValueError),
    Row("search path with another GSV's edge", lambda w: w.g.relationship(
        "A", "D", t=1.0, search=_Search(lambda g: (gsv.Hop(w.links.edges[0], True),))), CBE,
        "hop 0", ValueError),
    Row("search path of node names", lambda w: w.g.relationship(
        "A", "D", t=1.0, search=_Search(lambda g: ("A", "D"))), CBE, "not a gsv.Hop",
        ValueError),
    # ------------------------------------------------------------ topology
    Row("remove a foreign edge", lambda w: w.g.remove_edge(w.g2.edges[0]), gsv.UnknownEdgeError,
        "is not in GSV 'arm'", KeyError),
    Row("remove an edge given as a string", lambda w: w.g.remove_edge("A"), ATE,
        "remove_edge takes edges", TypeError),
    Row("remove an edge twice", lambda w: _remove_twice(), gsv.UnknownEdgeError,
        "already removed", KeyError),
    Row("remove an unknown node", lambda w: w.g.remove_node("Q"), gsv.UnknownNodeError,
        "unknown node 'Q'", KeyError),
    Row("add_edge with a non-string name", lambda w: w.g.add_edge(
        "A", "Q", gsv.Transform.identity(), name=5), ATE, "edge's name must be a string",
        TypeError),
    Row("add_edge of the wrong type", lambda w: w.g.add_edge("A", "Q", gsv.Offset(1.0)),
        gsv.InvalidRelationshipError, "holds Transform relationships", ValueError),
    Row("set_dependency wrong shape", lambda w: w.g.set_dependency(w.e_ab, w.e_ad, np.eye(3)),
        gsv.InvalidRelationshipError, "expected shape (6, 6)", ValueError),
    Row("set_dependency batch of matrices", lambda w: w.g.set_dependency(
        w.e_ab, w.e_ad, np.zeros((2, 6, 6))), gsv.InvalidRelationshipError, "got (2, 6, 6)",
        ValueError),
    Row("set_dependency NaN", lambda w: w.g.set_dependency(
        w.e_ab, w.e_ad, np.full((6, 6), np.nan)), gsv.NonFiniteError, "NaN", ValueError),
    Row("set_dependency non-edge", lambda w: w.g.set_dependency(w.e_ab, "C", np.eye(6)), ATE,
        "set_dependency takes edges", TypeError),
    Row("set_dependency foreign edge", lambda w: w.g.set_dependency(
        w.e_ab, w.g2.edges[0], np.zeros((6, 6))), gsv.UnknownEdgeError, "is not in GSV 'arm'",
        KeyError),
    Row("set_dependency indefinite", lambda w: w.g.set_dependency(
        w.e_ab, w.e_ad, np.eye(6)), gsv.CovarianceError, "joint covariance", ValueError),
    Row("set_dependencies a list", lambda w: w.g.set_dependencies([(w.e_ab, w.e_ad)]), ATE,
        "set_dependencies takes a dict", TypeError),
    Row("set_dependencies bad key", lambda w: w.g.set_dependencies({1: np.eye(6)}), ATE,
        "each key must be a pair of edges", TypeError),
    Row("remove_dependency non-edge", lambda w: w.g.remove_dependency("A", "B"), ATE,
        "remove_dependency takes edges", TypeError),
    Row("remove_dependency not set", lambda w: w.g.remove_dependency(w.e_ab, w.e_ad),
        gsv.UnknownEdgeError, "no dependency between", KeyError),
    Row("dependency of a non-edge", lambda w: w.g.dependency(w.e_ab, 7), ATE,
        "dependency takes edges", TypeError),
    # ------------------------------------------------------------ composites
    Row("composite of one GSV, not a list", lambda w: gsv.CompositeGSV("c", w.g), ATE,
        "constituents must be a list of GSVs", TypeError),
    Row("composite of a number", lambda w: gsv.CompositeGSV("c", 5), ATE,
        "constituents must be a list", TypeError),
    Row("composite with a non-GSV", lambda w: gsv.CompositeGSV("c", [w.g, "tool"]), ATE,
        "constituents must be GSVs; got str", TypeError),
    Row("composite of mixed types", lambda w: gsv.CompositeGSV("c", [w.g, w.volts]),
        gsv.InvalidRelationshipError, "share one relationship type", ValueError),
    Row("composite empty", lambda w: gsv.CompositeGSV("c", []), gsv.TopologyError,
        "at least one", ValueError),
    Row("composite lists a GSV twice", lambda w: gsv.CompositeGSV("c", [w.g, w.g]),
        gsv.TopologyError, "listed twice", ValueError),
    Row("composite containing itself", lambda w: w.comp.add_constituent(w.comp),
        gsv.TopologyError, "cannot contain itself", ValueError),
    Row("add_constituent a number", lambda w: w.comp.add_constituent(5), ATE,
        "a constituent must be a GSV", TypeError),
    Row("add_constituent of another type", lambda w: w.comp.add_constituent(w.volts),
        gsv.InvalidRelationshipError, "holds Offset", ValueError),
    Row("remove_constituent a number", lambda w: w.comp.remove_constituent(5), ATE,
        "a constituent is a GSV", TypeError),
    Row("remove_constituent not in it", lambda w: w.comp.remove_constituent(w.links),
        gsv.TopologyError, "is not a constituent", ValueError),
    Row("composite dependency across foreign edges", lambda w: w.comp.set_dependency(
        w.e_ab, w.links.edges[0], np.eye(6)), gsv.UnknownEdgeError, "is not in GSV 'frames'",
        KeyError),
    # ------------------------------------------------------------ implicit GSVs
    Row("implicit provider without methods", lambda w: gsv.ImplicitGSV(
        "i", gsv.Offset, object()), ATE, "has no edges_from()", TypeError),
    Row("implicit cache_nodes=0", lambda w: gsv.ImplicitGSV(
        "i", gsv.Offset, _Provider(), cache_nodes=0), IAE, "cache_nodes must be a positive",
        ValueError),
    Row("implicit unknown node", lambda w: _implicit().relationship(0, 7, priority=_astar),
        gsv.UnknownNodeError, "unknown node 7", KeyError),
    Row("implicit unhashable node", lambda w: _implicit().relationship(0, [2], priority=_astar),
        ATE, "to must be a node: a name", TypeError),
    Row("implicit provider gives the wrong type", lambda w: _implicit(
        lambda n: [(n + 1, gsv.Transform.identity())]).relationship(0, 2, priority=_astar), CBE,
        "its provider gave Transform", ValueError),
    Row("implicit provider gives a number", lambda w: _implicit(lambda n: 5).relationship(
        0, 2, priority=_astar), CBE, "must return an iterable", ValueError),
    Row("implicit provider gives non-pairs", lambda w: _implicit(lambda n: [n + 1]).relationship(
        0, 2, priority=_astar), CBE, "pairs", ValueError),
    Row("implicit nodes are not enumerated", lambda w: _implicit().nodes, ATE,
        "does not enumerate its nodes", TypeError),
    # found by a junk-argument sweep over the public API
    Row("time travel with times that do not broadcast",
        lambda w: w.g.relationship_across_times("A", [1.0, 2.0, 3.0], "D", [1.0, 2.0], "B"),
        gsv.BatchShapeError, "must broadcast together", ValueError),
    Row("polynomial epoch given as an array",
        lambda w: gsv.PolynomialTimeline(gsv.Offset, [1.0, 2.0], [0.0, 1.0]),
        gsv.InvalidTimeError, "expected one time", ValueError),
    Row("conic epoch given as an empty list",
        lambda w: gsv.KeplerConic([7e6, 0, 0], [0, 7.5e3, 0], [], 3.986e14),
        gsv.InvalidTimeError, "expected one time", ValueError),
]


@rows_params(ROWS)
def test_bad_input(row: Row) -> None:
    check(row)


def test_snapshot_sees_changes() -> None:
    """The harness can fail: a snapshot is stable, and each kind of change alters it."""
    w = World()
    assert w.snapshot() == w.snapshot()
    before = w.snapshot()
    w.sv.update(11.0, w.sv.latest())
    assert w.snapshot() != before
    before = w.snapshot()
    w.g.add_node("lonely")
    assert w.snapshot() != before
    before = w.snapshot()
    w.links.remove_edge(w.links.edges[-1])
    assert w.snapshot() != before


def _changes_then_rejects(change: Callable[[World], object]) -> Callable[[World], object]:
    def call(w: World) -> object:
        change(w)
        raise gsv.InvalidArgumentError("rejected, but only after changing the world")
    return call


# Every kind of change a rejected call could make by mistake: ``check`` must report each one.
_CHANGES: dict[str, Callable[[World], object]] = {
    "adds an edge": lambda w: w.g.add_edge("D", "F", gsv.Transform.identity()),
    "adds a parallel edge": lambda w: w.volts.add_edge("bus", "load", gsv.Offset(-0.7, 1e-4)),
    "adds a node": lambda w: w.links.add_node("lonely"),
    "removes an edge": lambda w: w.links.remove_edge(w.links.edges[-1]),
    "removes a constituent's edge": lambda w: w.g2.remove_edge(w.g2.edges[0]),
    "appends a sample": lambda w: w.sv.update(11.0, w.sv.latest()),
    "appends an Offset sample": lambda w: w.vsv.update(5.0, gsv.Offset(0.6, 1e-6)),
    "updates the proxy's basis": lambda w: w.basis_sv.update(6.0, w.basis_sv.latest()),
    "writes through the writer": lambda w: w.writer.update(1.0, gsv.Offset(2.0, 0.01)),
    "sets a dependency": lambda w: w.g.set_dependency(w.e_ab, w.e_ad, np.eye(6) * 1e-6),
    "changes a dependency": lambda w: w.g.set_dependency(w.e_ab, w.e_cd, np.eye(6) * 1.5e-6),
}


@pytest.mark.parametrize("kind", list(_CHANGES))
def test_check_reports_a_rejected_call_that_changed_the_world(kind: str) -> None:
    """The harness can fail: ``check`` compares the row's world after its call with the shared
    snapshot of a fresh World, and each kind of change made before the error is reported."""
    row = Row(kind, _changes_then_rejects(_CHANGES[kind]), IAE, "rejected", ValueError)
    with pytest.raises(AssertionError, match="the rejected call changed something"):
        check(row)
    # the same row without the change passes (the shared reference is still that of a fresh World)
    check(Row(kind, _changes_then_rejects(lambda w: w.g), IAE, "rejected", ValueError))
    assert World().snapshot() == fresh_snapshot()


@pytest.mark.parametrize(("uses_world", "message"), [
    (True, "the rejected call changed something"),  # seen in the row's world's snapshot
    (False, "changed a relationship value shared by every World"),  # no world: the fingerprint
])
def test_check_reports_a_change_to_a_shared_value(uses_world: bool, message: str) -> None:
    """Worlds share their immutable relationship values; a call that altered one anyway (here
    by force, through a private slot) is reported, and the value is then restored."""
    value = catalogue._values().ad
    params = value._params

    def corrupt(w: World) -> None:
        if uses_world:
            w.g  # noqa: B018 - builds the row's world
        object.__setattr__(value, "_params", params + 1.0)

    try:
        with pytest.raises(AssertionError, match=message):
            check(Row("corrupts A->D", _changes_then_rejects(corrupt), IAE, "rejected", ValueError))
    finally:
        object.__setattr__(value, "_params", params)
    assert catalogue._values().fingerprint() == catalogue._VALUES_PRINT


def test_check_builds_the_world_only_for_calls_that_use_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """A row's World is built on the call's first use of it, before the call acts on it (so the
    snapshot after the call is that of the row's own world), and not at all for a call that
    never uses one."""
    built: list[World] = []

    class Counted(World):
        def __init__(self) -> None:
            super().__init__()
            built.append(self)

    fresh_snapshot()
    monkeypatch.setattr(catalogue, "World", Counted)
    check(Row("no world", _changes_then_rejects(lambda w: None), IAE, "rejected", ValueError))
    assert built == []
    seen: list[object] = []
    check(Row("uses it", _changes_then_rejects(lambda w: seen.append(w.sv)), IAE, "rejected",
              ValueError))
    assert len(built) == 1 and seen == [built[0].sv]
    with pytest.raises(AssertionError, match="changed something"):
        check(Row("changes it", _changes_then_rejects(lambda w: w.sv.update(11.0, w.sv.latest())),
                  IAE, "rejected", ValueError))


class _ExtraSample(World):
    def __init__(self) -> None:
        super().__init__()
        self.vsv.update(5.0, gsv.Offset(0.6, 1e-6))


class _OtherConstant(World):
    def __init__(self) -> None:
        super().__init__()
        self.links.remove_edge(self.links.edges[-1])
        self.links.add_edge("ground", "rover", gsv.Link(9e3, symmetric=True))


class _OtherDependency(World):
    def __init__(self) -> None:
        super().__init__()
        self.g.set_dependency(self.e_ab, self.e_cd, np.eye(6) * 0.5e-6)


@pytest.mark.parametrize("world", [_ExtraSample, _OtherConstant, _OtherDependency])
def test_check_reports_a_world_built_differently(
    world: type[World], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The reference snapshot is shared, so ``check`` first compares each row's world with it:
    a World built differently (an extra sample, another constant, another dependency) fails."""
    fresh_snapshot()  # the reference is that of the real World, whatever ran first
    monkeypatch.setattr(catalogue, "World", world)
    row = Row("harmless", _changes_then_rejects(lambda w: w.g), IAE, "rejected", ValueError)
    with pytest.raises(AssertionError, match="built differently"):
        check(row)


def test_errors_carry_structured_attributes() -> None:
    w = World()
    try:
        w.g.relationship("A", "DD", t=1.0)
    except gsv.UnknownNodeError as e:
        assert e.node == "DD"
        assert "D" in e.suggestions
    try:
        w.sv.at([1.0, 50.0, 60.0])
    except gsv.TimelineRangeError as e:
        assert e.coverage == (0.0, 10.0)
        assert e.timeline is not None and "shoulder" in e.timeline
        assert list(e.times) == [50.0, 60.0]
