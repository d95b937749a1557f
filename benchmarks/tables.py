"""The documentation's benchmark tables, rendered from the results files (``results/*.json``,
layout in ``record.py``); never typed by hand.

``python benchmarks/tables.py`` prints every table as Markdown; ``--write DIR`` writes one file
per table, ``DIR/benchmark-tables-<table>.md`` (what docs/_ext/benchtables.py does at each
build, for docs/benchmarks.md to include). A file that does not follow the layout, or whose
ratios and goals disagree with its own numbers, is refused with :class:`ResultsError` naming
the file and the key.

Columns: case | gsv | peers (ratio) | goal | met. Times in ns, µs, ms or s, memory in kB, MB or
GB, rates per second, all to 3 significant digits; a peer's ratio is peer / gsv for times and
memory and gsv / peer for rates, so above 1 means gsv does better.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from record import GOAL_KINDS, RESULTS, SCHEMA, UNITS, ResultsError, complete

__all__ = ["TABLES", "ResultsError", "format_ratio", "format_value", "load", "render",
           "render_runs", "write_all"]

# the docs' tables, each from one or more results files (benchmarks/results/<name>.json)
TABLES: dict[str, tuple[str, ...]] = {
    "queries": ("latest",),
    "real-data": ("io_spice", "io_ccsds", "io_robot"),
    "deployments": ("deploy",),
    "transport-floor": ("deploy_floor",),
}
HEADER = ("case", "gsv", "peers (ratio)", "goal", "met")
TOLERANCE = 1e-9  # relative, between a stored ratio or achieved value and the recomputed one


# --------------------------------------------------------------------------- numbers


def _sig3(x: float) -> str:
    """``x`` to 3 significant digits, without an exponent; digits grouped by threes with a
    space from 10 000 up."""
    if x == 0 or not math.isfinite(x):
        return str(x)
    decimals = 2 - math.floor(math.log10(abs(x)))
    rounded = round(x, decimals)
    if rounded != 0 and math.floor(math.log10(abs(rounded))) > math.floor(math.log10(abs(x))):
        decimals -= 1  # 9.996 -> 10.0, not 10.00
        rounded = round(x, decimals)
    if decimals > 0:
        return f"{rounded:.{decimals}f}"
    text = f"{int(rounded):d}"
    return f"{int(rounded):,d}".replace(",", " ") if abs(rounded) >= 10_000 else text


_TIME = (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9))
_BYTES = (("GB", 1e9), ("MB", 1e6), ("kB", 1e3), ("B", 1.0))


def format_value(value: float, unit: str) -> str:
    """A measured value with the unit its magnitude calls for: ``3.35 µs``, ``643 MB``,
    ``38 300/s``."""
    if unit in ("s", "B"):
        scales = _TIME if unit == "s" else _BYTES
        for name, scale in scales:
            if abs(value) >= scale * 0.9995:  # 999.96 µs shows as 1.00 ms
                return f"{_sig3(value / scale)} {name}"
        name, scale = scales[-1]
        return f"{_sig3(value / scale)} {name}"
    if unit == "/s":
        return f"{_sig3(value)}/s"
    if value != 0 and abs(value) < 1e-3:
        return f"{value:.2g}"
    return _sig3(value)


def format_ratio(r: float) -> str:
    """A ratio to 3 significant digits, with no grouping: ``3.03``, ``0.0628``, ``3070``."""
    return _sig3(r).replace(" ", "")


# --------------------------------------------------------------------------- reading


def _fail(path: Path, key: str, message: str) -> ResultsError:
    return ResultsError(f"{path}: {key}: {message}")


def _need(obj: Any, key: str, types: type | tuple[type, ...], path: Path, where: str,
          nullable: bool = False) -> Any:
    """``obj[key]``, refused unless ``obj`` is an object holding ``key`` of one of ``types``
    (None too when ``nullable``; a bool is not taken for a number)."""
    if not isinstance(obj, dict):
        raise _fail(path, where, f"expected an object, got {type(obj).__name__} {obj!r}")
    name = f"{where}.{key}" if where else key
    if key not in obj:
        raise _fail(path, name, "missing")
    v = obj[key]
    if v is None and nullable:
        return v
    allowed = types if isinstance(types, tuple) else (types,)
    if not isinstance(v, allowed) or (isinstance(v, bool) and bool not in allowed):
        expected = " or ".join(t.__name__ for t in allowed)
        raise _fail(path, name, f"expected {expected}, got {type(v).__name__} {v!r}")
    return v


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=TOLERANCE, abs_tol=0.0)


def _check_row(r: Any, path: Path, where: str) -> dict[str, Any]:
    if not isinstance(r, dict):
        raise _fail(path, where, f"expected an object, got {type(r).__name__}")
    _need(r, "case", str, path, where)
    _need(r, "note", str, path, where)
    number = (int, float)

    def measured(v: Any, name: str, w: str) -> None:
        """A measured value: its name (``label`` or ``name``), a number and a known unit."""
        _need(v, name, str, path, w)
        _need(v, "value", number, path, w)
        if _need(v, "unit", str, path, w) not in UNITS:
            raise _fail(path, f"{w}.unit", f"{v['unit']!r}; expected one of {UNITS}")

    for i, g in enumerate(_need(r, "gsv", list, path, where)):
        measured(g, "label", f"{where}.gsv[{i}]")
    for i, p in enumerate(_need(r, "peers", list, path, where)):
        w = f"{where}.peers[{i}]"
        measured(p, "name", w)
        _need(p, "against", str, path, w, nullable=True)
        _need(p, "ratio", number, path, w, nullable=True)
    for i, c in enumerate(_need(r, "goal", list, path, where)):
        w = f"{where}.goal[{i}]"
        if _need(c, "kind", str, path, w) not in GOAL_KINDS:
            raise _fail(path, f"{w}.kind", f"{c['kind']!r}; expected one of {GOAL_KINDS}")
        _need(c, "achieved", number, path, w)
        _need(c, "met", bool, path, w)
    _need(r, "met", bool, path, where, nullable=True)
    try:
        fresh = complete(r, where=f"{path}: {where}")
    except (KeyError, TypeError, ZeroDivisionError) as exc:
        raise _fail(path, where, f"cannot be evaluated ({type(exc).__name__}: {exc})") from exc
    for i, (p, q) in enumerate(zip(r["peers"], fresh["peers"], strict=True)):
        if not _close(p["ratio"], q["ratio"]):
            raise _fail(path, f"{where}.peers[{i}].ratio",
                        f"{p['ratio']!r}, but its values give {q['ratio']!r}")
    for i, (c, d) in enumerate(zip(r["goal"], fresh["goal"], strict=True)):
        if not _close(c["achieved"], d["achieved"]):
            raise _fail(path, f"{where}.goal[{i}].achieved",
                        f"{c['achieved']!r}, but the values give {d['achieved']!r}")
        if c["met"] != d["met"]:
            raise _fail(path, f"{where}.goal[{i}].met",
                        f"{c['met']!r}, but the goal and the values give {d['met']!r}")
    if r["met"] != fresh["met"]:
        raise _fail(path, f"{where}.met", f"{r['met']!r}, but its goal gives {fresh['met']!r}")
    return r


def load(path: Path) -> dict[str, Any]:
    """Read and check one results file: the layout of record.py, and every stored ratio,
    achieved value and ``met`` equal to what the file's own numbers give."""
    path = Path(path)
    try:
        content = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{path}: cannot be read as JSON ({exc})") from exc
    if not isinstance(content, dict):
        raise ResultsError(f"{path}: expected an object at the top, got "
                           f"{type(content).__name__}")
    if _need(content, "schema", int, path, "") != SCHEMA:
        raise _fail(path, "schema", f"{content['schema']!r}; this reader knows {SCHEMA}")
    _need(content, "benchmark", str, path, "")
    for key in ("date", "started", "finished"):
        v = _need(content, key, str, path, "", nullable=key != "date")
        if v is not None:
            try:
                datetime.fromisoformat(v)
            except ValueError as exc:
                raise _fail(path, key, f"{v!r} is not an ISO date or time") from exc
    _need(content, "machine", dict, path, "")
    _need(content, "provenance", str, path, "", nullable=True)
    for i, s in enumerate(_need(content, "setup", list, path, "")):
        if not isinstance(s, str):
            raise _fail(path, f"setup[{i}]", f"expected str, got {type(s).__name__}")
    for i, c in enumerate(_need(content, "checks", list, path, "")):
        _need(c, "against", str, path, f"checks[{i}]")
        _need(c, "max_difference", (int, float), path, f"checks[{i}]")
        _need(c, "unit", str, path, f"checks[{i}]")
        _need(c, "note", str, path, f"checks[{i}]")
    rows = _need(content, "rows", list, path, "")
    if not rows:
        raise _fail(path, "rows", "empty: a run without rows has nothing to show")
    for i, r in enumerate(rows):
        _check_row(r, path, f"rows[{i}]")
    return content


