"""The benchmark tables of docs/benchmarks.md come from the results files, never from hand:
benchmarks/tables.py renders them from benchmarks/results/*.json (every number read back from
the rendered Markdown equals the file's), a goal's met/not-met follows from its numbers, a
malformed or inconsistent results file is refused naming the file and the key, the docs
extension writes what the page includes, and the page itself holds no table rows or measured
times of its own. No test here measures or asserts a time of this machine."""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path
from types import ModuleType, SimpleNamespace
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "benchmarks"
RESULTS = BENCHMARKS / "results"
PAGE = ROOT / "docs" / "benchmarks.md"

sys.path.insert(0, str(BENCHMARKS))
import record  # noqa: E402 (benchmarks/record.py)
import tables  # noqa: E402 (benchmarks/tables.py)

ResultsError = record.ResultsError

SCALE = {"ns": 1e-9, "µs": 1e-6, "ms": 1e-3, "s": 1.0, "B": 1.0, "kB": 1e3, "MB": 1e6,
         "GB": 1e9}
NUMBER = r"-?\d[\d ]*(?:\.\d+)?(?:e[+-]?\d+)?"


def _parse_value(text: str) -> tuple[float, str]:
    """``3.35 µs`` -> (3.35e-6, "s"), ``38 300/s`` -> (38300, "/s"), ``643 MB`` -> (6.43e8,
    "B"): the inverse of tables.format_value, for what a table shows."""
    m = re.fullmatch(rf"({NUMBER})/s", text)
    if m:
        return float(m.group(1).replace(" ", "")), "/s"
    m = re.fullmatch(rf"({NUMBER}) (ns|µs|ms|s|B|kB|MB|GB)", text)
    if m:
        unit = "B" if m.group(2).endswith("B") else "s"
        return float(m.group(1).replace(" ", "")) * SCALE[m.group(2)], unit
    m = re.fullmatch(NUMBER, text)
    assert m, f"not a value: {text!r}"
    return float(text.replace(" ", "")), ""


def _shown_equals(shown: float, value: float) -> bool:
    """3 significant digits: at most half a unit of the third digit apart."""
    return math.isclose(shown, value, rel_tol=5.0001e-3, abs_tol=0.0)


def _cells(line: str) -> list[str]:
    assert line.startswith("| ") and line.endswith(" |"), line
    return [c.replace("\\|", "|") for c in re.split(r"(?<!\\) \| ", line[2:-2])]


def _table_lines(markdown: str) -> list[list[str]]:
    lines = [ln for ln in markdown.splitlines() if ln.startswith("|")]
    assert _cells(lines[0]) == list(tables.HEADER)
    assert set("".join(_cells(lines[1]))) <= set("-")
    return [_cells(ln) for ln in lines[2:]]


def _committed_rows(table: str) -> list[dict[str, Any]]:
    return [r for name in tables.TABLES[table]
            for r in json.loads((RESULTS / f"{name}.json").read_text())["rows"]]


def _item(text: str) -> tuple[str, str]:
    """A gsv item, ``<value> <label>``: (value text, label)."""
    m = re.match(rf"({NUMBER}/s|{NUMBER} (?:ns|µs|ms|s|B|kB|MB|GB)|{NUMBER})(?: (.*))?$", text)
    assert m, f"not '<value> <label>': {text!r}"
    return m.group(1), m.group(2) or ""


# ---------------------------------------------------------------------- the committed results


