"""The rover traverse of Bennett & Rasmussen (2002), section 3: dynamic topology over time.

The rover's location relative to the landing site is derived from a sequence of offsets between
waypoints. At each traverse a new waypoint is identified: while the rover drives, visual odometry
estimates its pose relative to the waypoint it left (a state variable sampled over the traverse);
on arrival the last estimate becomes the new waypoint-to-waypoint edge, and the rover's edge moves
to the new waypoint. The query "rover relative to the landing site" works at any time of the
current traverse, along the whole chain, for one time or many.

Run: ``python examples/rover_traverse.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

import gsv

LEG_SECONDS = 100.0
SAMPLES_PER_LEG = 11


@dataclass
class Traverse:
    gsv: gsv.BasisGSV
    legs: list[gsv.Transform] = field(default_factory=list)  # true offsets, for checking
    rover_edge: gsv.Edge | None = None
    odometry: gsv.StateVariable[gsv.Transform] | None = None
    t: float = 0.0

    @property
    def waypoints(self) -> int:
        return len(self.legs)


def leg_cov(distance: float) -> np.ndarray:
    """Visual odometry: 1 % of distance (1 sigma) in position, 0.1° per leg in heading."""
    return np.diag([(0.01 * distance) ** 2] * 3 + [1e-8, 1e-8, (0.1 * np.pi / 180) ** 2])


def start(rng: np.random.Generator) -> Traverse:
    g = gsv.BasisGSV("surface", gsv.Transform)
    g.add_node("landing site")
    return Traverse(g)


def drive(tr: Traverse, rng: np.random.Generator) -> None:
    """One traverse: drive to a new waypoint, sampling odometry, then make it a waypoint."""
    here = "landing site" if tr.waypoints == 0 else f"w{tr.waypoints}"
    distance = rng.uniform(5.0, 15.0)
    turn = rng.uniform(-40.0, 40.0)
    final = gsv.Transform.from_components(
        [distance * np.cos(np.radians(turn / 2)), distance * np.sin(np.radians(turn / 2)), 0.0],
        Rotation.from_euler("z", turn, degrees=True),
    )
    odo = gsv.StateVariable(f"odometry leg {tr.waypoints + 1}", gsv.Transform)
    s = np.linspace(0.0, 1.0, SAMPLES_PER_LEG)
    times = tr.t + s * LEG_SECONDS
    poses = gsv.Transform.exp(final.log()[None, :] * s[:, None])  # a constant-curvature arc
    covs = np.stack([leg_cov(distance) * max(x, 1e-6) for x in s])
    odo.update_many(times, poses.with_covariance(covs))
    if tr.rover_edge is not None:
        tr.gsv.remove_edge(tr.rover_edge)
    tr.rover_edge = tr.gsv.add_edge(here, "rover", odo, name="odometry")
    tr.odometry = odo
    tr.t = float(times[-1])
    tr.legs.append(final)


def arrive(tr: Traverse) -> None:
    """The rover's last estimate becomes the edge from the previous waypoint to a new one."""
    assert tr.odometry is not None
    here = "landing site" if tr.waypoints == 1 else f"w{tr.waypoints - 1}"
    tr.gsv.add_edge(here, f"w{tr.waypoints}", tr.odometry.latest(), name="waypoint")


def run(n_waypoints: int, seed: int = 1) -> Traverse:
    rng = np.random.default_rng(seed)
    tr = start(rng)
    for _ in range(n_waypoints):
        if tr.waypoints:
            arrive(tr)
        drive(tr, rng)
    return tr


def main() -> None:
    tr = run(1000)
    times = np.linspace(tr.t - LEG_SECONDS, tr.t, 5)
    d = tr.gsv.derivation("landing site", "rover", t=times)
    v = d.value
    assert isinstance(v, gsv.Transform)
    print(f"{tr.waypoints} waypoints; the rover relative to the landing site along {len(d)} edges")
    for t, p, c in zip(times, v.translation, v.covariance, strict=True):
        sig = np.sqrt(np.trace(c[:3, :3]))
        print(f"  t={t:9.1f} s  position {np.array2string(p, precision=1)} m  ±{sig:.1f} m")


if __name__ == "__main__":
    main()
