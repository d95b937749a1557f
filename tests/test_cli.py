import pytest
from typer.testing import CliRunner

import gsv
from gsv.cli import app


def test_cli_commands():
    runner = CliRunner()
    out = runner.invoke(app, ["version"])
    assert out.exit_code == 0 and gsv.__version__ in out.stdout
    out = runner.invoke(app, ["types"])
    assert out.exit_code == 0 and "Transform" in out.stdout and "Traversability" in out.stdout
    out = runner.invoke(app, ["conventions"])
    assert out.exit_code == 0 and "R_A_B" in out.stdout


def _de421():
    from pathlib import Path

    import skyfield_data

    return Path(skyfield_data.__file__).parent / "data" / "de421.bsp"


def test_brief_spk_and_oem(tmp_path):
    """``gsv brief`` lists de421's segments (like SPICE's brief) and an OEM's segments; a file
    gsv does not read is an error naming it, with exit code 1."""
    import numpy as np

    import gsv

    runner = CliRunner()
    out = runner.invoke(app, ["brief", str(_de421())])
    assert out.exit_code == 0, out.output
    assert "EARTH (399)" in out.output and "EARTH BARYCENTER (3)" in out.output
    assert "1899-07-29" in out.output  # de421's coverage starts in 1899
    planets = gsv.io.read_spk(_de421())
    oem = tmp_path / "mars.oem"
    gsv.io.write_oem(oem, planets, "SUN", "MARS BARYCENTER", np.linspace(0, 86400, 30),
                     object_name="MARS BARYCENTER", object_id="4", center_name="SUN")
    out = runner.invoke(app, ["brief", str(oem)])
    assert out.exit_code == 0, out.output
    assert "MARS" in out.output and "SUN" in out.output and "30" in out.output
    import json

    (row,) = json.loads(runner.invoke(app, ["brief", str(oem), "--json"]).output)[0]["rows"]
    assert (row["object"], row["center"], row["states"]) == ("MARS BARYCENTER", "SUN", "30")
    junk = tmp_path / "notes.txt"
    junk.write_text("hello")
    out = runner.invoke(app, ["brief", str(junk)])
    assert out.exit_code == 1 and "not a file gsv reads" in out.output and "notes.txt" in out.output


def test_brief_progress_bar_only_after_a_second(monkeypatch):
    """The progress callback shows nothing for a short read and a bar once a read is slow."""
    import gsv.cli as cli

    bar = cli._Bar("reading x")
    bar(1, 10)
    assert bar.bar is None
    bar.start -= 2.0  # as if two seconds had passed
    bar(5, 10)
    assert bar.bar is not None
    bar.close()