@pytest.mark.parametrize("table", sorted(tables.TABLES))
def test_every_number_of_a_table_is_the_results_files(table):
    rows = _committed_rows(table)
    shown = _table_lines(tables.render(table))
    assert len(shown) == len(rows) and rows
    for cells, r in zip(shown, rows, strict=True):
        case, gsv_cell, peers_cell, _goal, met = cells
        assert case.startswith(r["case"])
        items = [] if gsv_cell == "—" else gsv_cell.split("; ")
        assert len(items) == len(r["gsv"]), (gsv_cell, r["gsv"])
        for text, g in zip(items, r["gsv"], strict=True):
            value_text, label = _item(text)
            value, unit = _parse_value(value_text)
            assert unit == g["unit"] and label == g["label"], (text, g)
            assert _shown_equals(value, g["value"]), (text, g["value"])
        peers = [] if peers_cell == "—" else peers_cell.split("; ")
        assert len(peers) == len(r["peers"])
        for text, p in zip(peers, r["peers"], strict=True):
            assert text.startswith(p["name"] + " "), (text, p["name"])
            rest = text[len(p["name"]) + 1:]
            m = re.fullmatch(r"(.+?)(?: \(([\d.]+)\))?", rest)
            assert m is not None
            value, unit = _parse_value(m.group(1))
            assert unit == p["unit"] and _shown_equals(value, p["value"]), (text, p)
            if p["ratio"] is None:
                assert m.group(2) is None
            else:
                assert _shown_equals(float(m.group(2)), p["ratio"]), (text, p["ratio"])
        expected = "—" if r["met"] is None else ("yes" if r["met"] else "no")
        assert met.split(" (")[0] == expected


@pytest.mark.parametrize("name", sorted({n for names in tables.TABLES.values() for n in names}))
def test_committed_files_are_consistent_with_their_goals(name):
    content = tables.load(RESULTS / f"{name}.json")
    assert content["benchmark"] == name
    for r in content["rows"]:
        if r["goal"]:
            assert r["met"] == all(c["met"] for c in r["goal"])
        else:
            assert r["met"] is None


def test_the_queries_ratios_are_peer_over_gsv():
    first = _committed_rows("queries")[0]
    cached = first["gsv"][0]
    tf2 = next(p for p in first["peers"] if p["name"] == "tf2")
    assert tf2["ratio"] == pytest.approx(tf2["value"] / cached["value"], rel=1e-12)


# ---------------------------------------------------------------------- goals


def _time_row(ours: float, theirs: float, factor: float) -> dict[str, Any]:
    return record.row("case", [("", ours, "s")], [("tf2", theirs, "s")],
                      [record.fraction("tf2", factor)])


def test_met_follows_the_goal():
    assert _time_row(1.0, 2.0, 0.5)["met"] is True  # exactly at the bound
    assert _time_row(1.01, 2.0, 0.5)["met"] is False
    fast = record.row("rate", [("applied", 30_000.0, "/s")], goal=[record.at_least(20_000)])
    slow = record.row("rate", [("applied", 19_999.0, "/s")], goal=[record.at_least(20_000)])
    assert (fast["met"], slow["met"]) == (True, False)
    both = record.row("two", [("a", 2e-6, "s"), ("b", 20e-6, "s")],
                      goal=[record.at_most(3e-6, "a"), record.at_most(10e-6, "b")])
    assert [c["met"] for c in both["goal"]] == [True, False] and both["met"] is False
    assert record.row("none", [("", 1.0, "s")])["met"] is None


def test_speedup_and_fastest_use_the_ratio():
    r = record.row("c", [("", 1e-3, "s")], [("loop", 25e-3, "s"), ("other", 0.5e-3, "s")],
                   [record.speedup("loop", 20), record.fastest()])
    assert r["peers"][0]["ratio"] == pytest.approx(25.0)
    assert r["goal"][0]["met"] is True and r["goal"][1]["met"] is False
    assert r["goal"][1]["achieved"] == pytest.approx(0.5)
    # for a rate, gsv / peer: above 1 is still gsv doing better
    rate = record.row("r", [("", 40_000.0, "/s")], [("floor", 200_000.0, "/s")])
    assert rate["peers"][0]["ratio"] == pytest.approx(0.2)


def test_the_rendered_met_cell_follows_the_goal(tmp_path):
    for ours, word in ((1.0e-6, "yes"), (1.5e-6, "no")):
        content = record.results("probe", [_time_row(ours, 2.0e-6, 0.5)],
                                 started="2026-12-16T19:16+00:00", machine={"cpus": 2})
        record.write(content, tmp_path)
        cells = _table_lines(tables.render_runs(["probe"], tmp_path))[0]
        assert cells[3] == "≤ 0.5× tf2"
        assert cells[4] == f"{word} ({tables.format_ratio(ours / 2.0e-6)}×)"


