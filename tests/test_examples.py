"""The paper's examples, run as tests with asserted numbers."""

from __future__ import annotations

import ast
import contextlib
import io
import runpy
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import rover_arm
import rover_traverse as rt
import voltage
from helpers import assert_ulps_close, se3_exp
from pose2d import Pose2D
from scipy.spatial.transform import Rotation

import gsv

ROOT = Path(__file__).resolve().parent.parent
_OUTPUT: dict[str, str] = {}
_TRAVERSE: list[rt.Traverse] = []  # the 1000-waypoint traverse rover_traverse.py builds


def _run_as_main(path: Path, before_main=None) -> None:
    """Run ``python <path>`` (no arguments) in this interpreter: the script's statements as the
    module ``__main__``, then its closing ``if __name__ == "__main__":`` block. ``before_main``
    sees the script's namespace between the two, so a test can record what ``main`` builds."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    *body, guard = tree.body
    assert isinstance(guard, ast.If) and ast.unparse(guard.test) == "__name__ == '__main__'"
    module = types.ModuleType("__main__")
    module.__file__ = str(path)
    main, argv = sys.modules["__main__"], sys.argv
    sys.modules["__main__"], sys.argv = module, [str(path)]
    try:
        exec(compile(ast.Module(body, []), str(path), "exec"), module.__dict__)
        if before_main is not None:
            before_main(module.__dict__)
        exec(compile(ast.Module([guard], []), str(path), "exec"), module.__dict__)
    finally:
        sys.modules["__main__"], sys.argv = main, argv


def _record_traverse(namespace) -> None:
    run = namespace["run"]

    def recording_run(*args, **kwargs):
        tr = run(*args, **kwargs)
        _TRAVERSE.append(tr)
        return tr

    namespace["run"] = recording_run


def run_example(script: str) -> str:
    """What ``python examples/<script>`` prints, run in this interpreter (as ``__main__``, with
    no arguments) instead of a new process each time; a script's output is computed once."""
    if script not in _OUTPUT:
        path = ROOT / "examples" / script
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            if script == "rover_traverse.py":  # its traverse is checked below: built once
                _run_as_main(path, _record_traverse)
            else:
                argv = sys.argv
                sys.argv = [str(path)]
                try:
                    runpy.run_path(str(path), run_name="__main__")
                finally:
                    sys.argv = argv
        _OUTPUT[script] = out.getvalue()
    return _OUTPUT[script]


def matrix(t, axis, deg):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler(axis, deg, degrees=True).as_matrix()
    m[:3, 3] = t
    return m


def ad(m):
    c, t = m[:3, :3], m[:3, 3]
    hat = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    out = np.zeros((6, 6))
    out[:3, :3] = out[3:, 3:] = c
    out[:3, 3:] = hat @ c
    return out


# Independent numpy construction of the kinematic chain D→C→B→A→E.
M_AB = matrix([0.50, 0.0, 0.30], "z", 30)
M_BC = matrix([0.40, 0.0, 0.0], "y", 20)
M_CD = matrix([0.35, 0.0, 0.0], "y", 45)
M_AE = matrix([0.95, 0.55, -0.35], "z", -10)
INV = np.linalg.inv
M_DE = INV(M_CD) @ INV(M_BC) @ INV(M_AB) @ M_AE


def chain_covariance():
    """Σ = Σ_i J_i Σ_i J_iᵀ, backward hops J_i = -Ad(P_i), the forward last hop Ad(P_3)."""
    arm = rover_arm._cov(0.001, 0.2)
    vision = rover_arm._cov(0.02, 0.5)
    p1 = INV(M_CD)
    p2 = p1 @ INV(M_BC)
    p3 = p2 @ INV(M_AB)
    total = np.zeros((6, 6))
    for p in (p1, p2, p3):
        total += ad(p) @ arm @ ad(p).T
    total += ad(p3) @ vision @ ad(p3).T
    return total


def test_rover_arm_two_derivations_with_numbers():
    arm = rover_arm.build(proximity_sigma=0.001)
    ds = arm.frames.derivations("D", "E", n=5)
    assert sorted(d.path for d in ds) == [("D", "C", "B", "A", "E"), ("D", "E")]
    assert ds.exhaustive and ds.tried == 2
    chain = next(d for d in ds if len(d) == 4)
    direct = next(d for d in ds if len(d) == 1)
    assert chain.gsvs == ("BGSV4", "BGSV4", "BGSV4", "BGSV2")
    assert [h.forward for h in chain.hops] == [False, False, False, True]
    assert direct.gsvs == ("BGSV3",)
    assert np.allclose(chain.value.as_matrix(), M_DE, atol=1e-12)
    assert np.allclose(chain.value.translation * 1e3, [453.5, 251.3, -282.3], atol=0.05)
    assert np.allclose(chain.value.covariance, chain_covariance(), atol=1e-12)
    assert np.trace(chain.value.covariance) == pytest.approx(1.819e-3, rel=1e-3)
    # the proximity measurement: truth + 3 mm along x of D
    assert np.allclose(direct.value.translation, M_DE[:3, 3] + [0.003, 0, 0], atol=1e-12)
    # The composite links across all four constituents: the rock relative to the Sun. With the
    # 1 mm proximity sensor, the arm plus sensor locate the rock better than vision does.
    sun_rock = arm.frames.derivations("Sun", "E", n=2)
    assert sun_rock[0].gsvs == ("PGSV1", "PGSV1", "BGSV2", "BGSV4", "BGSV4", "BGSV4", "BGSV3")
    assert sun_rock[1].gsvs == ("PGSV1", "PGSV1", "BGSV2", "BGSV2")