# --------------------------------------------------------------------------- rendering


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _gsv_cell(r: Mapping[str, Any]) -> str:
    parts = [f"{format_value(g['value'], g['unit'])} {g['label']}".rstrip() for g in r["gsv"]]
    return "; ".join(parts) or "—"


def _peers_cell(r: Mapping[str, Any]) -> str:
    parts = []
    for p in r["peers"]:
        text = f"{p['name']} {format_value(p['value'], p['unit'])}"
        if p["ratio"] is not None:
            text += f" ({format_ratio(p['ratio'])})"
        parts.append(text)
    return "; ".join(parts) or "—"


def _unit_of(r: Mapping[str, Any], c: Mapping[str, Any]) -> str:
    label = c.get("value")
    for g in r["gsv"]:
        if label in (None, g["label"]):
            return str(g["unit"])
    return ""


def goal_text(r: Mapping[str, Any], c: Mapping[str, Any]) -> str:
    """A goal clause as the table states it: ``≤ 0.5× tf2``, ``≥ 20 000/s``, ``fastest``."""
    unit = _unit_of(r, c)
    kind = c["kind"]
    if kind == "at_most":
        text = f"≤ {format_value(c['limit'], unit)}"
    elif kind == "at_least":
        text = f"≥ {format_value(c['limit'], unit)}"
    elif kind == "fraction":
        text = f"≤ {c['at_most']:g}× {c['of']}"
    elif kind == "speedup":
        better = "faster than" if unit == "s" else "better than"
        text = (f"{better} {c['over']}" if c["at_least"] == 1
                else f"≥ {c['at_least']:g}× {better} {c['over']}")
    else:
        text = "fastest"
    if c.get("value") and len(r["gsv"]) > 1:
        text = f"{c['value']}: {text}"
    return text