def test_a_goal_naming_nothing_is_refused():
    with pytest.raises(ResultsError, match="names 'tf3'.*known: \\['', 'tf2'\\]"):
        record.row("c", [("", 1.0, "s")], [("tf2", 2.0, "s")], [record.fraction("tf3", 1)])


# ---------------------------------------------------------------------- malformed files


def _broken(tmp_path: Path, change) -> Path:
    content = json.loads((RESULTS / "io_spice.json").read_text())
    change(content)
    path = tmp_path / "io_spice.json"
    path.write_text(json.dumps(content))
    return path


@pytest.mark.parametrize(("change", "key"), [
    (lambda c: c.pop("rows"), "rows: missing"),
    (lambda c: c.pop("machine"), "machine: missing"),
    (lambda c: c.update(schema=2), "schema: 2"),
    (lambda c: c.update(started="yesterday"), "started: 'yesterday' is not an ISO"),
    (lambda c: c["rows"][0]["gsv"][0].update(value="fast"), "rows[0].gsv[0].value: expected"),
    (lambda c: c["rows"][0]["gsv"][0].pop("unit"), "rows[0].gsv[0].unit: missing"),
    (lambda c: c["rows"][1]["peers"][0].update(unit="min"), "rows[1].peers[0].unit: 'min'"),
    (lambda c: c["rows"][0]["goal"][0].update(kind="soon"), "rows[0].goal[0].kind: 'soon'"),
    (lambda c: c["rows"][1]["peers"][0].update(ratio=500.0), "rows[1].peers[0].ratio: 500.0"),
    (lambda c: c["rows"][1]["gsv"][0].update(value=1.0), "rows[1].peers[0].ratio"),
    (lambda c: c["rows"][0]["goal"][0].update(achieved=1.0), "rows[0].goal[0].achieved: 1.0"),
    (lambda c: c["rows"][0]["goal"][1].update(met=False), "rows[0].goal[1].met: False"),
    (lambda c: c["rows"][0].update(met=False), "rows[0].met: False"),
    (lambda c: c["rows"][0].update(met="yes"), "rows[0].met: expected bool"),
    (lambda c: c["rows"][0]["goal"][0].update(met=1), "rows[0].goal[0].met: expected bool"),
    (lambda c: c["rows"][2]["gsv"][0].update(value=True), "rows[2].gsv[0].value: expected"),
    (lambda c: c["rows"][0]["peers"].append("jplephem"), "rows[0].peers[2]: expected an obj"),
])
def test_a_malformed_results_file_is_refused_naming_file_and_key(tmp_path, change, key):
    path = _broken(tmp_path, change)
    with pytest.raises(ResultsError) as err:
        tables.load(path)
    assert str(path) in str(err.value)
    assert key in str(err.value), str(err.value)


def test_a_file_that_is_not_json_is_refused(tmp_path):
    path = tmp_path / "latest.json"
    path.write_text('{"schema": 1, "rows": [')
    with pytest.raises(ResultsError, match=re.escape(str(path)) + ".*cannot be read as JSON"):
        tables.load(path)


def test_the_committed_file_is_accepted_and_left_alone():
    before = (RESULTS / "io_spice.json").read_text()
    content = tables.load(RESULTS / "io_spice.json")
    assert content == json.loads(before)  # checked, not rewritten
    assert (RESULTS / "io_spice.json").read_text() == before


# ---------------------------------------------------------------------- formatting


@pytest.mark.parametrize(("value", "unit", "text"), [
    (3.3494734998384957e-06, "s", "3.35 µs"),
    (9.935500002029584e-07, "s", "994 ns"),
    (0.9999e-3, "s", "1.00 ms"),
    (48.483, "s", "48.5 s"),
    (939.9, "s", "940 s"),
    (223112.0, "/s", "223 000/s"),
    (38278.0, "/s", "38 300/s"),
    (643e6, "B", "643 MB"),
    (9.996e-6, "s", "10.0 µs"),
])
def test_values_get_the_unit_of_their_magnitude(value, unit, text):
    assert tables.format_value(value, unit) == text
    shown, shown_unit = _parse_value(text)
    assert shown_unit == unit and _shown_equals(shown, value)


