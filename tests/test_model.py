"""Model files (gsv.model, `gsv check`): the worked rover-arm model loads, builds the paper's
composite, round-trips, wires two deployments; bad models list every problem with
file:line:column; the command's exit codes and JSON."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import gsv
from gsv.cli import app
from gsv.deploy import MemoryNetwork
from gsv.model import ModelError, load_model, loads

ROOT = Path(__file__).resolve().parent.parent
ROVER = ROOT / "examples" / "models" / "rover_arm.toml"
sys.path.insert(0, str(ROOT / "examples"))
import rover_arm  # noqa: E402


def test_the_rover_arm_model_builds_the_papers_composite() -> None:
    m = load_model(ROVER)
    assert m.deployments == ["ground", "rover"]
    assert m.proxies_needed("rover") == {"PGSV1": "ground"}
    assert m.proxies_needed("ground") == {}
    built = m.build()
    frames = built.composites["frames"]
    assert sorted(frames.nodes) == sorted(["Sun", "Earth", "Mars", "landing site", "A", "B",
                                           "C", "D", "E", "antenna"])
    # the arm's constants equal examples/rover_arm.py's (rpy, axis-angle, sigmas in degrees)
    want = rover_arm.T_A_B @ rover_arm.T_B_C @ rover_arm.T_C_D
    got = built.gsvs["BGSV4"].relationship("A", "D")
    np.testing.assert_allclose(got.as_matrix(), want.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(got.covariance, want.covariance, atol=1e-15)
    # with the model's samples (and one more estimate), the composite answers D -> E through
    # both derivations
    t = 12.0
    for name, value in (("rover location", rover_arm.T_A_B), ("rock by vision", rover_arm.T_A_E),
                        ("proximity sensor", rover_arm.TRUE_T_D_E)):
        built.state_variables[name].update(t, value)
    ds = frames.derivations("D", "E", t=t, n=2)
    assert {d.path for d in ds} == {("D", "E"), ("D", "C", "B", "A", "E")}
    assert len(built.state_variables["proximity sensor"]) == 5  # 4 from the file, 1 here


def test_a_model_round_trips(tmp_path) -> None:
    m = load_model(ROVER)
    out = tmp_path / "again.toml"
    m.write(out)
    again = load_model(out)
    assert again.data == m.data
    a, b = m.build(), again.build()
    for g in a.gsvs:
        assert [(e.frm, e.to, e.name) for e in a.gsvs[g].edges] == [
            (e.frm, e.to, e.name) for e in b.gsvs[g].edges]
    np.testing.assert_array_equal(a.gsvs["BGSV4"].relationship("A", "D").as_matrix(),
                                  b.gsvs["BGSV4"].relationship("A", "D").as_matrix())


BAD = """\
gsv_model = 1
name = "broken"

[deployments.ground]
[deployments.rover]

[state_variables.arm]
type = "Transform"
deployment = "rover"
estimator = "arm"
interpolaton = "linear"

[state_variables.volts]
type = "Offset"
deployment = "moon"
estimator = "power"

[constants.tilted]
type = "Transform"
rotation = { quaternion = [0, 0, 1, 1] }

[gsvs.BGSV2]
type = "Transform"
deployment = "ground"
edges = [
    { from = "A", to = "B", state_variable = "arm" },
    { from = "B", to = "C", constant = "tiltd" },
    { from = "C", to = "C", constant = "tilted" },
]

[gsvs.POWER]
type = "Offset"
deployment = "rover"
edges = [{ from = "bus", to = "cell", state_variable = "volts" }]

