"""The Mars lander torque example of Bennett & Rasmussen (2002), section 6.

Frames: the spacecraft basebody SC, its centre of mass COM, and four roll thrusters RT1..RT4.
The COM offset from SC is a *derived* state variable: computed from a dry-mass parameter and a
propellant state that depletes during descent. Thruster frames are calibration parameters
(translations and alignments relative to SC, with uncertainty). Each thruster fires along +z of
its own frame.

    Torque_i = (COM→RT_i × force direction_i) · thrust level_i

where COM→RT_i is the derived location of RT_i in the COM frame (along COM→SC→RT_i) and the force
direction is rotated into the COM frame by the same derived transform. Both come out of
``g.express`` with their uncertainty.

Run: ``python examples/lander_torque.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

import gsv

DRY_MASS = 600.0  # kg
DRY_COM = np.array([0.02, -0.01, 0.45])  # m, in SC
TANK = np.array([0.0, 0.0, 0.30])  # propellant centroid in SC, m
THRUST = 22.0  # N per roll thruster
RADIUS = 1.1  # m from the SC z axis
HEIGHT = 0.6  # m


@dataclass
class Lander:
    frames: gsv.CompositeGSV
    propellant: gsv.StateVariable[gsv.Offset]
    thrusters: list[str]


def com_of_masses(t: np.ndarray, dry: gsv.Offset, propellant: gsv.Offset) -> gsv.Transform:
    """T_SC_COM: the centre of mass of the dry mass (at DRY_COM) and the propellant (at TANK),
    a pure translation; the masses' variances move it along (DRY_COM - COM) / M and
    (TANK - COM) / M (M the total mass), plus a 1 mm floor for the centroids themselves."""
    d, m = dry.value[..., None], propellant.value[..., None]
    com = (d * DRY_COM + m * TANK) / (d + m)
    s_dry, s_prop = (DRY_COM - com) / (d + m), (TANK - com) / (d + m)
    cov = np.zeros(com.shape[:-1] + (6, 6))
    cov[..., :3, :3] = (dry.variance[..., None, None] * s_dry[..., :, None] * s_dry[..., None, :]
                        + propellant.variance[..., None, None] * s_prop[..., :, None]
                        * s_prop[..., None, :] + np.eye(3) * 1e-6)
    return gsv.Transform.from_components(com, None, cov)


def com_offset(t: np.ndarray, propellant: gsv.Offset) -> gsv.Transform:
    """T_SC_COM with the dry mass a known constant (DRY_MASS)."""
    return com_of_masses(t, gsv.Offset(np.full_like(propellant.value, DRY_MASS), 0.0),
                         propellant)


def build() -> Lander:
    propellant = gsv.StateVariable("propellant mass", gsv.Offset)
    for t, m in ((0.0, 250.0), (60.0, 180.0), (120.0, 95.0)):
        propellant.update(t, gsv.Offset(m, 2.0**2))
    com = gsv.DerivedStateVariable("COM offset", gsv.Transform, [propellant], com_offset)
    mass = gsv.BasisGSV("mass properties", gsv.Transform)
    mass.add_edge("SC", "COM", com, name="COM offset")
    calib = gsv.BasisGSV("device alignments", gsv.Transform)
    names = []
    for i in range(4):
        az = np.radians(45.0 + 90.0 * i)
        pos = [RADIUS * np.cos(az), RADIUS * np.sin(az), HEIGHT]
        # +z of the thruster frame points along the tangent (alternating sense for roll pairs)
        sense = 1.0 if i % 2 == 0 else -1.0
        tangent = sense * np.array([-np.sin(az), np.cos(az), 0.0])
        rot, _ = Rotation.align_vectors([tangent], [[0.0, 0.0, 1.0]])
        cov = np.diag([1e-6] * 3 + [np.radians(0.1) ** 2] * 3)
        calib.add_edge("SC", f"RT{i + 1}", gsv.Transform.from_components(pos, rot, cov),
                       name=f"roll thruster {i + 1}")
        names.append(f"RT{i + 1}")
    frames = gsv.CompositeGSV("frames", [mass, calib])
    return Lander(frames, propellant, names)


def torques(lander: Lander, t: object, levels: np.ndarray) -> np.ndarray:
    """Torque of each roll thruster about the COM, in COM axes: (n_thrusters, ..., 3)."""
    out = []
    for name, level in zip(lander.thrusters, levels, strict=True):
        arm = lander.frames.express(gsv.Point(name, [0.0, 0.0, 0.0]), "COM", t=t)
        force = lander.frames.express(gsv.Vector(name, [0.0, 0.0, 1.0]), "COM", t=t)
        out.append(np.cross(arm.coords, force.components) * level * THRUST)
    return np.stack(out)


def main() -> None:
    lander = build()
    levels = np.array([1.0, 0.0, 1.0, 0.0])  # a roll pair fires
    for t in (0.0, 120.0):
        tau = torques(lander, t, levels)
        arm = lander.frames.express(gsv.Point("RT1", [0, 0, 0]), "COM", t=t)
        sig = np.sqrt(np.diag(arm.covariance)) * 1e3
        print(f"t={t:5.0f} s: net torque about COM {np.array2string(tau.sum(0), precision=3)} N·m;"
              f" RT1 in COM {np.array2string(arm.coords, precision=4)} m ± "
              f"{np.array2string(sig, precision=2)} mm")


if __name__ == "__main__":
    main()