@pytest.mark.parametrize(("ratio", "text"), [
    (3.0307, "3.03"), (0.05863, "0.0586"), (3071.6, "3070"), (1232.3, "1230"), (13.49, "13.5"),
])
def test_ratios_have_three_significant_digits(ratio, text):
    assert tables.format_ratio(ratio) == text


# ---------------------------------------------------------------------- the docs


def _extension() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "benchtables_under_test", ROOT / "docs" / "_ext" / "benchtables.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_extension_writes_what_the_page_includes(tmp_path):
    ext = _extension()
    config = SimpleNamespace(exclude_patterns=["_build"])
    ext._exclude_generated(None, config)
    assert config.exclude_patterns == ["_build", "_generated"]
    ext.write_tables(SimpleNamespace(srcdir=str(tmp_path)))
    written = sorted(p.name for p in (tmp_path / "_generated").iterdir())
    assert written == sorted(f"benchmark-tables-{t}.md" for t in tables.TABLES)
    for table in tables.TABLES:
        text = (tmp_path / "_generated" / f"benchmark-tables-{table}.md").read_text()
        assert text == tables.render(table)
    conf = (ROOT / "docs" / "conf.py").read_text()
    assert '"benchtables"' in conf and '"_ext"' in conf


def test_the_page_includes_every_table_and_nothing_else_generated():
    text = PAGE.read_text()
    included = re.findall(r"```\{include\} _generated/benchmark-tables-([\w-]+)\.md\n```", text)
    assert sorted(included) == sorted(tables.TABLES)
    assert "docs/_generated/" in (ROOT / ".gitignore").read_text().splitlines()


def test_the_page_has_no_hand_written_table_rows():
    for n, line in enumerate(PAGE.read_text().splitlines(), start=1):
        assert not re.match(r"\s*\|.*\|\s*$", line), f"docs/benchmarks.md:{n}: a table row"


def test_the_page_quotes_no_measured_time_or_ratio():
    """Times, rates and measured ratios belong to the generated tables: prose that quotes one
    goes stale with the next run."""
    measured = re.compile(r"\d(?:[\d.,]|\s\d)*\s?(?:ns|µs|us|ms)\b"  # a time
                          r"|\d[\d\s,]*/s\b"                        # a rate
                          r"|\d+\.\d+\s?×")                          # a ratio like 0.83×
    for n, line in enumerate(PAGE.read_text().splitlines(), start=1):
        found = measured.search(line)
        assert found is None, f"docs/benchmarks.md:{n}: {found.group(0)!r} in {line!r}"


def test_a_value_not_measured_is_left_out_with_the_goal_that_needs_it():
    r = record.row("c", [("compiled core", 1e-6, "s"), ("kernel alone", None, "s")],
                   [("tf2", None, "s"), ("astropy", 4e-6, "s")],
                   [record.fraction("tf2", 0.5), record.speedup("astropy", 2)])
    assert [g["label"] for g in r["gsv"]] == ["compiled core"]
    assert [p["name"] for p in r["peers"]] == ["astropy"]
    assert [c["kind"] for c in r["goal"]] == ["speedup"] and r["met"] is True
    assert r["note"] == ("not measured in this run: kernel alone, tf2; the goal on it is "
                         "left out")


def test_run_summary_survives_a_run_without_tf2():
    """run.py's rows from the committed measurements, as if tf2 had not been installed: no
    failure after the measurements, and no goal on tf2 evaluated without it."""
    spec = importlib.util.spec_from_file_location("bench_run_under_test", BENCHMARKS / "run.py")
    assert spec is not None and spec.loader is not None
    run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run)
    cases = json.loads((RESULTS / "latest.json").read_text())["cases"]
    assert [r["case"] for r in run.summary(cases)] == [r["case"]
                                                       for r in _committed_rows("queries")]
    for table in cases.values():
        for rows in table.values():
            for entry in rows:
                if entry[0].startswith("tf2"):
                    entry[1] = None
    rows = run.summary(cases)
    first = rows[0]
    assert "tf2" not in [p["name"] for p in first["peers"]]
    assert first["goal"] == [] and first["met"] is None
    assert "not measured in this run: tf2" in first["note"]
