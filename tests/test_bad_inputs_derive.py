"""The bad-input catalogue, derivations: evaluate, methods, points of reference and express,
fusion, budgets, consistency, compare, time travel and dependencies at derive time (see
``catalogue.py``)."""

from __future__ import annotations

import numpy as np
from catalogue import Row, World, check, rows_params

import gsv
import gsv.graph


def _d(w: World, frm: str = "A", to: str = "D", t: float = 2.5) -> gsv.Derivation:
    return w.g.derivation(frm, to, t=t)


def _removed(w: World) -> gsv.Derivation:
    """A derivation over an edge of its own graph that is then removed."""
    g = gsv.BasisGSV("scratch", gsv.Offset)
    e = g.add_edge("a", "b", gsv.Offset(1.0, 0.1))
    d = g.derivation("a", "b")
    g.remove_edge(e)
    return d


def _indefinite(w: World) -> gsv.Relationship:
    """Dependencies valid pair by pair, jointly impossible: caught when a derivation assembles
    them."""
    g = gsv.BasisGSV("scratch", gsv.Offset)
    a = g.add_edge("r", "a", gsv.Offset(1.0, 1.0))
    b = g.add_edge("a", "b", gsv.Offset(1.0, 1.0))
    c = g.add_edge("b", "c", gsv.Offset(1.0, 1.0))
    g.set_dependency(a, b, 0.9)
    g.set_dependency(a, c, 0.9)
    g.set_dependency(b, c, -0.9)
    return g.relationship("r", "c")


def _time_varying_dependency(w: World) -> gsv.Relationship:
    g = gsv.BasisGSV("scratch", gsv.Offset)
    a = g.add_edge("r", "a", gsv.Offset(1.0, 1.0))
    b = g.add_edge("r", "b", gsv.Offset(1.0, 1.0))
    g.set_dependency(a, b, gsv.MatrixTimeline([0.0, 10.0], [[[0.0]], [[0.8]]]))
    return g.relationship("a", "b")


def _fourth_dependent(w: World) -> gsv.Relationship:
    return w.g.derivation("A", "D", t=2.5, accept=lambda d: len(d) == 3).evaluate(
        2.5, method="fourth")


P = gsv.Point
I3 = np.eye(3)

