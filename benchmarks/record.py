"""The results file every benchmark writes beside its text output: ``results/<name>.json``.

One file per script (``run.py`` writes ``latest.json``; ``io_spice.py`` writes
``io_spice.json``, and so on), in one layout, read by ``benchmarks/tables.py`` to render the
documentation's tables::

    {
      "schema": 1,
      "benchmark": "io_spice",              # the script's name
      "date": "2026-12-16",                 # UTC
      "started": "2026-12-16T19:20:29+00:00" | null,
      "finished": "..." | null,
      "machine": {"python": ..., "numpy": ..., "platform": ..., "cpus": ..., "gsv": ...},
      "provenance": "..." | null,           # how the file came to be, when not a plain run
      "setup": ["200-byte messages", ...],  # what the run measured, from its parameters
      "rows": [row, ...],
      "checks": [{"against": "jplephem", "max_difference": 0.025, "unit": "m", "note": ""}],
      ...                                   # a script may keep its raw measurements beside
    }

A row is one case: the values gsv measured, the peers measured in the same run, and the goal::

    {
      "case": "10-edge constant chain, repeated query",
      "note": "",
      "gsv": [{"label": "cached", "value": 3.35e-06, "unit": "s"}, ...],
      "peers": [{"name": "tf2", "value": 1.02e-05, "unit": "s", "against": "cached",
                 "ratio": 3.03}, ...],
      "goal": [{"kind": "fraction", "value": "cached", "of": "tf2", "at_most": 0.5,
                "achieved": 0.33, "met": true}],
      "met": true | null                    # null: the row has no goal
    }

Units: ``"s"`` (a time), ``"B"`` (memory), ``"/s"`` (a rate) and ``""`` (a count or a plain
number). A peer's ratio compares it with the gsv value named by ``against`` (same unit) so that
above 1 means gsv does better: peer / gsv for times and memory, gsv / peer for rates.

Goal clauses (a row's goal is met when every clause is); ``value`` names the gsv value tested
(default: the row's first), ``of`` and ``over`` name a peer or another gsv value:

- ``{"kind": "at_most", "limit": x}`` and ``{"kind": "at_least", "limit": x}``: an absolute
  bound in the value's unit; achieved: the value;
- ``{"kind": "fraction", "of": name, "at_most": f}``: the value is at most f times ``of``'s;
  achieved: value / ``of``;
- ``{"kind": "speedup", "over": name, "at_least": k}``: the ratio of ``over`` to the value
  (as for peers: above 1, gsv better) is at least k; achieved: that ratio;
- ``{"kind": "fastest"}``: better than every peer of the value's unit; achieved: the smallest
  of their ratios.

The scripts build rows with :func:`row` and goals with :func:`at_most`, :func:`at_least`,
:func:`fraction`, :func:`speedup` and :func:`fastest`, so ``ratio``, ``achieved`` and ``met`` are
always computed from the numbers, never typed; ``tables.py`` recomputes them and refuses a file
where they disagree.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

SCHEMA = 1
RESULTS = Path(__file__).resolve().parent / "results"
UNITS = ("s", "B", "/s", "")
LOWER_IS_BETTER = {"s": True, "B": True, "/s": False, "": True}
GOAL_KINDS = ("at_most", "at_least", "fraction", "speedup", "fastest")

Row = dict[str, Any]
Clause = dict[str, Any]


class ResultsError(ValueError):
    """A results file (or a row being built) does not follow the layout above."""


def now() -> str:
    """The current UTC time, as the results files record it."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def machine(*distributions: str) -> dict[str, Any]:
    """The machine and the versions that matter to every run, plus those of ``distributions``
    (a peer's or a transport's package, by its name on PyPI)."""
    from importlib.metadata import PackageNotFoundError, version

    import numpy as np

    import gsv

    found = {}
    for name in distributions:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "gsv": gsv.__version__,
        **found,
    }


# --------------------------------------------------------------------------- goal clauses


def at_most(limit: float, value: str | None = None) -> Clause:
    return {"kind": "at_most", "limit": float(limit), "value": value}


def at_least(limit: float, value: str | None = None) -> Clause:
    return {"kind": "at_least", "limit": float(limit), "value": value}


def fraction(of: str, at_most: float, value: str | None = None) -> Clause:
    return {"kind": "fraction", "of": of, "at_most": float(at_most), "value": value}


def speedup(over: str, at_least: float, value: str | None = None) -> Clause:
    return {"kind": "speedup", "over": over, "at_least": float(at_least), "value": value}


def fastest(value: str | None = None) -> Clause:
    return {"kind": "fastest", "value": value}


# --------------------------------------------------------------------------- rows


def ratio(peer: float, ours: float, unit: str) -> float:
    """Above 1: gsv does better (peer / gsv for times and memory, gsv / peer for rates)."""
    return peer / ours if LOWER_IS_BETTER[unit] else ours / peer


