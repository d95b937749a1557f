"""``gsv query``'s table shows the velocity column when the derived relationship has a rate
(edges read from an SPK carry one, sampled edges their interpolation's), and leaves it out
when none does (constants only)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from gsv.cli import app

MODELS = Path(__file__).resolve().parent.parent / "examples" / "models"


def test_query_shows_velocity_when_the_derivation_has_a_rate():
    runner = CliRunner(env={"COLUMNS": "220"})
    args = ["query", str(MODELS / "planets.toml"), "EARTH", "landing site", "--at",
            "2001-06-21T12:00:00"]
    table = runner.invoke(app, args)
    assert table.exit_code == 0, table.output
    assert "velocity (m/s)" in table.output
    v = json.loads(runner.invoke(app, [*args, "--json"]).output)["derivations"][0]
    # the site moves with Mars relative to the Earth: km/s, in J2000 axes
    speed = float(np.linalg.norm(v["velocity_m_s"]))
    assert 1e3 < speed < 1e5
    first = f"{v['velocity_m_s'][0]:.6f}"
    assert first in table.output.replace("\n", " ")
    # sampled edges have rates too: the rock's samples do not move, so neither does E from D
    rover = runner.invoke(app, ["query", str(MODELS / "rover_arm.toml"), "D", "E", "--at", "5",
                                "--n", "1"])
    assert rover.exit_code == 0 and "velocity (m/s)" in rover.output
    assert "[0. 0. 0.]" in rover.output
    # the arm's constants alone have no rate: no column
    arm = runner.invoke(app, ["query", str(MODELS / "rover_arm.toml"), "A", "D", "--graph",
                              "BGSV4"])
    assert arm.exit_code == 0 and "velocity" not in arm.output


def test_query_shows_the_attitude_itself():
    """The table showed translation, σ and velocity but never the rotation (only --json had
    the quaternion): a model about alternative derivations of an attitude hid the attitude.
    It shows roll, pitch, yaw (extrinsic x-y-z, degrees) of the JSON's quaternion."""
    from scipy.spatial.transform import Rotation

    runner = CliRunner(env={"COLUMNS": "220"})
    args = ["query", str(MODELS / "rover_arm.toml"), "A", "D", "--graph", "BGSV4"]
    table = runner.invoke(app, args)
    assert table.exit_code == 0 and "roll, pitch, yaw (°)" in table.output
    q = json.loads(runner.invoke(app, [*args, "--json"]).output)["derivations"][0][
        "quaternion_xyzw"]
    rpy = Rotation.from_quat(q).as_euler("xyz", degrees=True)
    assert np.array2string(rpy, precision=4).split()[1] in table.output


def test_a_pose_at_gimbal_lock_is_shown_without_a_scipy_warning(tmp_path):
    """The tutorial's lander (pitch -90 deg) made `gsv query` print SciPy's "UserWarning:
    Gimbal lock detected" on stderr; the table now says so in the attitude's cell."""
    import warnings

    model = tmp_path / "lock.toml"
    model.write_text('gsv_model = 1\nname = "lock"\n[deployments.d]\n[constants.c]\n'
                     'type = "Transform"\ntranslation = [1, 0, 0]\n'
                     'rotation = { rpy = [0, 90, 0], unit = "deg" }\n[gsvs.g]\n'
                     'type = "Transform"\ndeployment = "d"\nestimator = "e"\n'
                     'edges = [{ from = "A", to = "B", constant = "c" }]\n')
    runner = CliRunner(env={"COLUMNS": "220"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning would fail the command
        res = runner.invoke(app, ["query", str(model), "A", "B", "--graph", "g"])
    assert res.exit_code == 0, res.output
    assert "gimbal lock: yaw 0, roll holds both" in res.output
