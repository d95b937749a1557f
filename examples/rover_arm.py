"""The rover-arm example of Bennett & Rasmussen (2002), figures 3 and 5.

A rover (body frame A) has an arm: upper arm B, forearm C, end effector D. A rock E was located by
binocular vision relative to the rover body (A→E); the end effector's proximity sensor measures
the rock directly (D→E). The relationship d = T_D_E has two derivations:

    D→E directly                         (proximity sensor, BGSV3)
    D→C→B→A→E                            T_C_D⁻¹ @ T_B_C⁻¹ @ T_A_B⁻¹ @ T_A_E

Four constituent GSVs of one composite, "frames":

    PGSV1  ground-estimated navigation: Sun→Earth, Sun→Mars, Mars→landing site
           (a proxy GSV in a real deployment; a basis GSV stands in for it here)
    BGSV2  rover navigation: landing site→A (rover location), A→E (rock by vision)
    BGSV3  proximity sensor: D→E
    BGSV4  arm kinematics: A→B, B→C, C→D, and A→antenna

Arbitration (the default utility: the most certain derivation, i.e. the smallest covariance
trace) picks the proximity sensor when the end effector is close to the rock and the sensor's
uncertainty is small, and the kinematic chain otherwise.

With ``adc_bias`` (rad), the three arm joints share an A-to-D converter bias (paper, section 5,
"Dependencies"): each joint angle error gets a common component, so the arm edges are correlated;
``set_dependencies`` records the cross-covariances and every derivation through the arm uses them.

Finally the arm moves: its joints become state variables sampled at 100 Hz, and the demo times
time-varying queries through the compiled core against the pure-Python path.

Run it with ``make demo``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

import gsv

DEG = np.pi / 180.0


def _cov(sigma_t: float, sigma_r_deg: float) -> np.ndarray:
    """Diagonal 6x6 covariance over (rho, phi): translation sigma in m, rotation sigma in deg."""
    return np.diag([sigma_t**2] * 3 + [(sigma_r_deg * DEG) ** 2] * 3)


# Arm geometry (metres, degrees) and its uncertainties.
T_A_B = gsv.Transform.from_components(
    [0.50, 0.00, 0.30], Rotation.from_euler("z", 30, degrees=True), _cov(0.001, 0.2)
)
T_B_C = gsv.Transform.from_components(
    [0.40, 0.00, 0.00], Rotation.from_euler("y", 20, degrees=True), _cov(0.001, 0.2)
)
T_C_D = gsv.Transform.from_components(
    [0.35, 0.00, 0.00], Rotation.from_euler("y", 45, degrees=True), _cov(0.001, 0.2)
)
#: Rock located by binocular vision relative to the rover body.
T_A_E = gsv.Transform.from_components(
    [0.95, 0.55, -0.35], Rotation.from_euler("z", -10, degrees=True), _cov(0.02, 0.5)
)
#: What the proximity sensor measures: the rock relative to the end effector, 3 mm off truth.
TRUE_T_D_E = T_C_D.inv() @ T_B_C.inv() @ T_A_B.inv() @ T_A_E
PROXIMITY_BIAS = np.array([0.003, 0.0, 0.0])


@dataclass
class RoverArm:
    frames: gsv.CompositeGSV
    pgsv1: gsv.BasisGSV
    bgsv2: gsv.BasisGSV
    bgsv3: gsv.BasisGSV
    bgsv4: gsv.BasisGSV
    proximity: gsv.Edge
    arm_edges: tuple[gsv.Edge, ...] = ()


def joint_direction(t: gsv.Transform, axis: np.ndarray) -> np.ndarray:
    """The left perturbation ``xi`` of ``T_from_to`` per radian of joint-angle error about ``axis``
    (in the "from" frame, through the "to" origin): ``(-axis x t, axis)``."""
    return np.concatenate([-np.cross(axis, t.translation), axis])


def build(proximity_sigma: float = 0.001, adc_bias: float = 0.0) -> RoverArm:
    """The composite of figure 5; ``proximity_sigma`` is the sensor's translation sigma (m);
    ``adc_bias`` the sigma (rad) of a joint-angle bias common to the three arm joints."""
    pgsv1 = gsv.BasisGSV("PGSV1", gsv.Transform)
    pgsv1.add_edge("Sun", "Earth", gsv.Transform.from_components([1.496e11, 0.0, 0.0]))
    pgsv1.add_edge("Sun", "Mars", gsv.Transform.from_components([-1.6e11, 1.7e11, 0.0]))
    pgsv1.add_edge(
        "Mars",
        "landing site",
        gsv.Transform.from_components(
            [3.3895e6, 0.0, 0.0], Rotation.from_euler("y", 90, degrees=True)
        ),
    )

    bgsv2 = gsv.BasisGSV("BGSV2", gsv.Transform)
    bgsv2.add_edge(
        "landing site",
        "A",
        gsv.Transform.from_components(
            [120.0, -35.0, 0.0], Rotation.from_euler("z", 75, degrees=True), _cov(0.5, 1.0)
        ),
        name="rover location",
    )
    bgsv2.add_edge("A", "E", T_A_E, name="rock by vision")

    bgsv3 = gsv.BasisGSV("BGSV3", gsv.Transform)
    measured = gsv.Transform.from_components(
        TRUE_T_D_E.translation + PROXIMITY_BIAS,
        TRUE_T_D_E.rotation,
        _cov(proximity_sigma, 0.2),
    )
    proximity = bgsv3.add_edge("D", "E", measured, name="proximity sensor")

    bgsv4 = gsv.BasisGSV("BGSV4", gsv.Transform)
    joints = [(T_A_B, [0.0, 0.0, 1.0]), (T_B_C, [0.0, 1.0, 0.0]), (T_C_D, [0.0, 1.0, 0.0])]
    g = [joint_direction(t, np.array(ax)) for t, ax in joints]
    values = [t.with_covariance(t.covariance + adc_bias**2 * np.outer(gi, gi))
              for (t, _), gi in zip(joints, g, strict=True)]
    arm = (
        bgsv4.add_edge("A", "B", values[0], name="shoulder"),
        bgsv4.add_edge("B", "C", values[1], name="elbow"),
        bgsv4.add_edge("C", "D", values[2], name="wrist"),
    )
    if adc_bias:
        bgsv4.set_dependencies({
            (arm[i], arm[j]): adc_bias**2 * np.outer(g[i], g[j])
            for i in range(3) for j in range(i + 1, 3)
        })
    bgsv4.add_edge(
        "A", "antenna", gsv.Transform.from_components([-0.3, 0.2, 0.8]), name="antenna mast"
    )

    frames = gsv.CompositeGSV("frames", [pgsv1, bgsv2, bgsv3, bgsv4])
    return RoverArm(frames, pgsv1, bgsv2, bgsv3, bgsv4, proximity, arm)


def position_sigma_mm(t: gsv.Transform) -> float:
    """The 3-D RMS uncertainty of E's position in D, in mm: the root of the trace of
    ``position_covariance()``. (Not the covariance's first block, which is rho: the position also
    moves with the attitude error, by ``t x phi``.)"""
    return float(np.sqrt(np.trace(t.position_covariance()))) * 1e3


def main() -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=130)
    console.print(
        "[bold]gsv demo: the rover-arm example[/bold] (Bennett & Rasmussen 2002, figs. 3 and 5)"
    )
    console.print(
        "Relationship d = T_D_E: the rock E relative to the end effector D. Composite 'frames' of "
        "PGSV1, BGSV2, BGSV3, BGSV4.\nDefault arbitration: the most certain derivation (largest "
        "utility = -trace of the derived covariance), ties by fewer hops.\n"
    )
    for label, sigma in (("end effector far from the rock", 0.05), ("close to the rock", 0.001)):
        arm = build(proximity_sigma=sigma)
        ds = arm.frames.derivations("D", "E", n=5)
        table = Table(title=f"{label}: proximity sensor sigma = {sigma * 1e3:g} mm per axis")
        for col in ("rank", "path", "hops (edge [GSV], ⁻¹ = inverted)", "translation (mm)",
                    "σ position (mm)", "utility"):
            table.add_column(col)
        for rank, d in enumerate(ds, 1):
            v = d.value
            assert isinstance(v, gsv.Transform)
            table.add_row(
                str(rank) + (" ✔" if rank == 1 else ""),
                "→".join(d.path),
                "\n".join(repr(h) for h in d.hops),
                np.array2string(v.translation * 1e3, precision=1, separator=", "),
                f"{position_sigma_mm(v):.2f}",
                f"{d.utility:.3e}",
            )
        console.print(table)
        best = ds[0]
        other = ds[1]
        assert best.utility is not None and other.utility is not None
        console.print(
            f"Chosen: {'→'.join(best.path)} ({len(best)} hop{'s' * (len(best) != 1)}), because its "
            f"covariance trace {-best.utility:.3e} is smaller than {-other.utility:.3e} for "
            f"{'→'.join(other.path)}. Tried {ds.tried} candidate paths (exhaustive: "
            f"{ds.exhaustive}).\n"
        )

    console.print("[bold]Uncertainty: a common A-to-D bias of 0.3° on all three arm joints[/bold]")
    arm = build(proximity_sigma=0.002, adc_bias=np.radians(0.3))
    chain = arm.frames.derivation("D", "E", accept=lambda d: len(d) > 1)
    direct = arm.frames.derivation("D", "E", accept=lambda d: len(d) == 1)
    console.print(str(chain.budget()))
    fused = arm.frames.fuse("D", "E")
    assert isinstance(fused.value, gsv.Transform)
    console.print(
        f"\nFused estimate of T_D_E from both derivations: σ position "
        f"{position_sigma_mm(fused.value):.2f} mm (proximity alone "
        f"{position_sigma_mm(direct.value):.2f} mm, arm chain {position_sigma_mm(chain.value):.2f}"
        f" mm); derivations agree: p = {float(fused.p_value):.3f}"
    )
    console.print("\n[bold]Consistency report of the composite[/bold]")
    console.print(str(arm.frames.consistency_report()))
    arm.bgsv2.remove_edge(next(e for e in arm.bgsv2.edges if e.name == "rock by vision"))
    arm.bgsv2.add_edge("A", "E", T_A_E @ gsv.Transform.from_components([0.12, 0.0, 0.0]),
                       name="rock by vision (12 cm off)")
    console.print("…after a 12 cm error in the vision estimate of the rock:")
    console.print(str(arm.frames.consistency_report()))
    console.print(
        "One cycle cannot tell its edges apart, so every edge on it scores the same. A second, "
        "independent estimate of the rock (another camera) adds a cycle, and the faulty edge "
        "stands out:"
    )
    arm.bgsv2.add_edge("A", "E", T_A_E.with_covariance(_cov(0.02, 0.5)), name="rock by camera 2")
    console.print(str(arm.frames.consistency_report()))
    show_moving_arm(console)
    show_real_data(console)
    show_model(console)


def moving_arm(seconds: float = 60.0, rate_hz: float = 100.0) -> gsv.BasisGSV:
    """The arm moving: shoulder, elbow and wrist as state variables of their joint angles'
    estimates, sampled at ``rate_hz`` for ``seconds`` (each with the joint covariance)."""
    g = gsv.BasisGSV("BGSV4 (moving)", gsv.Transform)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    for name, (frm, to), base, axis, swing in (
        ("shoulder", ("A", "B"), T_A_B, "z", 20.0),
        ("elbow", ("B", "C"), T_B_C, "y", 15.0),
        ("wrist", ("C", "D"), T_C_D, "y", 30.0),
    ):
        angle = Rotation.from_euler(axis, (swing * np.sin(0.1 * t + len(name)))[:, None],
                                    degrees=True)
        sv = gsv.StateVariable(name, gsv.Transform)
        sv.update_many(t, gsv.Transform.from_components(
            np.broadcast_to(base.translation, (len(t), 3)), base.rotation * angle,
            np.broadcast_to(base.covariance, (len(t), 6, 6))))
        g.add_edge(frm, to, sv, name=name)
    return g


def _per_call(f: Callable[[], object], n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - start) / n


def show_moving_arm(console: Any) -> None:
    """Time-varying queries through the compiled core, against the pure-Python path."""
    g = moving_arm()
    console.print("\n[bold]The arm moving: time-varying joints[/bold]")
    n = len(g.edges[0].source.timeline.times)
    console.print(f"Shoulder, elbow and wrist are state variables with {n:,} estimates each "
                  "(100 Hz for 60 s); T_A_D interpolates each joint (slerp) at the query time "
                  "and propagates their covariances.")
    v = g.relationship("A", "D", t=12.345)
    assert isinstance(v, gsv.Transform)
    console.print(f"T_A_D at t = 12.345 s: translation "
                  f"{np.array2string(v.translation * 1e3, precision=1, separator=', ')} mm, "
                  f"σ position {position_sigma_mm(v):.2f} mm")
    rng = np.random.default_rng(1)
    times = rng.uniform(0.0, 59.99, 100_000)
    it = iter(times.tolist() * 2)
    compiled = _per_call(lambda: g.relationship("A", "D", t=next(it)), 2000)
    batch = _per_call(lambda: g.relationship("A", "D", t=times), 1)
    native = g.relationship("A", "D", t=times[:1000])
    old = gsv.use_native(False) if gsv.native_available() else False
    try:
        python = _per_call(lambda: g.relationship("A", "D", t=next(it)), 100)
        reference = g.relationship("A", "D", t=times[:1000])
        python_batch = _per_call(lambda: g.relationship("A", "D", t=times[:10_000]), 1) * 10
    finally:
        if gsv.native_available():
            gsv.use_native(old)
    assert isinstance(native, gsv.Transform) and isinstance(reference, gsv.Transform)
    diff = float(np.max(np.abs(native.as_matrix() - reference.as_matrix())))
    engine = ("the compiled core" if gsv.native_enabled()
              else "the pure-Python path (core switched off)")
    console.print(
        f"relationship(t), one time:        {compiled * 1e6:8.1f} µs with {engine}, "
        f"{python * 1e6:8.1f} µs on the pure-Python path\n"
        f"relationship(times), 100,000 times: {batch * 1e3:6.1f} ms with {engine}, "
        f"{python_batch * 1e3:6.1f} ms on the pure-Python path (10,000 times, scaled)\n"
        f"The two paths agree to {diff:.1e} (largest difference over 1,000 times; switch with "
        "gsv.use_native or GSV_PURE_PYTHON=1)"
    )


def show_real_data(console: Any) -> None:
    """Real data through gsv.io: JPL's DE421 ephemeris (the SPK file skyfield-data ships)."""
    from pathlib import Path

    console.print("\n[bold]Real data: Mars from Earth, from JPL's DE421 (gsv.io.read_spk)[/bold]")
    try:
        import skyfield_data
    except ImportError:
        console.print("skyfield-data is not installed (pip install skyfield-data); skipped")
        return
    de421 = Path(skyfield_data.__file__).parent / "data" / "de421.bsp"
    planets = gsv.io.read_spk(de421)
    et = np.linspace(0.0, 86400.0 * 780, 100_000)  # TDB seconds past J2000: one synodic period
    start = time.perf_counter()
    T = planets.relationship("EARTH", "MARS BARYCENTER", t=et)
    spent = time.perf_counter() - start
    km = np.linalg.norm(T.translation, axis=1) / 1e3
    i, j = int(np.argmin(km)), int(np.argmax(km))
    console.print(
        f"{len(planets.nodes)} bodies; EARTH → MARS BARYCENTER is derived through EARTH "
        f"BARYCENTER and the solar system barycentre (three Chebyshev segments). At 100,000 "
        f"times over 780 days ({spent * 1e3:.0f} ms): closest {km[i]:,.0f} km on day "
        f"{et[i] / 86400:.0f}, farthest {km[j]:,.0f} km on day {et[j] / 86400:.0f}. "
        f"`gsv brief {de421.name}` lists the file's segments."
    )