def row(case: str, gsv: Sequence[tuple[str, float | None, str]],
        peers: Sequence[tuple[str, float | None, str]] = (), goal: Sequence[Clause] = (),
        note: str = "", against: Mapping[str, str] | None = None) -> Row:
    """One case: ``gsv`` and ``peers`` as (label, value, unit); each peer is compared with the
    first gsv value of its unit, or with the gsv value ``against[peer name]`` names.

    A value of None was not measured in this run (a peer that is not installed, the kernel
    without the compiled core): it is left out and the row's note says so, and so is a goal
    clause that needs it, so that a missing peer neither fails the run nor passes a goal."""
    missing = [label for label, v, _ in (*gsv, *peers) if v is None]
    kept = [c for c in goal if not any(c.get(k) in missing for k in ("value", "of", "over"))]
    notes = [note] if note else []
    if missing:
        notes.append(f"not measured in this run: {', '.join(missing)}")
    if len(kept) < len(goal):
        notes.append("the goal on it is left out")
    r: Row = {
        "case": case,
        "note": "; ".join(notes),
        "gsv": [{"label": label, "value": float(v), "unit": unit}
                for label, v, unit in gsv if v is not None],
        "peers": [],
        "goal": [dict(c) for c in kept],
    }
    for name, v, unit in peers:
        if v is None:
            continue
        ref = (against or {}).get(name) or next(
            (g["label"] for g in r["gsv"] if g["unit"] == unit), None)
        r["peers"].append({"name": name, "value": float(v), "unit": unit, "against": ref,
                           "ratio": None})
    return complete(r, where=f"row {case!r}")


def complete(r: Row, where: str) -> Row:
    """``r`` with its peers' ratios, its clauses' ``achieved`` and ``met`` and its own ``met``
    computed from its values (a copy; ``r`` itself is left as it was)."""
    r = json.loads(json.dumps(r))
    gsv = {g["label"]: g for g in r["gsv"]}
    for p in r["peers"]:
        ref = p["against"]
        if ref is None:
            continue
        if ref not in gsv:
            raise ResultsError(f"{where}: peer {p['name']!r} is compared with gsv value "
                               f"{ref!r}; the row's gsv values are {sorted(gsv)}")
        if gsv[ref]["unit"] != p["unit"]:
            raise ResultsError(f"{where}: peer {p['name']!r} in {p['unit']!r} compared with "
                               f"{ref!r} in {gsv[ref]['unit']!r}")
        p["ratio"] = ratio(p["value"], gsv[ref]["value"], p["unit"])
    met = [_evaluate(c, r, where) for c in r["goal"]]
    r["met"] = all(met) if met else None
    return r


def _named(r: Row, name: str, where: str, clause: Clause) -> dict[str, Any]:
    for g in r["gsv"]:
        if g["label"] == name:
            return dict(g)
    for p in r["peers"]:
        if p["name"] == name:
            return dict(p)
    known = [g["label"] for g in r["gsv"]] + [p["name"] for p in r["peers"]]
    raise ResultsError(f"{where}: goal {clause['kind']!r} names {name!r}, which is neither a "
                       f"gsv value nor a peer of the row; known: {known}")


def _evaluate(c: Clause, r: Row, where: str) -> bool:
    """Set ``c['achieved']`` and ``c['met']``; return ``c['met']``."""
    kind = c.get("kind")
    if kind not in GOAL_KINDS:
        raise ResultsError(f"{where}: goal kind {kind!r}; expected one of {GOAL_KINDS}")
    if not r["gsv"]:
        raise ResultsError(f"{where}: a goal needs a gsv value; the row has none")
    ours = _named(r, c["value"], where, c) if c.get("value") else r["gsv"][0]
    v, unit = ours["value"], ours["unit"]
    if kind == "at_most":
        achieved, met = v, v <= c["limit"]
    elif kind == "at_least":
        achieved, met = v, v >= c["limit"]
    elif kind == "fraction":
        ref = _named(r, c["of"], where, c)
        achieved = v / ref["value"]
        met = achieved <= c["at_most"]
    elif kind == "speedup":
        ref = _named(r, c["over"], where, c)
        achieved = ratio(ref["value"], v, unit)
        met = achieved >= c["at_least"]
    else:  # fastest
        ratios = [ratio(p["value"], v, unit) for p in r["peers"] if p["unit"] == unit]
        if not ratios:
            raise ResultsError(f"{where}: goal 'fastest' with no peer in {unit!r}")
        achieved = min(ratios)
        met = achieved > 1.0
    c["achieved"], c["met"] = float(achieved), bool(met)
    return bool(met)


# --------------------------------------------------------------------------- the file


def results(name: str, rows: Iterable[Row], *, started: str | None, machine: dict[str, Any],
            setup: Sequence[str] = (), checks: Sequence[Mapping[str, Any]] = (),
            finished: str | None = None, date: str | None = None,
            provenance: str | None = None, **extra: Any) -> dict[str, Any]:
    """The content of ``results/<name>.json``; ``date`` defaults to ``started``'s day."""
    if date is None:
        if started is None:
            raise ResultsError(f"{name}: a run without a start time needs its date")
        date = datetime.fromisoformat(started).date().isoformat()
    return {
        "schema": SCHEMA,
        "benchmark": name,
        "date": date,
        "started": started,
        "finished": finished,
        "machine": machine,
        "provenance": provenance,
        "setup": list(setup),
        "rows": list(rows),
        "checks": [dict(c) for c in checks],
        **extra,
    }


def check(against: str, max_difference: float, unit: str, note: str = "") -> dict[str, Any]:
    """An agreement check of the run: the largest difference from a peer's answer."""
    return {"against": against, "max_difference": float(max_difference), "unit": unit,
            "note": note}


def write(content: Mapping[str, Any], folder: Path = RESULTS) -> Path:
    """Write ``folder/<benchmark>.json`` (through a temporary file, so a failed run leaves the
    previous results in place); returns its path."""
    path = folder / f"{content['benchmark']}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(content, indent=1, ensure_ascii=False) + "\n")
    tmp.replace(path)
    return path
