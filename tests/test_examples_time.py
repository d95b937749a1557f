"""The time examples (issue: timelines) run as tests with asserted numbers. The 1000-waypoint
traverse is checked in test_examples.py, on the traverse the script itself builds."""

from __future__ import annotations

import interplanetary as ip
import numpy as np
import rover_traverse as rt

import gsv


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