[composites.frames]
deployment = "rover"
members = ["BGSV2", "POWER", "NOPE"]
"""


def test_a_bad_model_lists_every_problem_with_its_place() -> None:
    with pytest.raises(ModelError) as info:
        loads(BAD, "broken.toml")
    problems = {(p.line, p.message) for p in info.value.problems}
    text = str(info.value)
    expected = [
        (11, "unknown key 'interpolaton'; did you mean 'interpolation'?"),
        (15, "unknown deployment 'moon'; declare it under [deployments.moon]"),
        (20, "'quaternion' (x, y, z, w) must have norm 1; it has 1.41421356"),
        (26, "state variable 'arm' is estimated in deployment 'rover' but GSV 'BGSV2' of "
             "deployment 'ground' lists it as basis"),
        (27, "no constant 'tiltd'; did you mean 'tilted'?"),
        (28, "edge 'C' -> 'C': a node's relationship to itself is the identity"),
        (38, "no GSV, source or composite 'NOPE'"),
        (38, "a composite holds one relationship type; its members hold Transform (BGSV2), "
             "Offset (POWER)"),
    ]
    for line, message in expected:
        assert (line, message) in problems, (line, message, text)
    assert text.startswith(f"{len(info.value.problems)} problems in the model:")
    assert "broken.toml:11:1: unknown key 'interpolaton'" in text
    assert "broken.toml:26:5:" in text  # the edge's inline table


def test_syntax_errors_and_versions_are_placed() -> None:
    with pytest.raises(ModelError, match=r"m.toml:2:\d+: not valid TOML"):
        loads("gsv_model = 1\nname = \n", "m.toml")
    with pytest.raises(ModelError, match="'gsv_model = 1' .* is required; got 7"):
        loads("gsv_model = 7\n", "m.toml")
    with pytest.raises(ModelError, match="cannot read the model"):
        load_model("/nonexistent/model.toml")


def test_a_model_wires_two_deployments(tmp_path) -> None:
    m = load_model(ROVER)
    net = MemoryNetwork(0)
    kw = {"threaded": False, "heartbeat": None, "durability": "off"}
    ground = gsv.Deployment("ground", net.transport("ground"), store=tmp_path / "g.db", **kw)
    rover = gsv.Deployment("rover", net.transport("rover"), store=tmp_path / "r.db", **kw)
    g = m.build("ground", with_deployment=ground)
    r = m.build("rover", with_deployment=rover)
    assert isinstance(r.gsvs["PGSV1"], gsv.ProxyGSV)
    assert set(g.gsvs) == {"PGSV1"} and set(r.composites) == {"frames"}
    later = [11.0 + i for i in range(5)]  # after the model's own samples (t = 0 ... 10)
    for i, t in enumerate(later):
        for name in ("orbit.earth", "orbit.mars", "landing site"):
            ground.writer(name).update(t, gsv.Transform.from_components([1e11 + i, 0, 0]))
        rover.writer("rover location").update(t, rover_arm.T_A_B)
    for _ in range(3):
        ground.tick()
        net.drain()
        rover.pump()
    one = m.build()
    for name in ("orbit.earth", "orbit.mars", "landing site"):
        for i, t in enumerate(later):
            one.state_variables[name].update(t, gsv.Transform.from_components([1e11 + i, 0, 0]))
    for t in later:
        one.state_variables["rover location"].update(t, rover_arm.T_A_B)
    for t in (5.0, 13.5):
        want = one.composites["frames"].relationship("Earth", "A", t=t)
        got = r.composites["frames"].relationship("Earth", "A", t=t)
        np.testing.assert_array_equal(got.as_matrix(), want.as_matrix())
        np.testing.assert_array_equal(got.covariance, want.covariance)
    with pytest.raises(ModelError, match="needs a gsv.Deployment"):
        m.build("rover")
    ground.close()
    rover.close()


def test_gsv_check_reports_and_exit_codes(tmp_path) -> None:
    runner = CliRunner()
    ok = runner.invoke(app, ["check", str(ROVER)])
    assert ok.exit_code == 0, ok.output
    assert "PGSV1 (ground)" in ok.output and "1 loop(s)" in ok.output
    js = runner.invoke(app, ["check", str(ROVER), "--json"])
    report = json.loads(js.output)
    assert report["deployments"]["rover"]["proxies"] == {"PGSV1": "ground"}
    assert report["composites"]["frames"]["loops"] == 1
    assert report["composites"]["frames"]["links"]["E"] == ["BGSV2", "BGSV3"]
    bad = tmp_path / "bad.toml"
    bad.write_text(BAD)
    res = runner.invoke(app, ["check", str(bad)])
    assert res.exit_code == 1 and "bad.toml:11:1" in res.output
    res = runner.invoke(app, ["check", str(bad), "--json"])
    assert res.exit_code == 1 and len(json.loads(res.output)["problems"]) >= 8
    assert runner.invoke(app, ["check", str(tmp_path / "missing.toml")]).exit_code == 2
    assert runner.invoke(app, ["check"]).exit_code == 2


PLANETS = ROOT / "examples" / "models" / "planets.toml"


def test_a_model_reads_real_data_and_gsv_query_answers() -> None:
    """The planets model's source is JPL's DE421 (pkg://skyfield_data/...): Earth to a site on
    Mars at 2001-06-21 12:00 UTC, through the barycentres, equals jplephem's own positions."""
    jplephem = pytest.importorskip("jplephem.spk")
    m = load_model(PLANETS)
    built = m.build()
    et = float(gsv.time.from_iso("2001-06-21T12:00:00"))
    got = built.composites["solar"].relationship("EARTH", "landing site", t=et)
    from gsv.model._model import resolve

    kernel = jplephem.SPK.open(str(resolve("pkg://skyfield_data/data/de421.bsp", str(PLANETS))))
    try:
        jd = 2451545.0 + et / 86400.0
        km = (kernel[0, 4].compute(jd) + kernel[4, 499].compute(jd)
              - kernel[0, 3].compute(jd) - kernel[3, 399].compute(jd))
    finally:
        kernel.close()
    np.testing.assert_allclose(got.translation, km * 1e3 + [3389.5e3, 0, 0], atol=0.1)
    runner = CliRunner()
    res = runner.invoke(app, ["query", str(PLANETS), "EARTH", "landing site", "--at",
                              "2001-06-21T12:00:00", "--json", "--explain"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    d = out["derivations"][0]
    np.testing.assert_allclose(d["translation_m"], got.translation, rtol=1e-12)
    assert d["path"][0] == "EARTH" and d["path"][-1] == "landing site"
    assert d["position_sigma_m"] == pytest.approx(50.0 * np.sqrt(3))
    assert len(d["hops"]) == 5
    res = runner.invoke(app, ["query", str(PLANETS), "EARTH", "nowhere", "--at", "0"])
    assert res.exit_code == 1 and "UnknownNodeError" in res.output
    res = runner.invoke(app, ["query", str(PLANETS), "EARTH", "MARS", "--at", "soon"])
    assert res.exit_code == 2
    res = runner.invoke(app, ["query", str(PLANETS), "EARTH", "MARS", "--graph", "x"])
    assert res.exit_code == 2 and "no graph 'x'" in res.output


def test_sources_are_checked() -> None:
    text = """gsv_model = 1
[deployments.d]
[sources.k]
reader = "spq"
path = "missing.bsp"
[composites.c]
deployment = "d"
members = ["k"]
"""
    with pytest.raises(ModelError) as info:
        loads(text, str(ROOT / "m.toml"))
    msgs = [p.message for p in info.value.problems]
    assert any("needs 'reader', one of spk, oem, aem, urdf, fk, ck, rosbag; got 'spq'" in x
               for x in msgs)
    assert any("no file 'missing.bsp'" in x for x in msgs)


def test_gsv_draw_writes_dot_svg_and_png(tmp_path) -> None:
    runner = CliRunner()
    svg = tmp_path / "frames.svg"
    res = runner.invoke(app, ["draw", str(ROVER), "-o", str(svg), "--engine", "matplotlib"])
    assert res.exit_code == 0, res.output
    text = svg.read_text()
    for label in ("landing site", "antenna", "PGSV1", "BGSV4", "shoulder [BGSV4]",
                  "proximity sensor [BGSV3]"):
        assert label in text, label
    png = tmp_path / "planets.png"
    res = runner.invoke(app, ["draw", str(PLANETS), "-o", str(png), "--engine", "matplotlib",
                              "--query", "EARTH", "landing site", "--at", "2001-06-21T12:00:00"])
    assert res.exit_code == 0, res.output
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width > 400 and height > 400
    dot = tmp_path / "frames.dot"
    res = runner.invoke(app, ["draw", str(PLANETS), "-o", str(dot), "--query", "EARTH",
                              "landing site", "--at", "2001-06-21T12:00:00"])
    assert res.exit_code == 0, res.output
    d = dot.read_text()
    assert '"MARS" -> "landing site" [label="site on Mars [SITE]", color=red' in d
    assert d.count("color=red") == 5  # the five hops of the chosen derivation
    assert runner.invoke(app, ["draw", str(ROVER), "-o", str(tmp_path / "x.gif")]).exit_code == 2


def test_dot_quotes_every_name() -> None:
    from gsv.draw import picture, to_dot

    g = gsv.BasisGSV('weird "name"', gsv.Offset)
    g.add_edge('a"b', "c\\d", gsv.Offset(1.0))
    d = to_dot(picture([g], title='t"'))
    assert 'digraph "t\\"" {' in d and '"a\\"b" -> "c\\\\d"' in d


def test_gsv_show_prints_the_model() -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["show", str(ROVER)])
    assert res.exit_code == 0, res.output
    for text in ("orbit determination", "state variable rock by vision", "constant shoulder",
                 "composite frames in rover: PGSV1, BGSV2, BGSV3, BGSV4"):
        assert text in res.output, text
    data = json.loads(runner.invoke(app, ["show", str(ROVER), "--json"]).output)
    assert data == load_model(ROVER).data


def test_gsv_plot_shows_the_arm_switching_to_the_proximity_sensor(tmp_path) -> None:
    """The rover model's proximity sensor sharpens from 50 mm to 0.5 mm over ten seconds:
    arbitration leaves the arm chain for the sensor once, as the library's per-time choice."""
    out = tmp_path / "switch.png"
    res = CliRunner().invoke(app, ["plot", str(ROVER), "D", "E", "--start", "0", "--stop",
                                   "10", "--step", "0.1", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "101 times, 2 derivations, 1 switch(es)" in res.output
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    frames = load_model(ROVER).build().composites["frames"]
    tt = np.arange(0.0, 10.05, 0.1)
    per_time = frames.relationship("D", "E", t=tt, per_time=True)
    sensor = frames.derivations("D", "E", t=5.0, n=2)
    direct = next(d for d in sensor if d.path == ("D", "E")).evaluate(tt)
    uses_sensor = np.all(np.isclose(per_time.translation, direct.translation), axis=-1)
    assert not uses_sensor[0] and uses_sensor[-1]
    assert np.count_nonzero(np.diff(uses_sensor.astype(int))) == 1
    svg = tmp_path / "switch.svg"
    res = CliRunner().invoke(app, ["plot", str(ROVER), "D", "E", "--start", "0", "--stop",
                                   "10", "--step", "1", "-o", str(svg)])
    assert res.exit_code == 0 and "derivation chosen" in svg.read_text()
    bad = CliRunner().invoke(app, ["plot", str(ROVER), "D", "E", "--start", "5", "--stop",
                                   "1", "--step", "1", "-o", str(svg)])
    assert bad.exit_code == 2


def test_budget_fuse_and_consistency_on_a_model(tmp_path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["budget", str(ROVER), "D", "E", "--at", "2", "--json"])
    assert res.exit_code == 0, res.output
    b = json.loads(res.output)
    assert b["path"] == ["D", "C", "B", "A", "E"]  # the arm chain wins at t = 2 s
    assert sum(t["fraction"] for t in b["terms"]) == pytest.approx(1.0)
    assert b["terms"][0]["label"].startswith("A→E")  # vision dominates
    text = runner.invoke(app, ["budget", str(ROVER), "D", "E", "--at", "9"]).output
    assert text.startswith("uncertainty budget of D → E")  # the sensor, once close
    res = runner.invoke(app, ["fuse", str(ROVER), "D", "E", "--at", "5", "--json"])
    assert res.exit_code == 0, res.output
    assert len(json.loads(res.output)["derivations"]) == 2
    res = runner.invoke(app, ["consistency", str(ROVER), "--at", "5", "--json"])
    assert res.exit_code == 0 and json.loads(res.output)["cycles"][0]["p_value"] > 0.01
    off = tmp_path / "off.toml"  # the proximity sensor 30 cm off: the loop disagrees
    off.write_text(ROVER.read_text().replace("[0.456485, 0.251314", "[0.756485, 0.251314"))
    res = runner.invoke(app, ["consistency", str(off), "--at", "9"])
    assert res.exit_code == 1 and "1 inconsistent" in res.output
    res = runner.invoke(app, ["budget", str(ROVER), "D", "nowhere", "--at", "2"])
    assert res.exit_code == 1 and "UnknownNodeError" in res.output


def test_gsv_run_starts_a_models_deployments_over_zenoh(tmp_path) -> None:
    """Two `gsv run` processes, ground and rover, on 127.0.0.1: the rover mirrors PGSV1 with the
    ground's samples."""
    import socket
    import subprocess

    pytest.importorskip("zenoh")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    text = ROVER.read_text().replace(
        '[deployments.ground]\n',
        f'[deployments.ground]\nlisten = ["tcp/127.0.0.1:{port}"]\nstore = "g.db"\n').replace(
        '[deployments.rover]\n',
        f'[deployments.rover]\nconnect = ["tcp/127.0.0.1:{port}"]\nstore = "r.db"\n')
    model = tmp_path / "rover_arm.toml"
    model.write_text(text)
    cmd = [sys.executable, "-m", "gsv.cli", "run", str(model), "--seconds"]
    ground = subprocess.Popen([*cmd, "4", "-d", "ground"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        rover = subprocess.run([*cmd, "3", "-d", "rover"], capture_output=True, text=True,
                               timeout=60)
    finally:
        ground.wait(timeout=60)
        assert ground.stdout is not None
        ground_out = ground.stdout.read()
        ground.stdout.close()
    assert rover.returncode == 0, rover.stdout + rover.stderr
    assert "estimates orbit.earth, orbit.mars, landing site" in ground_out, ground_out
    assert "estimates rover location, rock by vision, proximity sensor" in rover.stdout
    assert "proxies landing site 2, orbit.earth 2, orbit.mars 2" in rover.stdout, rover.stdout
    assert (tmp_path / "r.db").exists() and (tmp_path / "g.db").exists()
    again = subprocess.run([*cmd, "0.5", "-d", "ground"], capture_output=True, text=True,
                           timeout=60)  # a restart: history from its store, not the samples
    assert again.returncode == 0, again.stdout + again.stderr
    bad = CliRunner().invoke(app, ["run", str(model), "-d", "moon", "--seconds", "0"])
    assert bad.exit_code == 2


EDL = ROOT / "examples" / "models" / "mars_edl.toml"


def test_the_mars_edl_model_gives_thruster_torques_about_the_moving_com() -> None:
    """The EDL model's derived COM offset (a function of the propellant mass state) and the
    thrusters' calibration frames: each roll thruster's torque about the centre of mass, from
    the model, equals a computation by hand (no gsv) at three times of the descent."""
    frames = load_model(EDL).build().composites["frames"]
    dry, dry_com, tank, thrust = 600.0, np.array([0.02, -0.01, 0.45]), np.array([0, 0, 0.3]), 22.0
    for t, m in ((0.0, 250.0), (30.0, 215.0), (120.0, 95.0)):  # propellant linear in time
        com = (dry * dry_com + m * tank) / (dry + m)
        for i in range(4):
            az = np.radians(45.0 + 90.0 * i)
            pos = np.array([1.1 * np.cos(az), 1.1 * np.sin(az), 0.6])
            sense = 1.0 if i % 2 == 0 else -1.0
            tangent = sense * np.array([-np.sin(az), np.cos(az), 0.0])
            by_hand = np.cross(pos - com, tangent) * thrust
            arm = frames.express(gsv.Point(f"RT{i + 1}", [0.0, 0.0, 0.0]), "COM", t=t)
            force = frames.express(gsv.Vector(f"RT{i + 1}", [0.0, 0.0, 1.0]), "COM", t=t)
            np.testing.assert_allclose(np.cross(arm.coords, force.components) * thrust, by_hand,
                                       atol=1e-9)
    # the model's answer equals examples/lander_torque.py's Python build
    import lander_torque

    levels = np.array([1.0, 0.0, 1.0, 0.0])
    py = lander_torque.torques(lander_torque.build(), 60.0, levels)
    model_lander = lander_torque.Lander(frames, None, ["RT1", "RT2", "RT3", "RT4"])
    np.testing.assert_allclose(lander_torque.torques(model_lander, 60.0, levels), py,
                               atol=1e-9)
    # the descent engine (0.2 m below SC, thrusting along SC's +z) about the moving COM
    for t, m in ((0.0, 250.0), (90.0, 137.5)):
        com = (dry * dry_com + m * tank) / (dry + m)
        by_hand = np.cross(np.array([0.0, 0.0, -0.2]) - com, [0.0, 0.0, 3000.0])
        arm = frames.express(gsv.Point("DE", [0.0, 0.0, 0.0]), "COM", t=t)
        force = frames.express(gsv.Vector("DE", [0.0, 0.0, 3000.0]), "COM", t=t)
        np.testing.assert_allclose(np.cross(arm.coords, force.components), by_hand, atol=1e-9)
    res = CliRunner().invoke(app, ["check", str(EDL), "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    est = report["deployments"]["lander"]["estimates"]
    assert est["COM offset"] == "derived from dry mass, propellant mass"
    assert est["spacecraft attitude and position"] == "6-DOF estimator"
    assert report["deployments"]["lander"]["proxies"] == {"Mars frames": "ground"}
    assert len(report["composites"]["frames"]["members"]) == 5  # figure 7's five basis GSVs


def test_the_mars_edl_model_gives_the_pose_the_controllers_control(tmp_path) -> None:
    """The basebody relative to the re-target frame (what the position and attitude
    controllers control), derived through the rotating Mars frames (retarget -> MSF -> MCMF
    -> MCI -> SC), equals the descent profile the samples were made from, by hand: the
    spacecraft at (400, -150, 2000) m ... (0, 0, 20) m above the site in MSF, tilted by the
    given roll, pitch and yaw, and the re-target offset of hazard avoidance (40 m at 50 s)."""
    from scipy.spatial.transform import Rotation

    frames = load_model(EDL).build().composites["frames"]
    profile = {0.0: ([400.0, -150.0, 2000.0], [2.0, -3.0, 10.0], [0.0, 0.0, 0.0]),
               60.0: ([120.0, -40.0, 600.0], [1.0, -1.0, 5.0], [35.0, -20.0, 0.0]),
               120.0: ([0.0, 0.0, 20.0], [0.0, 0.0, 0.0], [35.0, -20.0, 0.0])}
    for t, (p_msf, rpy, offset) in profile.items():
        got = frames.relationship("retarget", "SC", t=t)
        np.testing.assert_allclose(got.translation, np.subtract(p_msf, offset), atol=1e-6)
        want = Rotation.from_euler("xyz", rpy, degrees=True)
        assert (got.rotation.inv() * want).magnitude() < 1e-9
    d = frames.derivations("retarget", "SC", t=60.0)[0]
    assert list(d.path) == ["retarget", "MSF", "MCMF", "MCI", "SC"]
    # the landing site's 10 m (the navigators') dominates the controlled pose's uncertainty
    sigma = np.sqrt(np.trace(frames.relationship("retarget", "SC", t=60.0)
                             .position_covariance()))
    assert 10.0 * np.sqrt(3) < sigma < 11.0 * np.sqrt(3)
    svg = tmp_path / "edl.svg"
    res = CliRunner().invoke(app, ["draw", str(EDL), "-o", str(svg), "--engine", "matplotlib",
                                   "--query", "retarget", "SC", "--at", "60"])
    assert res.exit_code == 0, res.output
    text = svg.read_text()
    for label in ("MCI", "MCMF", "retarget", "descent engine", "ideal sensor", "Mars frames"):
        assert label in text, label


def test_derived_state_variables_are_checked() -> None:
    text = """gsv_model = 1
[deployments.d]
[state_variables.a]
type = "Offset"
deployment = "d"
role = "derived"
function = "nowhere_module:f"
inputs = ["b", "zzz"]
window = 3.0
[state_variables.b]
type = "Offset"
deployment = "d"
role = "derived"
function = "math:sqrt"
inputs = ["a"]
"""
    with pytest.raises(ModelError) as info:
        loads(text, str(ROOT / "m.toml"))
    msgs = "\\n".join(p.message for p in info.value.problems)
    assert "no state variable 'zzz'" in msgs
    assert "cannot import 'nowhere_module:f'" in msgs
    assert "a derived state variable has no 'window'" in msgs
    assert "is derived from itself" in msgs


LINKS = ROOT / "examples" / "models" / "link_budget.toml"


def test_the_link_budget_model_voltages_db_gains_and_rates() -> None:
    runner = CliRunner()

    def ask(frm, to, graph, n=1):
        res = runner.invoke(app, ["query", str(LINKS), frm, to, "--graph", graph, "--n",
                                  str(n), "--json"])
        assert res.exit_code == 0, res.output
        return json.loads(res.output)["derivations"]

    v = ask("ground", "cell", "power")[0]  # voltages add, variances add
    assert v["value"] == pytest.approx(27.5) and v["sigma"] == pytest.approx(np.hypot(0.1, 0.02))
    g = ask("transmitter", "radiated", "rf")[0]  # dB add, σ in dB root-sum-square
    assert g["db"] == pytest.approx(48.5)
    assert g["sigma_db"] == pytest.approx(np.sqrt(0.5**2 + 0.2**2 + 0.3**2))
    back = ask("radiated", "transmitter", "rf")[0]
    assert back["db"] == pytest.approx(-48.5)
    links = ask("rover", "DSN", "comms", n=2)  # arbitration by rate: the relay wins
    assert links[0]["path"] == ["rover", "orbiter", "DSN"] and links[0]["value"] == 2.0e6
    assert links[1]["path"] == ["rover", "DSN"] and links[1]["value"] == 3.2e4
    with pytest.raises(ModelError, match="'db' is for Gain values"):
        loads('gsv_model = 1\n[constants.x]\ntype = "Offset"\ndb = 3.0\n')


def test_every_command_that_prints_a_table_takes_json() -> None:
    runner = CliRunner()
    types = json.loads(runner.invoke(app, ["types", "--json"]).output)
    assert [r["type"] for r in types[0]["rows"]] == ["Transform", "Offset", "Gain", "Link",
                                                     "Traversability"]
    from gsv.model._model import resolve

    de421 = resolve("pkg://skyfield_data/data/de421.bsp", str(PLANETS))
    brief = json.loads(runner.invoke(app, ["brief", str(de421), "--json"]).output)
    assert brief[0]["title"] == "de421.bsp: SPK"
    assert any(r["body"] == "MARS (499)" for r in brief[0]["rows"])


def test_named_policies_arbitrate_queries() -> None:
    runner = CliRunner()

    def best(*extra):
        res = runner.invoke(app, ["query", str(LINKS), "rover", "DSN", "--graph", "comms",
                                  "--json", *extra])
        assert res.exit_code == 0, res.output
        return json.loads(res.output)["derivations"][0]["path"]

    assert best() == ["rover", "orbiter", "DSN"]  # by rate
    assert best("--policy", "direct") == ["rover", "DSN"]  # the orbiter avoided
    assert best("--policy", "fewest hops") == ["rover", "DSN"]
    res = runner.invoke(app, ["query", str(LINKS), "rover", "DSN", "--graph", "comms",
                              "--policy", "nope"])
    assert res.exit_code == 2
    out = " ".join(res.output.split())  # (rich wraps the usage box)
    assert "--policy" in out and "no policy 'nope'" in out and "'direct'" in out
    assert ":1:1:" not in out  # an option's value, not a place in the file
    m = load_model(LINKS)
    assert m.policy("direct") == {"avoid": ("orbiter",)}
    with pytest.raises(ModelError, match="'utility' is one of most certain, highest rate"):
        loads('gsv_model = 1\n[policies.p]\nutility = "cheapest"\n')


def test_pose_sigmas_are_the_frames_position_and_attitude_errors() -> None:
    """``sigma = { position, attitude }`` states the errors of B's position and attitude in A
    (gsv.Transform's position_std / attitude_std), whatever the lever arm; ``translation`` and
    ``rotation`` a diagonal over (rho, phi). Mixing them, or a bad σ, is refused."""
    text = """gsv_model = 1
[constants.far]
type = "Transform"
translation = [3389.5, 0.0, 0.0]
unit = "km"
rotation = { rpy = [0, 0, 30], unit = "deg" }
sigma = { position = [5.0, 5.0, 8.0], attitude = 0.05, rotation_unit = "deg" }
[constants.diagonal]
type = "Transform"
translation = [3389.5, 0.0, 0.0]
unit = "km"
sigma = { translation = 5.0, rotation = 0.05, rotation_unit = "deg" }
"""
    m = loads(text, str(ROOT / "m.toml"))
    far = m.constants["far"]
    np.testing.assert_allclose(far.position_std(), [5.0, 5.0, 8.0], rtol=1e-9)
    np.testing.assert_allclose(np.degrees(far.attitude_std()), [0.05] * 3, rtol=1e-9)
    diag = m.constants["diagonal"]  # rho: the attitude error swings the far origin by ~3 km
    assert diag.position_std()[1] > 2900.0
    bad = text.replace('attitude = 0.05, rotation_unit', 'attitude = 0.05, rotation = 1.0, '
                       'rotation_unit').replace('translation = 5.0,', 'translation = [1, 2],')
    with pytest.raises(ModelError) as info:
        loads(bad, str(ROOT / "m.toml"))
    msgs = [(p.line, p.message) for p in info.value.problems]
    assert any(line == 7 and "'position' and 'attitude'" in x and "not both" in x
               for line, x in msgs), msgs
    assert any(line == 12 and "'translation' is a number >= 0; got [1, 2]" in x
               for line, x in msgs), msgs


HERMITE = """gsv_model = 1
[deployments.ground]
[state_variables.orbit]
type = "Transform"
deployment = "ground"
estimator = "od"
interpolation = "hermite"
samples = [
  { t = 0.0, translation = [7000, 0, 0], unit = "km", sigma = { position = 10.0 }RATE0 },
  { t = 60.0, translation = [6990, 450, 0], unit = "km", covariance = COVRATE1 },
]
[gsvs.nav]
type = "Transform"
deployment = "ground"
edges = [{ from = "EARTH", to = "SAT", state_variable = "orbit" }]
"""


def test_hermite_samples_state_their_rates_or_the_check_says_so() -> None:
    """A model that interpolates with cubic Hermite needs each sample's rate: without one,
    the check names the sample (no build-time traceback); with ``velocity`` (the sample's
    unit per second) and ``angular_velocity`` (rad/s) it builds, and the midpoint is the cubic
    Hermite value by hand."""
    cov = "[" + ", ".join("[" + ", ".join("1.0" if i == j else "0.0" for j in range(6)) + "]"
                          for i in range(6)) + "]"
    with pytest.raises(ModelError) as info:
        loads(HERMITE.replace("RATE0", "").replace("COVRATE1", cov))
    (problem,) = info.value.problems
    assert "cubic Hermite, which needs each sample's rate: give 'velocity'" in problem.message
    text = HERMITE.replace("RATE0", ", velocity = [0, 7.5, 0]").replace(
        "COVRATE1", cov + ", velocity = [-0.3, 7.5, 0], angular_velocity = [0, 0, 0.001]")
    nav = loads(text).build().gsvs["nav"]
    mid = nav.relationship("EARTH", "SAT", t=30.0).translation
    # cubic Hermite at s = 1/2: (p0 + p1) / 2 + dt (v0 - v1) / 8
    p0, p1 = np.array([7000e3, 0, 0]), np.array([6990e3, 450e3, 0])
    v0, v1 = np.array([0, 7.5e3, 0]), np.array([-0.3e3, 7.5e3, 0])
    np.testing.assert_allclose(mid, (p0 + p1) / 2 + 60.0 * (v0 - v1) / 8, rtol=0, atol=1e-6)
    with pytest.raises(ModelError, match="'velocity' must be 3 finite numbers"):
        loads(HERMITE.replace("RATE0", ', velocity = [0, "7.5", 0]').replace("COVRATE1", cov))


def test_numbers_in_a_model_are_toml_numbers() -> None:
    """Strings and booleans are no numbers, even where numpy would read them ("0.5" as 0.5,
    true as 1)."""
    for bad in ('["0.5", 0, 150]', "[true, 0, 150]"):
        with pytest.raises(ModelError, match="'translation' must be 3 finite numbers"):
            loads(f'gsv_model = 1\n[constants.cam]\ntype = "Transform"\ntranslation = {bad}\n')
    with pytest.raises(ModelError, match="'quaternion' must be 4 finite numbers"):
        loads('gsv_model = 1\n[constants.cam]\ntype = "Transform"\n'
              'rotation = { quaternion = [0, 0, 0, "1"] }\n')


def test_cli_shows_bracketed_names_and_writes_strict_json(tmp_path) -> None:
    """Rich reads "[...]" as markup: GSV labels in hops ("[rf]"), names such as "q[x]" and
    gsv's own messages ("[deployments.b]") lost their brackets. And --json writes RFC 8259
    JSON: an unknown value or a -inf utility is null, not NaN or -Infinity."""
    runner = CliRunner()
    out = runner.invoke(app, ["query", str(LINKS), "transmitter", "radiated", "--graph", "rf",
                              "--explain"])
    assert out.exit_code == 0, out.output
    assert "transmitter→amplifier 'amplifier' [rf]" in out.output
    model = tmp_path / "m.toml"
    model.write_text('gsv_model = 1\n[deployments.a]\n[constants.k]\ntype = "Offset"\n'
                     'value = 1.0\n[gsvs."bus[red]"]\ntype = "Offset"\ndeployment = "b"\n'
                     'edges = [{ from = "p", to = "q[x]", constant = "k" }]\n')
    out = runner.invoke(app, ["check", str(model)])
    assert out.exit_code == 1 and "[deployments.b]" in out.output  # (the line may wrap)
    model.write_text(model.read_text().replace('deployment = "b"', 'deployment = "a"'))
    out = runner.invoke(app, ["show", str(model)])
    assert out.exit_code == 0 and "q[x]" in out.output and "bus[red]" in out.output
    lb = tmp_path / "lb.toml"
    lb.write_text('gsv_model = 1\n[deployments.a]\n[constants.up]\ntype = "Link"\n'
                  'value = 1000.0\n[gsvs.comms]\ntype = "Link"\ndeployment = "a"\n'
                  'edges = [{ from = "rover", to = "DSN", constant = "up" }]\n')
    out = runner.invoke(app, ["query", str(lb), "DSN", "rover", "--graph", "comms", "--json"])
    assert out.exit_code == 0, out.output
    assert "NaN" not in out.output and "Infinity" not in out.output
    json.loads(out.output)  # strict


def test_check_finds_what_would_fail_later(tmp_path) -> None:
    """Two edges of one name in a GSV, a GSV and a composite of one name, a joint covariance
    that is not PSD (found by building), a file that is not UTF-8: all problems of check,
    instead of "no problems" and a failure at query time (or a traceback)."""
    runner = CliRunner()
    base = ('gsv_model = 1\n[deployments.a]\n[constants.k1]\ntype = "Offset"\nvalue = 1\n'
            'sigma = 0.1\n[constants.k2]\ntype = "Offset"\nvalue = 2\nsigma = 0.1\n'
            '[gsvs.G]\ntype = "Offset"\ndeployment = "a"\n'
            'edges = [{ from = "p", to = "q", constant = "k1", name = "e1" }, '
            '{ from = "q", to = "r", constant = "k2", name = "E2" }]\n')
    f = tmp_path / "m.toml"
    f.write_text(base.replace('"E2"', '"e1"'))
    out = runner.invoke(app, ["check", str(f)])
    assert out.exit_code == 1 and "edge name 'e1' is used twice in GSV 'G'" in out.output
    f.write_text(base + '[composites.G]\ndeployment = "a"\nmembers = ["G"]\n')
    out = runner.invoke(app, ["check", str(f)])
    assert out.exit_code == 1 and "'G' names a GSV already" in out.output
    f.write_text(base.replace('"E2"', '"e2"')
                 + 'dependencies = [{ edges = ["e1", "e2"], cross_covariance = [[0.5]] }]\n')
    out = runner.invoke(app, ["check", str(f)])
    assert out.exit_code == 1 and "not positive semi-definite" in out.output
    f.write_bytes(b'gsv_model = 1\nname = "caf\xe9"\n')
    out = runner.invoke(app, ["check", str(f)])
    assert out.exit_code == 1 and "m.toml:2:1: not UTF-8" in out.output


def test_small_cli_and_model_messages() -> None:
    """A Gain given as a ratio with its error in dB; a reflection named as one; "fewest hops"
    counts hops; a query without --at says --at; gsv run refuses --seconds -1 and nan."""
    g = loads('gsv_model = 1\n[constants.w]\ntype = "Gain"\nvalue = 0.5\nsigma_db = 0.1\n')
    assert g.constants["w"].params.ravel()[0] == pytest.approx(np.log(0.5))
    with pytest.raises(ModelError, match="its determinant is -1: a reflection"):
        loads('gsv_model = 1\n[constants.m]\ntype = "Transform"\nrotation = { matrix = '
              '[[1, 0, 0], [0, 1, 0], [0, 0, -1]] }\n')
    runner = CliRunner()
    res = runner.invoke(app, ["query", str(LINKS), "rover", "DSN", "--graph", "comms",
                              "--policy", "fewest hops", "--n", "2", "--json"])
    assert res.exit_code == 0, res.output
    assert [d["utility"] for d in json.loads(res.output)["derivations"]] == [-1.0, -2.0]
    res = runner.invoke(app, ["query", str(ROVER), "D", "E"])
    assert res.exit_code == 1 and "--at" in res.output
    for bad in ("-1", "nan"):
        res = runner.invoke(app, ["run", str(ROVER), "-d", "ground", "--seconds", bad])
        assert res.exit_code == 2 and "--seconds is a finite number" in res.output
    # fuse says the fused value, and its JSON the agreement test
    res = runner.invoke(app, ["fuse", str(ROVER), "D", "E", "--at", "5"])
    assert res.exit_code == 0 and ": Transform(translation=" in res.output
    res = runner.invoke(app, ["fuse", str(ROVER), "D", "E", "--at", "5", "--json"])
    got = json.loads(res.output)
    assert got["value"].startswith("Transform(") and got["dof"] == 6
    assert 0.0 <= got["p_value"] <= 1.0 and got["chi2"] >= 0.0


def test_plot_past_the_data_counts_switches_and_says_what_it_could_not_answer(tmp_path):
    """The rover arm's sensor covers 0-10 s: plotted to 20 s, the choice switches once (a time
    without data is no switch), and the output says how many times had no answer."""
    out = CliRunner().invoke(app, ["plot", str(ROVER), "D", "E", "--start", "0", "--stop",
                                   "20", "--step", "1", "-o", str(tmp_path / "s.png")])
    assert out.exit_code == 0, out.output
    assert "1 switch(es)" in out.output
    assert "no derivation has data at 10 of the 21 times" in out.output


def test_an_interpolation_state_variables_do_not_have_is_a_problem_at_its_line() -> None:
    """'nearest' was listed and passed the check, then the build failed without a file
    position; the check now names the line and the three interpolations there are."""
    text = HERMITE.replace('interpolation = "hermite"', 'interpolation = "nearest"').replace(
        "RATE0", "").replace("COVRATE1", "[[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0], "
                             "[0, 0, 1.0, 0, 0, 0], [0, 0, 0, 1.0, 0, 0], [0, 0, 0, 0, 1.0, 0], "
                             "[0, 0, 0, 0, 0, 1.0]]")
    with pytest.raises(ModelError) as info:
        loads(text)
    (problem,) = info.value.problems
    assert problem.line == 7 and "'interpolation' is one of linear, hold, hermite" in \
        problem.message, problem


NO_COMPOSITE = """gsv_model = 1
[deployments.ground]
[constants.xy]
type = "Transform"
translation = [1, 0, 0]
[constants.yz]
type = "Transform"
translation = [0, 1, 0]
[gsvs.A]
type = "Transform"
deployment = "ground"
edges = [{ from = "x", to = "y", constant = "xy" }]
[gsvs.B]
type = "Transform"
deployment = "ground"
edges = [{ from = "y", to = "z", constant = "yz" }]
"""


def test_gsv_draw_draws_a_model_without_composites_and_names_what_graph_may_be(tmp_path):
    """A model of GSVs and no composite is drawn whole (it was refused: "name the graph with
    --graph; the model has none"), one of its GSVs with --graph, a query's derivation through
    them highlighted; a wrong --graph lists the composites and the GSVs."""
    path = tmp_path / "m.toml"
    path.write_text(NO_COMPOSITE)
    runner = CliRunner()
    res = runner.invoke(app, ["draw", str(path), "-o", str(tmp_path / "all.dot"),
                              "--query", "x", "z"])
    assert res.exit_code == 0, res.output
    dot = (tmp_path / "all.dot").read_text()
    assert '"cluster_A"' in dot and '"cluster_B"' in dot and '"z"' in dot
    res = runner.invoke(app, ["draw", str(path), "-o", str(tmp_path / "b.dot"), "--graph", "B"])
    assert res.exit_code == 0, res.output
    assert '"cluster_A"' not in (tmp_path / "b.dot").read_text()
    res = runner.invoke(app, ["draw", str(path), "-o", str(tmp_path / "t.dot"), "--graph", "T"])
    assert res.exit_code == 2
    assert "no graph 'T'; composites: none; GSVs: A, B" in " ".join(res.output.split())


def test_gsv_run_says_when_a_deployment_has_no_endpoints(tmp_path) -> None:
    """A deployment the model gives neither listen nor connect reaches nobody (multicast
    scouting is off): `gsv run` says so and how to fix it (it ran silently)."""
    pytest.importorskip("zenoh")
    res = CliRunner().invoke(app, ["run", str(ROVER), "--deployment", "ground", "--seconds",
                                   "0", "--store", str(tmp_path / "g.db")])
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())
    assert "neither 'listen' nor 'connect' endpoints, so it reaches none of rover" in out
    assert 'listen = ["tcp/127.0.0.1:7447"]' in out


def test_an_unknown_table_is_located_at_its_header() -> None:
    """[timelines.spin] (no such table) was reported at 1:1: now at its header's line."""
    with pytest.raises(ModelError) as info:
        loads('gsv_model = 1\n[deployments.ground]\n\n[timelines.spin]\ntype = "x"\n')
    (problem,) = info.value.problems
    assert problem.line == 4 and "unknown key 'timelines'" in problem.message


_GAINS = """gsv_model = 1

[deployments.ground]

[constants.amp]
type = "Gain"
value = 1000.0

[constants.cable]
type = "Gain"
value = 0.5
sigma_db = 0.3
{extra}
[gsvs.rf]
type = "Gain"
deployment = "ground"
edges = [
  {{ from = "tx", to = "ant", constant = {amp} }},
  {{ from = "ant", to = "rx", constant = "cable" }},
]
"""


def test_a_gain_as_a_ratio_and_its_mistakes_have_their_place() -> None:
    """A Gain constant given as a ratio (value = 1000, the documented scalar form) was refused
    with the Python keywords' message ("give log_variance= or db_std=, not variance=") though
    no variance was given; an inline table where a constant's name belongs crashed `gsv check`
    with a TypeError. Now 1000 x 0.5 is 26.99 dB, and each mistake is a problem at its line."""
    m = loads(_GAINS.format(extra="", amp='"amp"'), "g.toml")
    g = m.build().gsvs["rf"].relationship("tx", "rx")
    assert float(g.db) == pytest.approx(10 * np.log10(500.0), rel=1e-12)
    assert float(g.db_std) == pytest.approx(0.3, rel=1e-12)
    text = _GAINS.format(extra='\n[constants.bad]\ntype = "Gain"\nvalue = 2.0\nsigma = 1.0\n',
                         amp='"amp"')
    with pytest.raises(ModelError) as info:
        loads(text, "g.toml")
    sigma_line = text.splitlines().index("sigma = 1.0") + 1
    assert [(p.line, p.message) for p in info.value.problems] == [
        (sigma_line, "a Gain's uncertainty is log-normal: give 'sigma_db' (its standard "
                     "deviation in dB), not 'sigma'")]
    with pytest.raises(ModelError) as info:
        loads(_GAINS.format(extra="", amp="{ value = 3.0 }"), "g.toml")
    assert any("'constant' names a [constants] table (a string" in p.message
               for p in info.value.problems)


def test_angles_in_arcsec_arcmin_mrad_and_urad() -> None:
    """A star tracker's arcseconds, a pointing budget's microradians: the model's angle units
    were rad and deg only."""
    text = '''gsv_model = 1
name = "units"
[deployments.d]
[constants.tracker]
type = "Transform"
rotation = { rpy = [0, 0, 90], unit = "arcmin" }
sigma = { position = 0.001, attitude = 5.0, rotation_unit = "arcsec" }
[constants.mount]
type = "Transform"
rotation = { axis_angle = [0, 0, 1, 1000], unit = "mrad" }
sigma = { position = 0.001, attitude = 50.0, rotation_unit = "urad" }
[gsvs.g]
type = "Transform"
deployment = "d"
estimator = "e"
edges = [{ from = "body", to = "st", constant = "tracker" },
         { from = "body", to = "cam", constant = "mount" }]
'''
    built = loads(text, "units.toml").build()
    g = built.gsvs["g"]
    st = g.relationship("body", "st")
    assert st.rotation.magnitude() == pytest.approx(np.radians(1.5))
    assert st.attitude_std() == pytest.approx(np.radians(5.0 / 3600.0) * np.ones(3))
    cam = g.relationship("body", "cam")
    assert cam.rotation.magnitude() == pytest.approx(1.0)
    assert cam.attitude_std() == pytest.approx(50e-6 * np.ones(3))
    with pytest.raises(ModelError, match="'rotation_unit' one of rad, deg, arcmin, arcsec, "
                       "mrad, urad"):
        loads(text.replace('rotation_unit = "arcsec"', 'rotation_unit = "as"'), "u.toml")
    with pytest.raises(ModelError, match="'unit' is one of rad, deg, arcmin"):
        loads(text.replace('unit = "arcmin"', 'unit = "grad"'), "u.toml")