def test_rover_arm_arbitration_switch():
    """Proximity sensor chosen iff its covariance trace is below the arm chain's."""
    chain_trace = np.trace(chain_covariance())
    rot_var = 3 * (0.2 * np.pi / 180) ** 2
    threshold = np.sqrt((chain_trace - rot_var) / 3)  # sensor sigma where traces are equal
    assert threshold == pytest.approx(0.02437, abs=1e-5)
    close = rover_arm.build(proximity_sigma=threshold * 0.99)
    far = rover_arm.build(proximity_sigma=threshold * 1.01)
    assert close.frames.derivation("D", "E").path == ("D", "E")
    assert far.frames.derivation("D", "E").path == ("D", "C", "B", "A", "E")
    # by a pass/fail criterion instead: the sensor is out of range, never use it
    ok = close.frames.derivation("D", "E", accept=lambda d: close.proximity not in d.edges)
    assert ok.path == ("D", "C", "B", "A", "E")


def test_rover_arm_topology_change_switches_path():
    arm = rover_arm.build(proximity_sigma=0.001)
    assert arm.frames.derivation("D", "E").path == ("D", "E")
    arm.bgsv3.remove_edge(arm.proximity)  # sensor out of range: the edge goes away
    assert arm.frames.derivation("D", "E").path == ("D", "C", "B", "A", "E")


def test_voltage_example():
    p = voltage.build()
    r = p.gsv.relationship("spacecraft ground", "grid")
    assert float(r.value) == pytest.approx(1202.5)
    assert float(r.variance) == pytest.approx(0.05**2 + 2.0**2)
    back = p.gsv.relationship("grid", "spacecraft ground")
    assert float(back.value) == pytest.approx(-1202.5)
    assert float(back.variance) == pytest.approx(float(r.variance))
    # B - A with the shared A-to-D bias: σA² + σB² - 2 cov(A, B)
    h = p.gsv.relationship("chassis", "heater return")
    assert float(h.value) == pytest.approx(25.5)
    assert float(h.variance) == pytest.approx(0.05**2 + 0.08**2 - 2 * 0.003)
    # the grid relative to the heater return crosses both correlated edges, one inverted
    gh = p.gsv.relationship("heater return", "grid")
    assert float(gh.value) == pytest.approx(1202.5 - 28.0)
    assert float(gh.variance) == pytest.approx(0.08**2 + 0.05**2 + 2.0**2 - 2 * 0.003)


def test_pose2d_user_type_in_a_gsv():
    rng = np.random.default_rng(0)
    g = gsv.BasisGSV("plan", Pose2D)
    cov = np.diag([0.01, 0.02, 0.001])
    g.add_edge("map", "robot", Pose2D.from_xyt(2.0, 1.0, np.pi / 2, cov))
    g.add_edge("robot", "lidar", Pose2D.from_xyt(0.2, 0.0, 0.0))
    v = g.relationship("lidar", "map")
    assert np.allclose(v.params, [-1.2, 2.0, -np.pi / 2], atol=1e-12)
    # Monte Carlo reference for the propagated covariance (numeric Jacobians inside gsv)
    n = 200_000
    samples = Pose2D.core.new(
        np.array([2.0, 1.0, np.pi / 2]) + rng.multivariate_normal(np.zeros(3), cov, n), None
    )
    lidar = Pose2D.from_xyt(0.2, 0.0, 0.0)
    mc = (samples @ lidar).inv().params
    assert np.allclose(np.cov(mc.T), v.covariance, rtol=0.05, atol=2e-5)
    with pytest.raises(gsv.InvalidRelationshipError):
        g.add_edge("map", "x", gsv.Offset(1.0))


@pytest.mark.parametrize("script", ["rover_arm.py", "voltage.py", "pose2d.py", "rover_traverse.py",
                                    "interplanetary.py", "lander_torque.py",
                                    "traversability.py"])
def test_example_scripts_run(script):
    out = run_example(script)
    expected = {"rover_arm.py": "Chosen:", "voltage.py": "±", "pose2d.py": "covariance",
                "rover_traverse.py": "1000 waypoints", "interplanetary.py": "wrt Mars",
                "lander_torque.py": "net torque about COM",
                "traversability.py": "best route"}
    assert expected[script] in out


