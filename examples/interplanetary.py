"""A spacecraft trajectory whose direct relationship changes with the mission phase (paper §5,
"Dynamic Topology"): estimated relative to Earth after launch, relative to the Sun in cruise,
relative to Mars on approach. The query "spacecraft relative to Mars" keeps working throughout.

Each phase's trajectory is a Keplerian conic with a coverage window; at each handover the new
conic is initialized from the state the graph derives at that instant, so the derived trajectory
is continuous. Earth and Mars move on heliocentric conics. Times are TDB seconds past J2000.

Run: ``python examples/interplanetary.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import gsv
from gsv import KeplerConic

MU_SUN = 1.32712440018e20
MU_EARTH = 3.986004418e14
MU_MARS = 4.282837e13
AU = 1.495978707e11
DAY = 86400.0

LAUNCH = 0.0
CRUISE = 3 * DAY  # handover Earth → Sun
APPROACH = 200 * DAY  # handover Sun → Mars
END = 260 * DAY


@dataclass
class Mission:
    nav: gsv.BasisGSV
    launch: gsv.Edge
    cruise: gsv.Edge
    approach: gsv.Edge


def circular(radius: float, mu: float, phase: float, inc: float = 0.0) -> KeplerConic:
    v = np.sqrt(mu / radius)
    r = radius * np.array([np.cos(phase), np.sin(phase), 0.0])
    vel = v * np.array([-np.sin(phase), np.cos(phase) * np.cos(inc), np.cos(phase) * np.sin(inc)])
    return KeplerConic(r, vel, 0.0, mu)


def handover(nav: gsv.BasisGSV, frm: str, t: float, mu: float, end: float) -> KeplerConic:
    """A conic about ``frm`` from the spacecraft state the graph derives at ``t``."""
    state = nav.relationship(frm, "spacecraft", t=t)
    assert isinstance(state, gsv.Transform)
    return KeplerConic(state.translation, state.velocity, t, mu, start=t, end=end,
                       name=f"spacecraft wrt {frm}")


def build() -> Mission:
    nav = gsv.BasisGSV("navigation", gsv.Transform)
    nav.add_edge("Sun", "Earth", circular(AU, MU_SUN, 0.3), name="Earth orbit")
    nav.add_edge("Sun", "Mars", circular(1.524 * AU, MU_SUN, 1.6, inc=0.032), name="Mars orbit")
    # after launch: a hyperbolic escape estimated relative to Earth
    departure = KeplerConic([6.7e6, 0.0, 0.0], [0.0, 11.4e3, 1.0e3], LAUNCH, MU_EARTH,
                            start=LAUNCH, end=CRUISE, name="spacecraft wrt Earth")
    launch = nav.add_edge("Earth", "spacecraft", departure, name="launch")
    cruise = nav.add_edge("Sun", "spacecraft", handover(nav, "Sun", CRUISE, MU_SUN, APPROACH),
                          name="cruise")
    approach = nav.add_edge("Mars", "spacecraft",
                            handover(nav, "Mars", APPROACH, MU_MARS, END), name="approach")
    return Mission(nav, launch, cruise, approach)


def main() -> None:
    m = build()
    times = np.array([1.0, 2.0, 10.0, 100.0, 199.0, 201.0, 250.0]) * DAY
    v = m.nav.relationship("Mars", "spacecraft", t=times, per_time=True)
    assert isinstance(v, gsv.Transform)
    for t, p, vel in zip(times, v.translation, v.velocity, strict=True):
        print(f"  day {t / DAY:6.1f}: spacecraft wrt Mars {np.linalg.norm(p) / AU:7.4f} AU, "
              f"{np.linalg.norm(vel) / 1e3:6.2f} km/s")


if __name__ == "__main__":
    main()
