"""The time examples (issue: timelines) run as tests with asserted numbers."""

from __future__ import annotations

import interplanetary as ip
import numpy as np
import rover_traverse as rt
from helpers import assert_ulps_close

import gsv


def test_rover_traverse_1000_waypoints():
    tr = rt.run(1000)
    g = tr.gsv
    assert len(g.nodes) == 1 + 999 + 1  # landing site, w1..w999 reached, the rover on leg 1000
    # at odometry sample times, where the interpolant equals the arc exactly
    times = tr.t - rt.LEG_SECONDS + rt.LEG_SECONDS * np.array([0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0])
    d = g.derivation("landing site", "rover", t=times)
    assert len(d) == 1000
    assert d.path[0] == "landing site" and d.path[-2] == "w999" and d.path[-1] == "rover"
    # truth: compose the legs in numpy (the odometry has no noise; the arc is Exp(s log(leg)))
    m = np.eye(4)
    for leg in tr.legs[:-1]:
        m = m @ leg.as_matrix()
    for t, got in zip(times, d.value.as_matrix(), strict=True):
        s = (t - (tr.t - rt.LEG_SECONDS)) / rt.LEG_SECONDS
        last = gsv.Transform.exp(tr.legs[-1].log() * s).as_matrix()
        assert np.allclose(got, m @ last, atol=1e-8)
    # covariance: Σ = Σ_k Ad(P_{k-1}) Σ_k Ad(P_{k-1})ᵀ accumulated independently
    P = np.eye(4)
    cov = np.zeros((6, 6))
    for leg in tr.legs[:-1]:
        dist = np.linalg.norm(leg.translation)
        a = gsv.Transform.from_matrix(P).adjoint()
        cov += a @ rt.leg_cov(dist) @ a.T
        P = P @ leg.as_matrix()
    a = gsv.Transform.from_matrix(P).adjoint()
    cov_end = cov + a @ rt.leg_cov(np.linalg.norm(tr.legs[-1].translation)) @ a.T
    assert np.allclose(d.value.covariance[-1], cov_end, rtol=1e-9, atol=1e-12)
    # the same at a single time, and batch equals scalar
    one = g.relationship("landing site", "rover", t=float(times[3]))
    assert_ulps_close(one.params, d.value.params[3])
    # the position uncertainty grows along the chain: at w500 it is below the rover's
    half = g.relationship("landing site", "w500")
    assert np.trace(half.covariance[:3, :3]) < np.trace(d.value.covariance[-1][:3, :3])


def test_rover_edge_moves_with_each_traverse():
    tr = rt.run(3)
    rover_edges = [e for e in tr.gsv.edges if e.to == "rover"]
    assert len(rover_edges) == 1 and rover_edges[0].frm == "w2"
    old_leg_time = 50.0  # during traverse 1: no longer in the graph, the query says so
    try:
        tr.gsv.relationship("landing site", "rover", t=old_leg_time)
    except gsv.TimelineBackwardError as e:
        assert "before its coverage" in str(e)
    else:
        raise AssertionError("expected TimelineBackwardError")


def test_interplanetary_same_query_every_phase():
    m = ip.build()
    nav = m.nav
    for t, edge in ((1 * ip.DAY, m.launch), (100 * ip.DAY, m.cruise), (250 * ip.DAY, m.approach)):
        d = nav.derivation("Mars", "spacecraft", t=t)
        assert edge in d.edges
    times = np.linspace(0.5, 259.5, 60) * ip.DAY
    v = nav.relationship("Mars", "spacecraft", t=times, per_time=True)
    assert v.shape == (60,)
    # the derived trajectory is continuous across each handover: both phases agree at the instant
    for t, old, new in ((ip.CRUISE, m.launch, m.cruise), (ip.APPROACH, m.cruise, m.approach)):
        ds = nav.derivations("Mars", "spacecraft", t=t, n=3)
        by_old = next(d for d in ds if old in d.edges).value
        by_new = next(d for d in ds if new in d.edges).value
        assert np.allclose(by_old.translation, by_new.translation, rtol=0, atol=1e-3)
        assert np.allclose(by_old.velocity, by_new.velocity, rtol=0, atol=1e-9)
    # energy about Mars on approach is conserved along the approach conic
    late = nav.relationship("Mars", "spacecraft", t=np.array([201.0, 230.0, 259.0]) * ip.DAY,
                            per_time=True)
    r = np.linalg.norm(late.translation, axis=-1)
    vel = np.linalg.norm(late.velocity, axis=-1)
    energy = vel**2 / 2 - ip.MU_MARS / r
    assert np.allclose(energy, energy[0], rtol=1e-9)
