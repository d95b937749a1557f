"""Every model command of the ``gsv`` CLI on every worked model (examples/models), through
typer's test runner: each works (exit 0, its output says what it did), refuses a bad model
with the problem's file:line:column (exit 1), and bad usage with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gsv.cli import app

MODELS = Path(__file__).resolve().parent.parent / "examples" / "models"
# per model: a query (FROM, TO), a time, a time 10 s (or an hour) later, the graph to ask
CASES = {
    "rover_arm.toml": ("D", "E", "5", "15", []),
    "mars_edl.toml": ("retarget", "SC", "60", "70", []),
    "link_budget.toml": ("rover", "DSN", "0", "10", ["--graph", "comms"]),
    "planets.toml": ("EARTH", "landing site", "2001-06-21T12:00:00", "2001-06-21T13:00:00",
                     []),
}
COMMANDS = ("check", "show", "draw", "query", "plot", "budget", "fuse", "consistency")


def args(command: str, model: Path, tmp: Path) -> list[str]:
    frm, to, at, later, graph = CASES[model.name]
    return {
        "check": ["check", str(model), "--json"],
        "show": ["show", str(model), "--json"],
        "draw": ["draw", str(model), "-o", str(tmp / "f.svg"), "--engine", "matplotlib",
                 *graph],
        "query": ["query", str(model), frm, to, "--at", at, "--n", "3", "--json", *graph],
        "plot": ["plot", str(model), frm, to, "--start", at, "--stop", later, "--step",
                 "600" if "T" in at else "1", "-o", str(tmp / "p.svg"), *graph],
        "budget": ["budget", str(model), frm, to, "--at", at, "--json", *graph],
        "fuse": ["fuse", str(model), frm, to, "--at", at, "--json", *graph],
        "consistency": ["consistency", str(model), "--at", at, "--json", *graph],
    }[command]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("name", sorted(CASES))
def test_every_command_on_every_worked_model(name, command, tmp_path):
    model = MODELS / name
    res = CliRunner().invoke(app, args(command, model, tmp_path))
    frm, to = CASES[name][:2]
    if name == "link_budget.toml" and command in ("fuse", "consistency"):
        # link rates are route qualities: each path is its own route, never fused
        assert res.exit_code == 1 and "route qualities" in res.output, res.output
        return
    assert res.exit_code == 0, res.output
    if command in ("check", "show", "query", "budget", "fuse", "consistency"):
        out = json.loads(res.output)
        if command == "query":
            assert out["derivations"][0]["path"][0] == frm
            assert out["derivations"][0]["path"][-1] == to
        if command == "budget":
            assert out["path"][0] == frm and out["path"][-1] == to
    if command == "draw":
        svg = (tmp_path / "f.svg").read_text()
        assert "<svg" in svg and frm in svg and to in svg
    if command == "plot":
        svg = (tmp_path / "p.svg").read_text()
        assert len(svg) > 5_000 and "derivation chosen" in svg
        if name == "link_budget.toml":  # the type's own quantity, and no σ to log-scale
            assert "rate σ (bit/s)" in svg and "exactly known (σ = 0)" in svg
        else:
            assert "position σ (m)" in svg
    if command == "check" and name == "planets.toml":  # a source's edges count too
        assert out["composites"]["solar"]["links"] == {"MARS": ["de421", "SITE"]}


BAD = """gsv_model = 1
[deployments.d]
[constants.c]
type = "Transform"
translaton = [1.0, 0.0, 0.0]
[gsvs.g]
type = "Transform"
deployment = "d"
edges = [{ from = "a", to = "b", constant = "c" }, { from = "b", to = "z", constant = "nope" }]
[composites.k]
deployment = "d"
members = ["g"]
"""


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_refuses_a_bad_model_with_its_positions(command, tmp_path):
    model = tmp_path / "bad.toml"
    model.write_text(BAD)
    CASES[model.name] = ("a", "b", "0", "1", [])
    try:
        res = CliRunner().invoke(app, args(command, model, tmp_path))
    finally:
        del CASES[model.name]
    assert res.exit_code == 1, res.output
    if command == "check":  # --json: the problems as data
        problems = json.loads(res.output)["problems"]
        text = "\n".join(f"{p['file']}:{p['line']}:{p['column']}: {p['message']}"
                         for p in problems)
    else:
        text = res.output.replace("\n", "")
    assert f"{model}:5:1" in text  # the misspelt key, with a hint
    assert "did you mean 'translation'" in text
    assert f"{model}:9:" in text and "'nope'" in text


@pytest.mark.parametrize("command", (*COMMANDS, "run", "brief"))
def test_bad_usage_exits_2(command, tmp_path):
    runner = CliRunner()
    missing = runner.invoke(app, [command])  # no model / file
    assert missing.exit_code == 2, missing.output
    model = MODELS / "rover_arm.toml"
    unknown = runner.invoke(app, [command, str(model), "--no-such-option"])
    assert unknown.exit_code == 2, unknown.output
    nofile = runner.invoke(app, [command, str(tmp_path / "absent.toml")])
    assert nofile.exit_code == 2, nofile.output