def test_rover_traverse_1000_waypoints():
    """The traverse ``python examples/rover_traverse.py`` builds (``run(1000)``, seed 1), checked
    against numpy; taken from the script's run instead of being built a second time."""
    run_example("rover_traverse.py")
    (tr,) = _TRAVERSE
    assert tr.waypoints == 1000
    g = tr.gsv
    assert len(g.nodes) == 1 + 999 + 1  # landing site, w1..w999 reached, the rover on leg 1000
    # at odometry sample times, where the interpolant equals the arc exactly
    times = tr.t - rt.LEG_SECONDS + rt.LEG_SECONDS * np.array([0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0])
    d = g.derivation("landing site", "rover", t=times)
    assert len(d) == 1000
    assert d.path[0] == "landing site" and d.path[-2] == "w999" and d.path[-1] == "rover"
    # truth: compose the legs in numpy (the odometry has no noise; the arc is Exp(s log(leg)));
    # covariance: Σ = Σ_k Ad(P_{k-1}) Σ_k Ad(P_{k-1})ᵀ accumulated independently, with the numpy
    # adjoint ``ad`` above (one pass over the legs' matrices for both)
    legs = [leg.as_matrix() for leg in tr.legs]
    m = np.eye(4)
    cov = np.zeros((6, 6))
    for leg in legs[:-1]:
        a = ad(m)
        cov += a @ rt.leg_cov(np.linalg.norm(leg[:3, 3])) @ a.T
        m = m @ leg
    for t, got in zip(times, d.value.as_matrix(), strict=True):
        s = (t - (tr.t - rt.LEG_SECONDS)) / rt.LEG_SECONDS
        last = gsv.Transform.exp(tr.legs[-1].log() * s).as_matrix()
        assert np.allclose(got, m @ last, atol=1e-8)
    a = ad(m)
    cov_end = cov + a @ rt.leg_cov(np.linalg.norm(legs[-1][:3, 3])) @ a.T
    assert np.allclose(d.value.covariance[-1], cov_end, rtol=1e-9, atol=1e-12)
    # the same at a single time, and batch equals scalar
    one = g.relationship("landing site", "rover", t=float(times[3]))
    assert_ulps_close(one.params, d.value.params[3])
    # the position uncertainty grows along the chain: at w500 it is below the rover's
    half = g.relationship("landing site", "w500")
    assert np.trace(half.covariance[:3, :3]) < np.trace(d.value.covariance[-1][:3, :3])


def test_demo_output_names_the_choice_and_why():
    out = run_example("rover_arm.py")
    assert out.count("Chosen: D→C→B→A→E") == 1 and out.count("Chosen: D→E") == 1
    assert "covariance trace" in out
    assert "uncertainty budget" in out and "Consistency report" in out
    # README: "make demo: every derivation of D→E, which one wins and why, an uncertainty
    # budget, a fused estimate and a loop-consistency report"
    assert "Fused estimate of T_D_E from both derivations" in out
    assert "Tried 2 candidate paths" in out  # every derivation of D→E: there are two
    # the model-file section: the deployments and the per-time switch to the sensor
    assert "deployment rover: estimates rover location, rock by vision, proximity sensor; " \
           "mirrors PGSV1 of ground" in out
    assert "for the proximity sensor at t = 3.7 s" in out
    assert "edges most likely at fault" in out
    # with the second camera's cycle, the corrupted vision edge ranks first
    last_ranking = out.rsplit("edges most likely at fault", 1)[1].splitlines()[1]
    assert "12 cm off" in last_ranking


def test_demo_sigma_position_is_the_true_position_sigma():
    """The demo's "σ position" column is the position of E in D, not the rho block (issue 8:
    it printed 1.73 mm where the truth is 3.40 mm). Reference: Monte Carlo of the sensor's
    left perturbation T = Exp(xi) T_mean."""
    arm = rover_arm.build(proximity_sigma=0.001)
    direct = arm.frames.derivation("D", "E")
    assert direct.path == ("D", "E")
    v = direct.value
    # plain draws: scrambled Sobol (scipy.stats.qmc) matched their accuracy with 8192 points
    # (offline: rms error 2.7e-4 vs 1.2e-3), but importing scipy.stats, which nothing else in
    # the suite needs, costs more (~0.8 s per worker) than these 200 000 draws (~0.3 s)
    rng = np.random.default_rng(8)
    xi = rng.multivariate_normal(np.zeros(6), v.covariance, 200_000)
    pos = (se3_exp(xi) @ v.as_matrix())[:, :3, 3]  # in numpy (helpers)
    mc = float(np.sqrt(np.trace(np.cov(pos.T)))) * 1e3
    assert rover_arm.position_sigma_mm(v) == pytest.approx(mc, rel=0.01)
    assert rover_arm.position_sigma_mm(v) == pytest.approx(3.39, abs=0.01)
    naive = float(np.sqrt(np.trace(v.covariance[:3, :3]))) * 1e3
    assert naive == pytest.approx(1.73, abs=0.01)  # what the rho block would have said
    out = run_example("rover_arm.py")
    close = out.split("close to the rock", 1)[1]
    row = next(line for line in close.splitlines() if "'proximity sensor'" in line)
    assert "3.40" in row and "1.73" not in out