def show_model(console: Any) -> None:
    """The same system as a model file, split into the paper's deployments (gsv.load_model)."""
    from pathlib import Path

    path = Path(__file__).parent / "models" / "rover_arm.toml"
    console.print(f"\n[bold]The rover arm as a model file ({path.name}, gsv.load_model)[/bold]")
    model = gsv.load_model(path)
    for d in model.deployments:
        svs = [n for n, sv in model.table("state_variables").items() if sv["deployment"] == d]
        needs = model.proxies_needed(d)
        console.print(f"deployment {d}: estimates {', '.join(svs)}"
                      + (f"; mirrors {', '.join(f'{g} of {s}' for g, s in needs.items())}"
                         if needs else ""), highlight=False)
    frames = model.build().composites["frames"]
    tt = np.linspace(0.0, 10.0, 101)  # the model's example estimates: the sensor sharpens
    chosen = frames.relationship("D", "E", t=tt, per_time=True)
    direct = next(d for d in frames.derivations("D", "E", t=5.0, n=2) if len(d) == 1)
    sensor = np.all(np.isclose(chosen.translation, direct.evaluate(tt).translation), axis=-1)
    console.print(
        f"Choosing per time over 10 s, D → E leaves the arm chain for the proximity sensor at "
        f"t = {tt[np.argmax(sensor)]:.1f} s. `gsv check`, `gsv plot` and `gsv draw` take the "
        "file; `make demo-deploy` runs ground and rover as two processes over Zenoh.",
        highlight=False)


if __name__ == "__main__":
    main()