def _achieved_text(r: Mapping[str, Any], c: Mapping[str, Any]) -> str:
    if c["kind"] in ("at_most", "at_least"):
        return format_value(c["achieved"], _unit_of(r, c))
    return f"{format_ratio(c['achieved'])}×"


def _met_cell(r: Mapping[str, Any]) -> str:
    if r["met"] is None:
        return "—"
    achieved = ", ".join(_achieved_text(r, c) for c in r["goal"])
    return f"{'yes' if r['met'] else 'no'} ({achieved})"


def _case_cell(r: Mapping[str, Any]) -> str:
    return f"{r['case']} (*{r['note']}*)" if r["note"] else str(r["case"])


def table_rows(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The Markdown lines of one table: header, rule, one line per row."""
    lines = ["| " + " | ".join(HEADER) + " |", "| " + " | ".join("---" for _ in HEADER) + " |"]
    for r in rows:
        cells = (_case_cell(r), _gsv_cell(r), _peers_cell(r), goal_text_cell(r), _met_cell(r))
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return lines


def goal_text_cell(r: Mapping[str, Any]) -> str:
    return "; ".join(goal_text(r, c) for c in r["goal"]) or "—"


_STANDARD = ("python", "numpy", "platform", "processor", "cpus", "gsv")


def machine_text(m: Mapping[str, Any]) -> str:
    """``2 CPUs, x86_64 Linux, Python 3.11.7, numpy 2.4.6, gsv 0.1.0`` (and any other package
    the run recorded)."""
    parts = []
    if m.get("cpus"):
        parts.append(f"{m['cpus']} CPUs")
    system = str(m.get("platform", "")).split("-")[0]
    if m.get("processor") or system:
        parts.append(" ".join(str(x) for x in (m.get("processor"), system) if x))
    for key, name in (("python", "Python"), ("numpy", "numpy"), ("gsv", "gsv")):
        if m.get(key):
            parts.append(f"{name} {m[key]}")
    parts += [f"{k} {v}" for k, v in m.items() if k not in _STANDARD]
    return ", ".join(parts)


def when_text(content: Mapping[str, Any]) -> str:
    """``2026-12-16 19:20–19:47 UTC``, or the date alone when the run did not record its
    time."""
    started, finished = content["started"], content["finished"]
    if started is None:
        return f"{content['date']} (time not recorded)"
    a = datetime.fromisoformat(started)
    text = f"{a:%Y-%m-%d %H:%M}"
    if finished is not None:
        b = datetime.fromisoformat(finished)
        if b.date() != a.date():
            text += f" – {b:%Y-%m-%d %H:%M}"
        elif f"{b:%H:%M}" != f"{a:%H:%M}":
            text += f"–{b:%H:%M}"
    return text + " UTC"


def _source_line(name: str, content: Mapping[str, Any]) -> str:
    line = (f"- `benchmarks/results/{name}.json`: {when_text(content)}; "
            f"{machine_text(content['machine'])}")
    if content["setup"]:
        line += f". Setup: {'; '.join(content['setup'])}"
    line += "."
    if content["provenance"]:
        line += f" Provenance: {content['provenance']}."
    return line


def _checks_line(contents: Sequence[Mapping[str, Any]]) -> str | None:
    parts = []
    for content in contents:
        for c in content["checks"]:
            diff = f"{c['max_difference']:.2g}"
            text = f"{c['against']} {diff}{(' ' + c['unit']) if c['unit'] else ''}"
            parts.append(text + (f" ({c['note']})" if c["note"] else ""))
    if not parts:
        return None
    return ("Largest difference from the peer's answers, checked in the same run: "
            + "; ".join(parts) + ".")


def render(table: str, folder: Path = RESULTS) -> str:
    """The Markdown of one of :data:`TABLES`."""
    if table not in TABLES:
        raise KeyError(f"unknown table {table!r}; known: {sorted(TABLES)}")
    return render_runs(TABLES[table], folder)


def render_runs(names: Sequence[str], folder: Path = RESULTS) -> str:
    """One table of the rows of ``folder/<name>.json`` for each of ``names``, after where and
    when each run was made, and followed by the runs' agreement checks."""
    contents = [load(Path(folder) / f"{name}.json") for name in names]
    lines = ["Runs:", ""] if len(names) > 1 else ["Run:", ""]
    lines += [_source_line(n, c) for n, c in zip(names, contents, strict=True)]
    lines.append("")
    lines += table_rows([r for c in contents for r in c["rows"]])
    checks = _checks_line(contents)
    if checks:
        lines += ["", checks]
    return "\n".join(lines) + "\n"


def write_all(out: Path, folder: Path = RESULTS) -> list[Path]:
    """Write ``out/benchmark-tables-<table>.md`` for every table; a file whose text is
    unchanged is not rewritten (Sphinx would otherwise reread the pages that include it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for table in TABLES:
        path = out / f"benchmark-tables-{table}.md"
        text = render(table, folder)
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=RESULTS, help="the results folder")
    ap.add_argument("--write", type=Path, metavar="DIR",
                    help="write DIR/benchmark-tables-<table>.md instead of printing")
    args = ap.parse_args(argv)
    if args.write is not None:
        for path in write_all(args.write, args.results):
            print(path)
        return
    for table in TABLES:
        print(f"## {table}\n")
        print(render(table, args.results))


if __name__ == "__main__":
    main()