ROWS: list[Row] = [
    # ---------------------------------------------------------------- evaluate and methods
    Row("evaluate method bogus", lambda w: _d(w).evaluate(2.5, method="bogus"),
        gsv.InvalidArgumentError, "method must be one of", ValueError),
    Row("evaluate method not a string", lambda w: _d(w).evaluate(2.5, method=4),
        gsv.ArgumentTypeError, "method must be a string", TypeError),
    Row("relationship method bogus", lambda w: w.g.relationship("A", "D", t=2.5, method="x"),
        gsv.InvalidArgumentError, "method must be one of", ValueError),
    Row("relationship method not a string",
        lambda w: w.g.relationship("A", "D", t=2.5, method=4),
        gsv.ArgumentTypeError, "method must be a string", TypeError),
    Row("relationship monte carlo seed negative",
        lambda w: w.g.relationship("A", "D", t=2.5, method="monte_carlo", seed=-1),
        gsv.InvalidArgumentError, "seed must be a non-negative integer", ValueError),
    Row("monte carlo samples=1", lambda w: _d(w).evaluate(2.5, method="monte_carlo", samples=1),
        gsv.InvalidArgumentError, "samples must be an integer >= 2", ValueError),
    Row("monte carlo samples float",
        lambda w: _d(w).evaluate(2.5, method="monte_carlo", samples=100.5),
        gsv.ArgumentTypeError, "samples must be an integer", TypeError),
    Row("monte carlo samples bool",
        lambda w: _d(w).evaluate(2.5, method="monte_carlo", samples=True),
        gsv.ArgumentTypeError, "got bool", TypeError),
    Row("monte carlo seed string",
        lambda w: _d(w).evaluate(2.5, method="monte_carlo", samples=10, seed="abc"),
        gsv.ArgumentTypeError, "seed must be None", TypeError),
    Row("monte carlo seed negative",
        lambda w: _d(w).evaluate(2.5, method="monte_carlo", samples=10, seed=-1),
        gsv.InvalidArgumentError, "non-negative", ValueError),
    Row("monte carlo too many draws",
        lambda w: _d(w).evaluate(np.linspace(0, 10, 300), method="monte_carlo",
                                 samples=100_000),
        gsv.InvalidArgumentError, "exceeds", ValueError),
    Row("fourth on an Offset GSV",
        lambda w: w.volts.derivation("bus", "load").evaluate(method="fourth"),
        gsv.InvalidRelationshipError, "SE(3)", ValueError),
    Row("fourth with dependencies on the path", _fourth_dependent,
        gsv.InvalidRelationshipError, "independent edges", ValueError),
    Row("evaluate time string", lambda w: _d(w).evaluate("now"),
        gsv.InvalidTimeError, "a time must be a number", ValueError),
    Row("evaluate time NaN", lambda w: _d(w).evaluate(np.array([1.0, np.nan])),
        gsv.InvalidTimeError, "finite", ValueError),
    Row("evaluate outside coverage", lambda w: _d(w).evaluate(11.0),
        gsv.TimelineRangeError, "coverage", ValueError),
    Row("evaluate time-varying path at t=None", lambda w: _d(w, "A", "C").evaluate(),
        gsv.TimeRequiredError, "pass t=", ValueError),
    Row("evaluate without a time names the query's", lambda w: _d(w, "A", "C").evaluate(
        method="monte_carlo", samples=10), gsv.TimeRequiredError,
        "made at t=2.5: d.evaluate(d.t, ...) evaluates it there", ValueError),
    Row("evaluate after the edge was removed", lambda w: _removed(w).evaluate(),
        gsv.UnknownEdgeError, "removed", KeyError),
    # ---------------------------------------------------------------- dependencies at derive time
    Row("jointly indefinite dependencies", _indefinite,
        gsv.CovarianceError, "not positive semi-definite", ValueError),
    Row("time-varying dependency at t=None", _time_varying_dependency,
        gsv.TimeRequiredError, "time-varying", ValueError),
    # ---------------------------------------------------------------- points and express
    Row("express a list", lambda w: w.g.express([1.0, 2.0, 3.0], "A", t=2.5),
        gsv.ArgumentTypeError, "Point, Vector, Tensor, Twist or Wrench", TypeError),
    Row("express a Transform", lambda w: w.g.express(gsv.Transform.identity(), "A"),
        gsv.ArgumentTypeError, "got Transform", TypeError),
    Row("express on an Offset GSV", lambda w: w.volts.express(P("bus", [0, 0, 0]), "load"),
        gsv.InvalidRelationshipError, "needs a Transform GSV", ValueError),
    Row("express to an unknown node", lambda w: w.g.express(P("A", [0, 0, 0]), "Q", t=2.5),
        gsv.UnknownNodeError, "'Q'", KeyError),
    Row("point of two coordinates", lambda w: P("A", [1.0, 2.0]),
        gsv.ShapeError, "expected shape (..., 3)", ValueError),
    Row("point with NaN", lambda w: P("A", [1.0, np.nan, 3.0]),
        gsv.NonFiniteError, "NaN or inf", ValueError),
    Row("point coordinates a string", lambda w: P("A", "1 2 3"),
        gsv.ArgumentTypeError, "expected an array of numbers", TypeError),
    Row("point node not a string", lambda w: P(["A"], [1.0, 2.0, 3.0]),
        gsv.ArgumentTypeError, "node name", TypeError),
    Row("point covariance 2x2", lambda w: P("A", [1.0, 2.0, 3.0], np.eye(2)),
        gsv.ShapeError, "expected shape (..., 3, 3)", ValueError),
    Row("point covariance not PSD", lambda w: P("A", [1.0, 2.0, 3.0], -I3),
        gsv.CovarianceError, "positive semi-definite", ValueError),
    Row("point covariance not symmetric",
        lambda w: P("A", [1.0, 2.0, 3.0], I3 + np.triu(np.ones((3, 3)), 1)),
        gsv.CovarianceError, "not symmetric", ValueError),
    Row("point covariance batch mismatch",
        lambda w: P("A", np.zeros((2, 3)), np.broadcast_to(I3, (3, 3, 3))),
        gsv.BatchShapeError, "does not match", ValueError),
    Row("vector with inf", lambda w: gsv.Vector("A", [np.inf, 0.0, 0.0]),
        gsv.NonFiniteError, "NaN or inf", ValueError),
    Row("tensor not square", lambda w: gsv.Tensor("A", np.ones((3, 4))),
        gsv.ShapeError, "expected shape (..., 3, 3)", ValueError),
    Row("tensor covariance 3x3", lambda w: gsv.Tensor("A", I3, I3),
        gsv.ShapeError, "expected shape (..., 9, 9)", ValueError),
    # ---------------------------------------------------------------- fusion
    Row("fuse an empty list", lambda w: gsv.fuse([]),
        gsv.InvalidArgumentError, "at least one derivation", ValueError),
    Row("fuse a derivation, not a list", lambda w: gsv.fuse(_d(w)),
        gsv.ArgumentTypeError, "list of Derivations", TypeError),
    Row("fuse a list of numbers", lambda w: gsv.fuse([1.0, 2.0]),
        gsv.ArgumentTypeError, "takes Derivations", TypeError),
    Row("fuse different node pairs", lambda w: gsv.fuse([_d(w), _d(w, "A", "C")]),
        gsv.InvalidArgumentError, "'A'→'D' and 'A'→'C'", ValueError),
    Row("fuse derivations of different GSVs",
        lambda w: gsv.fuse([_d(w), w.comp.derivation("A", "D", t=2.5)]),
        gsv.InvalidArgumentError, "from one GSV", ValueError),
    Row("fuse derivations of different types",
        lambda w: gsv.fuse([w.volts.derivation("bus", "load"),
                            w.links.derivation("ground", "rover")]),
        gsv.InvalidArgumentError, "(Offset) and", ValueError),
    Row("fuse at a string time", lambda w: gsv.fuse([_d(w)], t="later"),
        gsv.InvalidTimeError, "a time must be a number", ValueError),
    Row("fuse outside coverage", lambda w: gsv.fuse([_d(w, "A", "C")], t=12.0),
        gsv.TimelineRangeError, "coverage", ValueError),
    # ---------------------------------------------------------------- budget
    Row("budget outside coverage", lambda w: _d(w).budget(t=50.0),
        gsv.TimelineRangeError, "coverage", ValueError),
    Row("budget at NaN", lambda w: _d(w).budget(t=np.nan),
        gsv.InvalidTimeError, "finite", ValueError),
    Row("budget of a non-derivation", lambda w: gsv.budget(w.g),
        gsv.ArgumentTypeError, "budget takes Derivations", TypeError),
    # ---------------------------------------------------------------- consistency and compare
    Row("consistency report of a non-GSV", lambda w: gsv.consistency_report([w.g]),
        gsv.ArgumentTypeError, "takes a GSV", TypeError),
    Row("consistency alpha above 1", lambda w: w.g.consistency_report(t=2.5, alpha=1.5),
        gsv.InvalidArgumentError, "alpha must be between 0 and 1", ValueError),
    Row("consistency alpha zero", lambda w: w.g.consistency_report(t=2.5, alpha=0.0),
        gsv.InvalidArgumentError, "alpha must be between 0 and 1", ValueError),
    Row("consistency alpha NaN", lambda w: w.g.consistency_report(t=2.5, alpha=float("nan")),
        gsv.InvalidArgumentError, "alpha must be between 0 and 1", ValueError),
    Row("consistency alpha string", lambda w: w.g.consistency_report(t=2.5, alpha="5%"),
        gsv.ArgumentTypeError, "alpha must be a number", TypeError),
    Row("consistency outside coverage", lambda w: w.g.consistency_report(t=-3.0),
        gsv.TimelineRangeError, "coverage", ValueError),
    Row("residual consistent alpha", lambda w: gsv.compare(_d(w), _d(w)).consistent(2.0),
        gsv.InvalidArgumentError, "alpha must be between 0 and 1", ValueError),
    Row("compare different node pairs", lambda w: gsv.compare(_d(w), _d(w, "A", "C")),
        gsv.InvalidArgumentError, "one relationship", ValueError),
    Row("compare derivations of different GSVs",
        lambda w: gsv.compare(_d(w), w.comp.derivation("A", "D", t=2.5)),
        gsv.InvalidArgumentError, "from one GSV", ValueError),
    Row("compare with a non-derivation", lambda w: gsv.compare(_d(w), "A→D"),
        gsv.ArgumentTypeError, "takes Derivations", TypeError),
    # ---------------------------------------------------------------- time travel
    Row("time travel unknown fixed node",
        lambda w: w.g.relationship_across_times("A", 1.0, "D", 2.0, fixed="odom"),
        gsv.UnknownNodeError, "'odom'", KeyError),
    Row("time travel time string",
        lambda w: w.g.relationship_across_times("A", "now", "D", 2.0, fixed="B"),
        gsv.InvalidTimeError, "a time must be a number", ValueError),
    Row("time travel outside coverage",
        lambda w: w.volts.relationship_across_times("sensor", 20.0, "bus", 1.0, fixed="load"),
        gsv.TimelineRangeError, "coverage", ValueError),
]


@rows_params(ROWS)
def test_bad_input(row: Row) -> None:
    check(row)


def test_numpy_integers_are_integers() -> None:
    """np.int64 samples and seeds are valid integers."""
    w = World()
    d = _d(w)
    a = d.evaluate(2.5, method="monte_carlo", samples=np.int64(2000), seed=np.int64(3))
    b = d.evaluate(2.5, method="monte_carlo", samples=2000, seed=3)
    assert np.array_equal(a.covariance, b.covariance)  # the same seeded draws
    r = w.g.consistency_report(t=2.5, alpha=np.float64(0.05))
    assert r.alpha == 0.05