def test_brief_urdf_and_bag(tmp_path):
    """``gsv brief`` on a URDF (its joints as parent -> child edges) and on a ROS 2 bag written
    with rosbags (its tf edges, constant or with their coverage)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_io_rosbag import BagWriter

    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        '<robot name="two"><link name="base"/><link name="arm"/>'
        '<joint name="j" type="revolute"><parent link="base"/><child link="arm"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        "</robot>")
    runner = CliRunner()
    out = runner.invoke(app, ["brief", str(urdf)])
    assert out.exit_code == 0, out.output
    assert "base" in out.output and "arm" in out.output
    w = BagWriter(tmp_path / "bag", "sqlite3")
    for k in range(3):
        w.tf("/tf", [{"frame_id": "odom", "child_frame_id": "base_link", "ns": k * 10**9,
                      "translation": [k, 0, 0], "quat": [0, 0, 0, 1]}])
    w.tf("/tf_static", [{"frame_id": "base_link", "child_frame_id": "laser", "ns": 0,
                         "translation": [0, 0, 1], "quat": [0, 0, 0, 1]}])
    bag = w.close()
    out = runner.invoke(app, ["brief", str(bag)])
    assert out.exit_code == 0, out.output
    assert "odom" in out.output and "laser" in out.output and "constant" in out.output
    # Unix stamps (~1.7e9 s) to the nanosecond, and the span; a transform tf2 would drop
    # fails the bag unless --skip-invalid drops it as tf2 does
    w = BagWriter(tmp_path / "unix", "sqlite3")
    for k, quat in enumerate(([0, 0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 2])):
        w.tf("/tf", [{"frame_id": "odom", "child_frame_id": "base_link",
                      "ns": 1_700_000_000 * 10**9 + k * 5 * 10**8 + 7,
                      "translation": [k, 0, 0], "quat": quat}])
    bag = w.close()
    out = runner.invoke(app, ["brief", str(bag), "--json"])
    assert out.exit_code == 1 and "TF_DENORMALIZED_QUATERNION" in out.output
    out = runner.invoke(app, ["brief", str(bag), "--json", "--skip-invalid"])
    assert out.exit_code == 0, out.output
    import json

    (row,) = json.loads(out.output)[0]["rows"]
    # float64 seconds (~0.24 us apart here) to the millisecond, no float noise printed
    assert row["coverage (s)"] == "1700000000.000 .. 1700000000.500"
    assert row["span (s)"] == "0.500"


def test_brief_bag_names_topics_it_does_not_read(tmp_path):
    """A bag's topics of message types gsv does not read (an image) are listed as "not read
    (type ...)"; pose topics, which read_rosbag reads only when asked, say how; the tf edges
    are listed as before; bag_topics gives every topic with its type and message count."""
    import json
    import sys
    from pathlib import Path

    import numpy as np

    sys.path.insert(0, str(Path(__file__).parent))
    from test_io_rosbag import BagWriter

    from gsv.io._rosbag import bag_topics

    for kind in ("sqlite3", "rosbag1"):
        w = BagWriter(tmp_path / (f"bag_{kind}" + (".bag" if kind == "rosbag1" else "")), kind)
        ts = w.ts.types
        seq = {"seq": 0} if kind == "rosbag1" else {}  # ROS 1 headers count
        header = ts["std_msgs/msg/Header"](
            stamp=ts["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="camera", **seq)
        for _ in range(2):
            w.write("/camera/image", "sensor_msgs/msg/Image", ts["sensor_msgs/msg/Image"](
                header=header, height=1, width=2, encoding="mono8", is_bigendian=0, step=2,
                data=np.array([1, 2], dtype=np.uint8)))
        pose = ts["geometry_msgs/msg/Pose"](
            position=ts["geometry_msgs/msg/Point"](x=1.0, y=0.0, z=0.0),
            orientation=ts["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        w.write("/goal", "geometry_msgs/msg/PoseStamped",
                ts["geometry_msgs/msg/PoseStamped"](header=header, pose=pose))
        w.tf("/tf", [{"frame_id": "odom", "child_frame_id": "base_link", "ns": 10**9,
                      "translation": [1, 0, 0], "quat": [0, 0, 0, 1]}])
        bag = w.close()
        assert bag_topics(bag) == [("/camera/image", "sensor_msgs/msg/Image", 2),
                                   ("/goal", "geometry_msgs/msg/PoseStamped", 1),
                                   ("/tf", "tf2_msgs/msg/TFMessage", 1)]
        res = CliRunner().invoke(app, ["brief", str(bag), "--json"])
        assert res.exit_code == 0, res.output
        rows = json.loads(res.output)[0]["rows"]
        assert [(r["parent"], r["child"], r["kind"]) for r in rows] == [
            ("odom", "base_link", "sampled (/tf)"),
            ("/camera/image", "-", "not read (type sensor_msgs/msg/Image)"),
            ("/goal", "-", "not shown (type geometry_msgs/msg/PoseStamped; read_rosbag reads "
                           "it with poses=)"),
        ]
    with pytest.raises(gsv.io.FormatError, match="not a readable ROS 1 or ROS 2 bag"):
        bag_topics(Path(__file__))


def test_brief_frame_kernel(tmp_path):
    """``gsv brief`` on a frame kernel lists its TK frames, each relative to its parent with
    the rotation pxform gives (angle and axis); JSON has the same rows."""
    import json
    import sys
    from pathlib import Path

    import numpy as np
    import pytest
    from scipy.spatial.transform import Rotation

    sys.path.insert(0, str(Path(__file__).parent))
    from test_io_ck import FK

    fk = tmp_path / "sc.tf"
    fk.write_text(FK)
    res = CliRunner().invoke(app, ["brief", str(fk), "--json"])
    assert res.exit_code == 0, res.output
    (table,) = json.loads(res.output)
    rows = {r["frame"]: r for r in table["rows"]}
    assert set(rows) == {"SC_BUS", "SC_CAMERA", "SC_ANTENNA", "SC_TRACKER"}
    assert rows["SC_BUS"]["class"] == "CK (instrument -999000)"
    assert rows["SC_BUS"]["relative to"] == "-" and rows["SC_CAMERA"]["class"] == "TK"
    assert rows["SC_CAMERA"]["id"] == "-999100" and rows["SC_CAMERA"]["center"] == "-999 (-999)"
    rows = {k: r for k, r in rows.items() if r["class"] == "TK"}
    assert rows["SC_ANTENNA"]["relative to"] == "SC_CAMERA"
    # SC_TRACKER's MATRIX (a cyclic permutation of the axes): 120 degrees about (1, 1, 1)
    assert float(rows["SC_TRACKER"]["rotation (deg)"]) == pytest.approx(120.0)
    axis = np.array(rows["SC_TRACKER"]["about axis"].split(), dtype=float)
    assert abs(abs(axis @ np.ones(3)) / np.sqrt(3) - 1.0) < 1e-5
    sp = pytest.importorskip("spiceypy")
    sp.kclear()
    sp.furnsh(str(fk))
    try:
        for frame, row in rows.items():  # the angle and axis CSPICE's pxform gives
            want = Rotation.from_matrix(np.array(sp.pxform(frame, row["relative to"], 0.0)))
            got = Rotation.from_rotvec(np.radians(float(row["rotation (deg)"]))
                                       * np.array(row["about axis"].split(), dtype=float))
            assert (got.inv() * want).magnitude() < 1e-5, frame
    finally:
        sp.kclear()
    plain = CliRunner().invoke(app, ["brief", str(fk)])
    assert plain.exit_code == 0 and "SC_TRACKER" in plain.output


def test_version_as_an_option_and_python_dash_m():
    """gsv --version (it was 'No such option'), and python -m gsv."""
    import subprocess
    import sys

    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"gsv {gsv.__version__}"
    run = subprocess.run([sys.executable, "-m", "gsv", "--version"], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == f"gsv {gsv.__version__}"


def test_a_command_needing_a_missing_extra_says_which_in_one_line(monkeypatch, capsys):
    """An ImportError of an optional extra: one line naming the extra, exit code 2 (a
    50-line traceback with locals before)."""
    import gsv.cli as cli

    def missing():
        raise ModuleNotFoundError("reading ROS bags needs rosbags: pip install "
                                  "'graph-state-variables[io]'")

    monkeypatch.setattr(cli, "app", missing)
    with pytest.raises(SystemExit) as info:
        cli.main()
    assert info.value.code == 2
    out = capsys.readouterr().out
    assert "error: reading ROS bags needs rosbags: pip install" in out and "Traceback" not in out


def test_brief_lists_every_frame_of_a_ck_only_frame_kernel(tmp_path):
    """A frame kernel declaring only a CK frame printed an empty table: its frame is listed
    with id, class and centre (given by name here)."""
    import json

    fk = tmp_path / "bus.tf"
    fk.write_text("KPL/FK\n\\begindata\nFRAME_PROBE_BUS = -555000\n"
                  "FRAME_-555000_NAME = 'PROBE_BUS'\nFRAME_-555000_CLASS = 3\n"
                  "FRAME_-555000_CLASS_ID = -555000\nFRAME_-555000_CENTER = 'EARTH'\n"
                  "\\begintext\n")
    res = CliRunner().invoke(app, ["brief", str(fk), "--json"])
    assert res.exit_code == 0, res.output
    (row,) = json.loads(res.output)[0]["rows"]
    assert row == {"frame": "PROBE_BUS", "id": "-555000", "class": "CK (instrument -555000)",
                   "center": "EARTH (399)", "relative to": "-", "rotation (deg)": "-",
                   "about axis": "-"}


def test_brief_hints_at_segments_the_readers_skip(tmp_path):
    """SPK and CK segments of a type the reader does not read say so, and how to skip them."""
    import json

    import numpy as np
    import spiceypy as sp

    spk = tmp_path / "mix.bsp"
    h = sp.spkopn(str(spk), "x", 0)
    t = np.linspace(0.0, 1e4, 5)
    st = np.stack([7000 * np.cos(t / 1e3), 7000 * np.sin(t / 1e3), 0 * t,
                   -7 * np.sin(t / 1e3), 7 * np.cos(t / 1e3), 0 * t], axis=1)
    sp.spkw17(h, -6, 399, "J2000", 0.0, 1e4, "equinoctial", 0.0,
              [7000.0, 0.01, 0.02, 0.1, 0.2, 0.3, 1e-3, 1e-6, 2e-6], 0.5, 0.2)
    sp.spkw09(h, -5, 399, "J2000", 0.0, 1e4, "lagrange", 3, 5, st, t)
    sp.spkcls(h)
    ck = tmp_path / "one.bc"
    h = sp.ckopn(str(ck), "x", 0)
    sp.ckw01(h, 0.0, 10.0, -999000, "J2000", False, "type 1", 2, np.array([0.0, 10.0]),
             np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]]), np.zeros((2, 3)))
    sp.ckcls(h)
    res = CliRunner().invoke(app, ["brief", str(spk), str(ck), "--json"])
    assert res.exit_code == 0, res.output
    spk_rows, ck_rows = (t["rows"] for t in json.loads(res.output))
    assert spk_rows[0]["note"] == ("not read: type 17 (read_spk reads 2, 3, 5, 8, 9, 12, 13, 18, "
                                   "20; unsupported='skip' leaves it out)")
    assert spk_rows[1]["note"] == ""
    assert ck_rows[0]["note"].startswith("not read: type 1 (read_ck reads 2, 3; unsupported=")


def test_brief_shows_an_oem_window_in_its_own_time_system(tmp_path):
    """An OEM in UTC shows its useable window in UTC (to the millisecond, a leap second
    included) besides TDB."""
    import json

    import numpy as np

    from gsv.io._ccsds_time import to_et

    planets = gsv.io.read_spk(_de421())
    oem = tmp_path / "leap.oem"
    times = to_et(["2016-12-31T23:59:00", "2016-12-31T23:59:30.25", "2016-12-31T23:59:60.5",
                   "2017-01-01T00:00:30"], "UTC")
    gsv.io.write_oem(oem, planets, "EARTH", "MOON", times, time_system="UTC", degree=3)
    res = CliRunner().invoke(app, ["brief", str(oem), "--json"])
    assert res.exit_code == 0, res.output
    (row,) = json.loads(res.output)[0]["rows"]
    assert row["useable (file's time system)"] == ("2016-12-31T23:59:00 .. "
                                                   "2017-01-01T00:00:30 UTC")
    assert row["useable from (TDB)"] == "2017-01-01 00:00:08"  # TDB (+69.18 s), to the second
    assert np.isclose(times[-1] - times[0], 91.0)
