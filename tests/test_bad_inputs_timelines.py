"""The bad-input catalogue of timelines, state variables and time helpers: one row per distinct
bad input; each must raise its gsv error (also the builtin), say what was expected, and change
nothing (see tests/catalogue.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
from catalogue import Row, check, rows_params

import gsv
import gsv.time
from gsv.timelines import (
    ChebyshevTimeline,
    ConstantRateRotation,
    ConstantTimeline,
    DerivedStateVariable,
    KeplerConic,
    MatrixTimeline,
    PiecewiseTimeline,
    PolynomialTimeline,
    SampledTimeline,
)

T = gsv.Transform.from_components
MU = 4.282837e13
R0, V0 = [3.6e6, 1e5, 0.0], [100.0, 3300.0, 500.0]
CHEB = np.zeros((2, 3, 3))


def _sv(**kw):
    return gsv.StateVariable("x", gsv.Offset, **kw)


def _cheb(*args, **kw):
    return ChebyshevTimeline(gsv.Transform, *args, **kw)


def _conic(**kw):
    args = {"position": R0, "velocity": V0, "epoch": 0.0, "mu": MU, **kw}
    return KeplerConic(**args)


def _derived(function, inputs=None):
    def make(w):
        return DerivedStateVariable("d", gsv.Offset, [w.vsv] if inputs is None else inputs,
                                    function)
    return make


def _batch(w, **changes):
    """A batch of basis_sv (which the proxy already holds) with one field changed."""
    good = w.basis_sv.replication_batch(0)
    return dataclasses.replace(good, **changes)


def _nan_in_middle(w):
    b = _batch(w)
    times = np.array(b.times)
    times[3] = np.nan
    return dataclasses.replace(b, times=times)


def _foreign_writer(w):
    """A Writer of another state variable, pointed at ``w.owned`` (a forged handle)."""
    other = gsv.StateVariable("other", gsv.Offset).claim_writer("x")
    other._sv = w.owned
    return other


def _window_gap(w):
    basis = gsv.StateVariable("win", gsv.Offset, window=2.0)
    basis.update_many(np.arange(10.0), gsv.Offset(np.arange(10.0)))
    return basis.replication_batch(1)


V = ValueError
TE = TypeError
ROWS = [
    # ---------------------------------------------------------------- state variable options
    Row("window=0", lambda w: _sv(window=0), gsv.InvalidArgumentError, "positive", V),
    Row("window negative", lambda w: _sv(window=-5.0), gsv.InvalidArgumentError, "positive", V),
    Row("window nan", lambda w: _sv(window=np.nan), gsv.InvalidArgumentError, "finite", V),
    Row("window string", lambda w: _sv(window="10 s"), gsv.ArgumentTypeError, "real number", TE),
    Row("window bool", lambda w: _sv(window=True), gsv.ArgumentTypeError, "bool", TE),
    Row("interpolation cubic", lambda w: _sv(interpolation="cubic"), gsv.InvalidArgumentError,
        "'linear', 'hold' or 'hermite'", V),
    Row("on_duplicate bogus", lambda w: _sv(on_duplicate="bogus"), gsv.InvalidArgumentError,
        "'error' or 'replace'", V),
    Row("extrapolation bogus", lambda w: _sv(extrapolation="bogus"), gsv.InvalidArgumentError,
        "'raise' or 'hold'", V),
    Row("prediction not a timeline", lambda w: _sv(prediction=3), gsv.InvalidRelationshipError,
        "prediction must be a gsv timeline", V),
    Row("prediction of another type", lambda w: _sv(prediction=w.sv.timeline),
        gsv.InvalidRelationshipError, "prediction holds Transform", V),
    Row("relation type not a type", lambda w: gsv.StateVariable("x", gsv.Offset(1.0)),
        gsv.InvalidRelationshipError, "Relationship subclass", V),
    Row("name not a string", lambda w: gsv.StateVariable(3, gsv.Offset), gsv.TopologyError,
        "non-empty string", V),
    Row("timeline not a timeline", lambda w: _sv(timeline="x"), gsv.InvalidRelationshipError,
        "timeline must be a gsv timeline", V),
    Row("timeline of another state variable", lambda w: _sv(timeline=w.vsv.timeline),
        gsv.WriteAccessError, "already belongs", PermissionError),
    # ---------------------------------------------------------------- updates
    Row("update wrong type", lambda w: w.sv.update(11.0, gsv.Offset(1.0)),
        gsv.InvalidRelationshipError, "holds Transform values; got Offset", V),
    Row("update not a value", lambda w: w.sv.update(11.0, [1, 2, 3]),
        gsv.InvalidRelationshipError, "got list", V),
    Row("update a batch", lambda w: w.sv.update(11.0, T(np.zeros((2, 3)))),
        gsv.InvalidRelationshipError, "single value", V),
    Row("update duplicate time", lambda w: w.sv.update(10.0, T([0, 0, 0])),
        gsv.InvalidTimeError, "strictly increasing", V),
    Row("update older time", lambda w: w.sv.update(3.0, T([0, 0, 0])),
        gsv.InvalidTimeError, "not after the latest sample", V),
    Row("update NaN time", lambda w: w.sv.update(np.nan, T([0, 0, 0])),
        gsv.InvalidTimeError, "finite", V),
    Row("update NaN numpy time", lambda w: w.sv.update(np.float64("nan"), T([0, 0, 0])),
        gsv.InvalidTimeError, "finite", V),
    Row("update inf numpy time", lambda w: w.sv.update(np.float64("inf"), T([0, 0, 0])),
        gsv.InvalidTimeError, "finite", V),
    Row("update older numpy time", lambda w: w.sv.update(np.float64(3.0), T([0, 0, 0])),
        gsv.InvalidTimeError, "not after the latest sample", V),
    Row("update bool time", lambda w: w.sv.update(True, T([0, 0, 0])),
        gsv.ArgumentTypeError, "bool", TE),
    Row("update datetime64", lambda w: w.sv.update(np.datetime64("2026-01-01"), T([0, 0, 0])),
        gsv.ArgumentTypeError, "gsv.time", TE),
    Row("update array of times", lambda w: w.sv.update([11.0, 12.0], T([0, 0, 0])),
        gsv.InvalidTimeError, "one time", V),
    Row("update unknown value", lambda w: w.sv.update(11.0, gsv.Transform.unknown()),
        gsv.InvalidRelationshipError, "must be known", V),
    Row("update_many wrong count", lambda w: w.sv.update_many([11.0, 12.0], T(np.zeros((3, 3)))),
        gsv.InvalidRelationshipError, "N times and a batch of N values", V),
    Row("update_many 2-D times", lambda w: w.sv.update_many([[11.0]], T(np.zeros((1, 1, 3)))),
        gsv.InvalidRelationshipError, "N times", V),
    Row("update_many decreasing", lambda w: w.sv.update_many([12.0, 11.0], T(np.zeros((2, 3)))),
        gsv.InvalidTimeError, "increase strictly", V),
    Row("update_many before latest", lambda w: w.sv.update_many([5.0, 11.0],
                                                               T(np.zeros((2, 3)))),
        gsv.InvalidTimeError, "after the latest sample", V),
    Row("update_many an array", lambda w: w.sv.update_many([11.0], np.zeros((1, 3))),
        gsv.InvalidRelationshipError, "got ndarray", V),
    Row("update_many NaN time", lambda w: w.sv.update_many([11.0, np.nan], T(np.zeros((2, 3)))),
        gsv.InvalidTimeError, "finite", V),
    Row("hermite without rates", lambda w: _sv(interpolation="hermite").update(0.0,
                                                                              gsv.Offset(1.0)),
        gsv.InvalidRelationshipError, "needs each sample's rate", V),
    # ---------------------------------------------------------------- the one-writer rule
    Row("write past the claimed writer", lambda w: w.owned.update(1.0, gsv.Offset(1.0)),
        gsv.WriteAccessError, "written only by estimator", PermissionError),
    Row("write many past the claimed writer", lambda w: w.owned.update_many(
        [1.0], gsv.Offset([1.0])), gsv.WriteAccessError, "written only by estimator",
        PermissionError),
    Row("write many with another state variable's writer", lambda w: _foreign_writer(
        w).update_many([1.0], gsv.Offset([1.0])), gsv.WriteAccessError,
        "not its claimed writer", PermissionError),
    Row("append to a state variable's timeline", lambda w: w.sv.timeline.append(
        11.0, T([0, 0, 0])), gsv.WriteAccessError, "write through its update", PermissionError),
    Row("extend a proxy's timeline", lambda w: w.proxy.timeline.extend(
        [9.0], T(np.zeros((1, 3)))), gsv.WriteAccessError, "belongs to", PermissionError),
    Row("replace a state variable's timeline", lambda w: setattr(
        w.sv, "timeline", SampledTimeline(gsv.Transform)), gsv.WriteAccessError,
        "cannot be replaced", PermissionError),
    Row("forged Writer", lambda w: gsv.Writer(w.owned, "intruder", 0), gsv.WriteAccessError,
        "only by StateVariable.claim_writer", PermissionError),
    Row("second claim", lambda w: w.owned.claim_writer("rogue"), gsv.WriteAccessError,
        "already has a writer", PermissionError),
    Row("claim with a non-string", lambda w: w.sv.claim_writer(3), gsv.ArgumentTypeError,
        "non-empty string", TE),
    Row("claim with an empty name", lambda w: w.sv.claim_writer(""), gsv.InvalidArgumentError,
        "non-empty string", V),
    Row("claim an analytic state variable", lambda w: gsv.StateVariable(
        "k", gsv.Offset, timeline=PolynomialTimeline(gsv.Offset, [1.0], 0.0)).claim_writer("e"),
        gsv.WriteAccessError, "takes no samples", PermissionError),
    Row("update a proxy", lambda w: w.proxy.update(9.0, T([0, 0, 0])), gsv.WriteAccessError,
        "read-only copy", PermissionError),
    Row("update_many a proxy", lambda w: w.proxy.update_many([9.0], T(np.zeros((1, 3)))),
        gsv.WriteAccessError, "read-only copy", PermissionError),
    Row("writer of a proxy", lambda w: w.proxy.claim_writer("e"), gsv.WriteAccessError,
        "no local writer", PermissionError),
    # ---------------------------------------------------------------- replication
    Row("receive not a batch", lambda w: w.proxy.receive([1, 2]), gsv.ArgumentTypeError,
        "takes a ReplicationBatch", TE),
    Row("receive NaN time in the middle", lambda w: w.proxy.receive(_nan_in_middle(w)),
        gsv.InvalidTimeError, "finite", V),
    Row("receive another state variable", lambda w: w.proxy.receive(_batch(w, name="other")),
        gsv.InvalidArgumentError, "'other'", V),
    Row("receive times and params differ", lambda w: w.proxy.receive(
        _batch(w, times=np.arange(3.0))), gsv.ShapeError, "params must have shape", V),
    Row("receive through < since", lambda w: w.proxy.receive(_batch(w, since=5, through=2)),
        gsv.InvalidArgumentError, "before batch.since", V),
    Row("receive negative sequence", lambda w: w.proxy.receive(_batch(w, since=-3)),
        gsv.InvalidArgumentError, "sequence number", V),
    Row("receive another relation", lambda w: w.proxy.receive(_batch(w, relation="Offset")),
        gsv.InvalidRelationshipError, "holds Transform", V),
    Row("receive params of the wrong shape", lambda w: w.proxy.receive(
        _batch(w, params=np.zeros((6, 6)))), gsv.ShapeError, "params", V),
    Row("receive a non-rotation", lambda w: w.proxy.receive(
        _batch(w, params=np.zeros((6, 4, 4)))), gsv.NotOnManifoldError, "invalid values", V),
    Row("receive a gap", lambda w: w.proxy.receive(_batch(w, since=7, through=20)),
        gsv.InvalidTimeError, "replication gap", V),
    Row("batch since a dropped window", lambda w: _window_gap(w), gsv.InvalidArgumentError,
        "fell out of its window", V),
    Row("batch since negative", lambda w: w.basis_sv.replication_batch(-1),
        gsv.InvalidArgumentError, "since must be in", V),
    Row("batch since a float", lambda w: w.basis_sv.replication_batch(1.5),
        gsv.ArgumentTypeError, "integer", TE),
    # ---------------------------------------------------------------- queries
    Row("at bool", lambda w: w.sv.at(True), gsv.ArgumentTypeError, "bool", TE),
    Row("at bool array", lambda w: w.sv.at(np.array([True, False])), gsv.ArgumentTypeError,
        "bool", TE),
    Row("at datetime64", lambda w: w.sv.at(np.datetime64("2026-01-01T00:00")),
        gsv.ArgumentTypeError, "gsv.time", TE),
    Row("at complex", lambda w: w.sv.at(1 + 2j), gsv.ArgumentTypeError, "complex", TE),
    Row("at objects", lambda w: w.sv.at(np.array([1.0, None], dtype=object)),
        gsv.ArgumentTypeError, "not numbers", TE),
    Row("at None", lambda w: w.sv.at(None), gsv.ArgumentTypeError, "NoneType", TE),
    Row("at string", lambda w: w.sv.at("2026-01-01"), gsv.InvalidTimeError, "from_iso", V),
    Row("at ragged list", lambda w: w.sv.at([[1.0], [1.0, 2.0]]), gsv.ArgumentTypeError,
        "list", TE),
    Row("at inf", lambda w: w.sv.at(np.inf), gsv.InvalidTimeError, "finite", V),
    Row("at an int too large for a float", lambda w: w.sv.at(10**400), gsv.InvalidTimeError,
        "finite", V),
    Row("at outside coverage", lambda w: w.vsv.at(-1.0), gsv.TimelineBackwardError,
        "before its coverage", V),
    Row("at with no samples", lambda w: _sv().at(1.0), gsv.TimelineForwardError,
        "no samples yet", V),
    Row("latest with no samples", lambda w: _sv().latest(), gsv.TimelineForwardError,
        "no samples yet", V),
    Row("piecewise query in a gap", lambda w: PiecewiseTimeline([
        ConstantTimeline(gsv.Offset(1.0), start=0.0, end=1.0, name="a"),
        ConstantTimeline(gsv.Offset(2.0), start=2.0, end=3.0, name="b")]).at(1.5),
        gsv.TimelineRangeError, "falls in a gap between pieces 'a'", V),
    Row("matrix timeline after its coverage", lambda w: MatrixTimeline(
        [0.0, 1.0], np.zeros((2, 3, 3))).at([0.5, 2.0]), gsv.TimelineForwardError,
        "t=2.0 is after its coverage [0.0, 1.0] (by 1 s)", V),
    Row("times of an analytic state variable", lambda w: gsv.StateVariable(
        "k", gsv.Offset, timeline=PolynomialTimeline(gsv.Offset, [1.0], 0.0)).times,
        gsv.InvalidRelationshipError, "no sample times", V),
    # ---------------------------------------------------------------- derived state variables
    Row("derived non-callable", _derived(3), gsv.ArgumentTypeError, "must be callable", TE),
    Row("derived inputs not a list", _derived(lambda t, x: x, inputs=3),
        gsv.ArgumentTypeError, "list of state variables", TE),
    Row("derived input not a state variable", _derived(lambda t, x: x, inputs=[3]),
        gsv.ArgumentTypeError, "inputs must be state variables", TE),
    Row("derived returns another type", lambda w: _derived(lambda t, x: 3)(w).at(1.0),
        gsv.CallbackError, "returned int", V),
    Row("derived returns NaN", lambda w: _derived(
        lambda t, x: gsv.Offset.core.new(np.full(t.shape, np.nan), None))(w).at(1.0),
        gsv.CallbackError, "NaN", V),
    Row("derived returns the wrong shape", lambda w: _derived(
        lambda t, x: gsv.Offset(np.zeros(5)))(w).at(np.array([1.0, 2.0])),
        gsv.CallbackError, "batch shape (5,)", V),
    Row("derived function raises", lambda w: _derived(lambda t, x: 1 / 0)(w).at(1.0),
        gsv.CallbackError, "ZeroDivisionError", V),
    Row("update a derived", lambda w: _derived(lambda t, x: x)(w).update(0.0, gsv.Offset(1.0)),
        gsv.WriteAccessError, "takes no updates", PermissionError),
    Row("update_many a derived", lambda w: _derived(lambda t, x: x)(w).update_many(
        [0.0], gsv.Offset([1.0])), gsv.WriteAccessError, "takes no updates", PermissionError),
    # ---------------------------------------------------------------- analytic timelines
    Row("piecewise with a non-timeline", lambda w: PiecewiseTimeline([3]),
        gsv.ArgumentTypeError, "pieces must be timelines", TE),
    Row("piecewise empty", lambda w: PiecewiseTimeline([]), gsv.InvalidArgumentError,
        "at least one piece", V),
    Row("piecewise not a list", lambda w: PiecewiseTimeline(None), gsv.ArgumentTypeError,
        "list of timelines", TE),
    Row("piecewise overlap", lambda w: PiecewiseTimeline([
        ConstantTimeline(gsv.Offset(1.0), start=0.0, end=2.0),
        ConstantTimeline(gsv.Offset(1.0), start=1.0, end=3.0)]), gsv.InvalidArgumentError,
        "overlap", V),
    Row("piecewise mixed types", lambda w: PiecewiseTimeline([
        ConstantTimeline(gsv.Offset(1.0), start=0.0, end=1.0),
        ConstantTimeline(gsv.Transform.identity(), start=2.0, end=3.0)]),
        gsv.InvalidRelationshipError, "share one relationship type", V),
    Row("chebyshev zero records", lambda w: _cheb(0.0, 1.0, np.zeros((0, 3, 3))),
        gsv.ShapeError, "at least one record", V),
    Row("chebyshev position_scale nan", lambda w: _cheb(0.0, 1.0, CHEB, position_scale=np.nan),
        gsv.InvalidArgumentError, "finite", V),
    Row("chebyshev position_scale zero", lambda w: _cheb(0.0, 1.0, CHEB, position_scale=0),
        gsv.InvalidArgumentError, "nonzero", V),
    Row("chebyshev intlen zero", lambda w: _cheb(0.0, 0.0, CHEB), gsv.InvalidArgumentError,
        "positive", V),
    Row("chebyshev intlen string", lambda w: _cheb(0.0, "1 day", CHEB), gsv.ArgumentTypeError,
        "real number", TE),
    Row("chebyshev velocity shape", lambda w: _cheb(0.0, 1.0, CHEB,
                                                    velocity_coefficients=np.zeros((3, 3))),
        gsv.ShapeError, "velocity_coefficients", V),
    Row("chebyshev of Link", lambda w: ChebyshevTimeline(gsv.Link, 0.0, 1.0, CHEB),
        gsv.InvalidRelationshipError, "Transform translations or Offset", V),
    Row("kepler mu string", lambda w: _conic(mu="big"), gsv.ArgumentTypeError, "real number", TE),
    Row("kepler mu negative", lambda w: _conic(mu=-1.0), gsv.InvalidValueError, "positive", V),
    Row("kepler rectilinear", lambda w: _conic(position=[1e6, 0, 0], velocity=[1e3, 0, 0]),
        gsv.InvalidValueError, "rectilinear", V),
    Row("kepler position shape", lambda w: _conic(position=[1.0, 2.0]), gsv.ShapeError,
        "(..., 3)", V),
    Row("kepler OD covariance as (rho, phi)", lambda w: _conic(
        covariance=np.diag([1e6, 1e6, 1e6, 1e-2, 1e-2, 1e-2])), gsv.CovarianceError,
        "state_covariance=", V),
    Row("kepler both covariances", lambda w: _conic(covariance=np.zeros((6, 6)),
                                                    state_covariance=np.eye(6)),
        gsv.InvalidArgumentError, "not both", V),
    Row("kepler state covariance shape", lambda w: _conic(state_covariance=np.eye(3)),
        gsv.ShapeError, "6, 6", V),
    Row("kepler state covariance not PSD", lambda w: _conic(state_covariance=-np.eye(6)),
        gsv.CovarianceError, "positive semi-definite", V),
    Row("kepler elements shape", lambda w: KeplerConic.from_elements([1.0, 2.0]),
        gsv.InvalidValueError, "rp, ecc", V),
    Row("kepler start > end", lambda w: _conic(start=5.0, end=1.0), gsv.InvalidArgumentError,
        "start <= end", V),
    Row("window bound nan", lambda w: ConstantTimeline(gsv.Offset(1.0), start=np.nan),
        gsv.InvalidArgumentError, "NaN", V),
    Row("window bound string", lambda w: ConstantTimeline(gsv.Offset(1.0), end="later"),
        gsv.ArgumentTypeError, "number of seconds", TE),
    Row("polynomial empty", lambda w: PolynomialTimeline(gsv.Transform, np.zeros((0, 3)), 0.0),
        gsv.ShapeError, "degree + 1", V),
    Row("polynomial offset covariance shape", lambda w: PolynomialTimeline(
        gsv.Offset, [1.0], 0.0, covariance=[1.0, 2.0]), gsv.ShapeError, "one variance", V),
    Row("constant timeline of a batch", lambda w: ConstantTimeline(gsv.Offset([1.0, 2.0])),
        gsv.InvalidRelationshipError, "one known relationship value", V),
    Row("constant-rate angular velocity batch", lambda w: ConstantRateRotation(
        [0, 0, 0, 1], [[0.0, 0.0, 1.0]], 0.0), gsv.ShapeError, "one angular velocity", V),
    Row("timeline name not a string", lambda w: SampledTimeline(gsv.Offset, name=3),
        gsv.ArgumentTypeError, "name must be a string", TE),
    Row("matrix timeline bool times", lambda w: MatrixTimeline([True, False],
                                                               np.zeros((2, 3, 3))),
        gsv.ArgumentTypeError, "bool", TE),
    Row("matrix timeline decreasing", lambda w: MatrixTimeline([1.0, 0.0], np.zeros((2, 3, 3))),
        gsv.InvalidTimeError, "increase strictly", V),
    # ---------------------------------------------------------------- gsv.time
    Row("to_iso string", lambda w: gsv.time.to_iso("x"), gsv.InvalidTimeError, "string", V),
    Row("to_iso digits negative", lambda w: gsv.time.to_iso(0.0, digits=-1),
        gsv.InvalidArgumentError, "[0, 9]", V),
    Row("to_iso digits string", lambda w: gsv.time.to_iso(0.0, digits="3"),
        gsv.ArgumentTypeError, "integer", TE),
    Row("from_iso garbage", lambda w: gsv.time.from_iso("yesterday"), gsv.InvalidTimeError,
        "ISO-8601", V),
    Row("from_astropy not a Time", lambda w: gsv.time.from_astropy(3.0), gsv.ArgumentTypeError,
        "astropy.time.Time", TE),
]


@rows_params(ROWS)
def test_bad_input(row):
    check(row)


def test_the_catalogue_is_large_enough():
    assert len(ROWS) >= 40
