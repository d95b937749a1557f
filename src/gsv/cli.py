"""The ``gsv`` command line (an adapter: it imports the library, never the reverse).

    gsv version        the installed version
    gsv types          the relationship types and their operations
    gsv conventions    the fixed conventions (directions, rotations, uncertainty, time)
    gsv brief FILE...  what a data file holds (like SPICE's brief): SPK and CK kernels (bodies
                       or frames, coverage, segment types), CCSDS OEM and AEM (objects, frames,
                       time systems, interpolation, coverage), URDF robots, ROS bags
    gsv check MODEL    check a model file (every problem with file:line:column) and print
                       its state analysis (--json for scripts)
    gsv show MODEL     what a model declares
    gsv query MODEL FROM TO --at TIME   a relationship in a model's graph, its derivations
    gsv draw MODEL -o frames.svg        the frame graph (also .png, .dot), a query highlighted
    gsv plot MODEL FROM TO --start --stop --step -o plot.png   σ and arbitration over time
    gsv budget|fuse MODEL FROM TO --at T, gsv consistency MODEL --at T   analyses at a time
                       (gsv budget ... -o budget.svg also draws the budget as a bar chart)
    gsv run MODEL --deployment NAME     start one deployment of a model (over Zenoh)
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from datetime import datetime, timedelta
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from . import (
    CompositeGSV,
    Gain,
    Link,
    Offset,
    Relationship,
    Transform,
    Traversability,
    __version__,
)
from . import budget as gbudget
from . import io as gio
from . import model as gmodel
from .errors import GSVError, TimeRequiredError

app = typer.Typer(help="Graph State Variables: relationships on graphs of reference points.",
                  no_args_is_help=True, add_completion=False,
                  # a traceback shows no local variables (they may hold a model's data)
                  pretty_exceptions_show_locals=False)
console = Console(width=140)


def _show_version(value: bool) -> None:
    if value:
        console.print(f"gsv {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[bool, typer.Option(
        "--version", callback=_show_version, is_eager=True,
        help="print the installed version and exit")] = False,
) -> None:
    """Graph State Variables: relationships on graphs of reference points."""


def _finite(x: Any) -> Any:
    """``x`` with every NaN or infinite number as None (strict JSON has neither)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def _dumps(obj: Any, **kw: Any) -> str:
    """JSON as RFC 8259 has it: NaN and infinities (an unknown value, a -inf utility) as
    null."""
    import json

    return json.dumps(_finite(obj), allow_nan=False, **kw)


class _Table(Table):
    """A rich table whose title and cells are text, not markup: names such as a GSV's
    "[rf]" in an edge label, or a node "q[x]", are shown as written."""

    def __init__(self, *args: Any, title: str | None = None, **kw: Any) -> None:
        super().__init__(*args, title=None if title is None else escape(title), **kw)

    def add_row(self, *cells: Any, **kw: Any) -> None:
        super().add_row(*(escape(c) if isinstance(c, str) else c for c in cells), **kw)

TYPES: list[tuple[type[Relationship], str, str, str, str]] = [
    (Transform, "6-DOF rigid transform T_A_B (pose of B in A)", "T_A_B @ T_B_C", "closed form",
     "6x6 over (rho, phi), left perturbation"),
    (Offset, "additive scalar V_A_B = value(B) - value(A)", "sum", "negation", "variance"),
    (Gain, "linear gain G_A_B = level(B) / level(A)", "product", "reciprocal",
     "variance of ln(gain), exact"),
    (Link, "connectivity and data rate", "bottleneck (min rate)",
     "itself if symmetric, else unknown", "variance of the rate"),
    (Traversability, "route cost from A to B", "sum", "unknown (direction-dependent)",
     "variance of the cost"),
]


@app.command()
def version() -> None:
    """Print the installed version."""
    console.print(f"gsv {__version__}")


@app.command()
def types(as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """List the built-in relationship types and their operations."""
    _print_rows([("gsv relationship types",
                  ("type", "meaning", "compose (@)", "inverse (.inv())", "uncertainty", "dof"),
                  [(cls.__name__, meaning, comp, inv, unc, str(cls.dof))
                   for cls, meaning, comp, inv, unc in TYPES])], as_json)


@app.command()
def conventions() -> None:
    """Print the fixed conventions."""
    console.print(
        "[bold]Direction[/bold]: an edge A→B holds R_A_B, the state of B relative to A; "
        "R_A_C = R_A_B @ R_B_C, R_B_A = R_A_B.inv(); p_A = T_A_B.apply(p_B).\n"
        "[bold]Rotations[/bold]: quaternions (x, y, z, w), scalar last; SciPy Rotation accepted.\n"
        "[bold]Uncertainty[/bold]: Transform covariance 6x6 over xi = (rho, phi), translation "
        "first, left perturbation T = Exp(xi) T_mean; unknown is a state, never inf.\n"
        "[bold]Time[/bold]: float64 seconds on the graph's clock (space: TDB seconds past J2000), "
        "always passed as t=; an array of times gives one batched value."
    )


class _Bar:
    """A reader's ``progress(done, total)`` as a rich progress bar, shown only once a read has
    taken longer than a second (short reads print nothing), removed when it ends."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.start = time.monotonic()
        self.bar: Progress | None = None
        self.task: Any = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            if time.monotonic() - self.start < 1.0:
                return
            self.bar = Progress(TextColumn(self.what), BarColumn(),
                                TextColumn("{task.percentage:>3.0f}%"), TimeRemainingColumn(),
                                console=console, transient=True)
            self.bar.start()
            self.task = self.bar.add_task(self.what, total=max(total, 1))
        self.bar.update(self.task, completed=done, total=max(total, 1))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


_J2000 = datetime(2000, 1, 1, 12, 0, 0)


def _tdb(t: float) -> str:
    """TDB seconds past J2000 as a calendar date (TDB), or the number where out of range."""
    try:
        return (_J2000 + timedelta(seconds=float(t))).strftime("%Y-%m-%d %H:%M:%S")
    except (OverflowError, ValueError):
        return f"{t:.6g} s"


def _kind(path: Path) -> str:
    if path.is_dir():
        return "bag"
    with path.open("rb") as f:
        head = f.read(4096)
    if head.startswith(b"DAF/SPK"):
        return "spk"
    if head.startswith(b"DAF/CK"):
        return "ck"
    if head.lstrip().startswith(b"KPL/FK"):
        return "fk"
    if b"CCSDS_OEM_VERS" in head or b"<oem" in head:
        return "oem"
    if b"CCSDS_AEM_VERS" in head or b"<aem" in head:
        return "aem"
    if b"<robot" in head or path.suffix == ".urdf":
        return "urdf"
    if path.suffix in (".bag", ".mcap", ".db3") or head.startswith(b"#ROSBAG"):
        return "bag"
    raise gio.FormatError(
        "not a file gsv reads: expected an SPK or CK kernel (DAF), a frame kernel (KPL/FK), a "
        "CCSDS OEM or AEM, a URDF or a ROS bag", path=path)


Rows = tuple[str, tuple[str, ...], Sequence[tuple[str, ...]]]


def _brief_spk(path: Path) -> Rows:
    from gsv.io._spk import _BUILDERS

    def note(kind: int) -> str:
        return "" if kind in _BUILDERS else (
            f"not read: type {kind} (read_spk reads {', '.join(map(str, sorted(_BUILDERS)))}; "
            "unsupported='skip' leaves it out)")

    rows = [(f"{s.target_name} ({s.target})", f"{s.center_name} ({s.center})", s.frame_name,
             str(s.type), _tdb(s.start), _tdb(s.end), note(s.type))
            for s in gio.spk_summary(path)]
    return (f"{path.name}: SPK", ("body", "center", "frame", "type", "start (TDB)",
                                  "end (TDB)", "note"), rows)


def _brief_ck(path: Path, sclk: list[Path] | None = None) -> Rows:
    """A CK's segments; their coverage in TDB where ``sclk`` holds the segment's clock
    (:attr:`gsv.io.CkSegment.clock`), else in ticks."""
    clocks: dict[int, Any] = {}

    def when(sc: int, ticks: float) -> str:
        if sclk and sc not in clocks:
            try:
                clocks[sc] = gio.read_sclk(sclk, sc)
            except gio.FormatError:
                clocks[sc] = None
        clock = clocks.get(sc)
        return f"{ticks:.6g} ticks" if clock is None else _tdb(float(clock.to_et(ticks)))

    from gsv.io._ck import _BUILDERS

    def note(kind: int) -> str:
        return "" if kind in _BUILDERS else (
            f"not read: type {kind} (read_ck reads {', '.join(map(str, sorted(_BUILDERS)))}; "
            "unsupported='skip' leaves it out)")

    rows = [(str(s.instrument), s.reference_name if s.reference_name == str(s.reference)
             else f"{s.reference_name} ({s.reference})", str(s.type),
             "yes" if s.angular_velocity else "no", when(s.clock, s.start),
             when(s.clock, s.end), note(s.type)) for s in gio.ck_summary(path)]
    return (f"{path.name}: CK (coverage in TDB with the spacecraft's SCLK, --sclk; else in "
            "encoded ticks)",
            ("instrument", "reference", "type", "angular velocity", "start", "end", "note"),
            rows)


_FRAME_CLASSES = {1: "inertial", 2: "PCK", 3: "CK", 4: "TK", 5: "dynamic", 6: "switch"}


def _brief_fk(path: Path) -> Rows:
    """Every frame the kernel declares: id, name, class, centre; for TK frames the frame it is
    relative to and the rotation (angle, axis)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from gsv.io._fk import frame_table, tk_rotation
    from gsv.io._textkernel import read_text_kernel

    kernel = read_text_kernel(path)
    rows = []
    for info in frame_table(kernel).values():
        rel = angle_s = axis_s = "-"
        if info.frame_class == 4:
            rel, m = tk_rotation(kernel, info)
            rv = Rotation.from_matrix(m).as_rotvec()
            angle = float(np.degrees(np.linalg.norm(rv)))
            axis = rv / np.linalg.norm(rv) if angle > 0 else np.array([0.0, 0.0, 1.0])
            angle_s, axis_s = f"{angle:.6g}", " ".join(f"{x:.6g}" for x in axis)
        kind = _FRAME_CLASSES.get(info.frame_class, str(info.frame_class))
        if info.frame_class == 3:
            kind += f" (instrument {info.class_id})"
        rows.append((info.name, str(info.id), kind,
                     f"{gio.naif_name(info.center)} ({info.center})", rel, angle_s, axis_s))
    return (f"{path.name}: frame kernel",
            ("frame", "id", "class", "center", "relative to", "rotation (deg)", "about axis"),
            rows)


def _brief_ccsds(path: Path, kind: str) -> Rows:
    import numpy as np

    bar = _Bar(f"reading {path.name}")
    try:
        msg: Any = (gio.read_oem if kind == "oem" else gio.read_aem)(path, progress=bar)
    finally:
        bar.close()
    from gsv.io._ccsds_time import round_trip_epochs

    cols = (("object", "center", "frame", "time system", "interpolation", "states",
             "covariances", "useable from (TDB)", "to (TDB)", "useable (file's time system)")
            if kind == "oem" else
            ("from", "to", "attitude", "time system", "interpolation", "records",
             "useable from (TDB)", "to (TDB)", "useable (file's time system)"))
    rows: list[tuple[str, ...]] = []
    for s in msg.segments:
        m = s.metadata
        interp = " ".join(x for x in (m.get("INTERPOLATION", ""),
                                      m.get("INTERPOLATION_DEGREE", "")) if x)
        ts = m.get("TIME_SYSTEM", "TDB").upper()
        a, b = round_trip_epochs(np.array(s.useable, dtype=float), ts, 3)
        own = f"{a} .. {b} {ts}"
        if kind == "oem":
            rows.append((m.get("OBJECT_NAME", "?"), m.get("CENTER_NAME", "?"),
                         m.get("REF_FRAME", "?"), m.get("TIME_SYSTEM", "?"), interp or "-",
                         str(len(s.times)), str(len(s.covariance_times)),
                         _tdb(s.useable[0]), _tdb(s.useable[1]), own))
        else:
            rows.append((s.frm, s.to, m.get("ATTITUDE_TYPE", "?"), m.get("TIME_SYSTEM", "?"),
                         interp or "-", str(len(s.times)), _tdb(s.useable[0]),
                         _tdb(s.useable[1]), own))
    return (f"{path.name}: CCSDS {kind.upper()} {msg.version}", cols, rows)


def _brief_urdf(path: Path) -> Rows:
    robot = gio.read_urdf(path)
    rows = []
    for j in robot.joints.values():
        lim = j.limit
        limits = "-" if j.type == "fixed" else f"[{lim.lower:.4g}, {lim.upper:.4g}]"
        mimic = "-" if j.mimic is None else (
            f"{j.mimic.multiplier:g} {j.mimic.joint} + {j.mimic.offset:g}")
        rows.append((j.name, j.type, j.parent, j.child, " ".join(f"{x:.3g}" for x in j.axis),
                     limits, mimic))
    return (f"{path.name}: URDF robot {robot.name!r} ({len(robot.joints)} joints)",
            ("joint", "type", "parent", "child", "axis", "limits", "mimic"), rows)


def _brief_bag(path: Path, invalid: Any = "raise") -> Rows:
    bar = _Bar(f"reading {path.name}")
    try:
        g = gio.read_rosbag(path, progress=bar, invalid=invalid)
    finally:
        bar.close()
    rows = []
    for e in g.edges:
        src: Any = e.source
        if e.is_constant:
            what, span, length = "constant (/tf_static)", "all time", "-"
        else:
            what = "sampled (/tf)"
            lo, hi = src.coverage
            # stamps in float seconds since the Unix epoch (~1.7e9, 0.24 us apart): to the
            # millisecond (more digits would be float noise: 1700000049.999000072)
            span, length = f"{lo:.3f} .. {hi:.3f}", f"{hi - lo:.3f}"
        rows.append((e.frm, e.to, what, span, length))
    # the other topics: message types read_rosbag reads only when asked, or not at all
    from gsv.io._rosbag import JOINT_STATE_TYPE, POSE_TYPES, TF_TYPES, bag_topics

    for topic, msgtype, _ in bag_topics(path):
        if msgtype in TF_TYPES:
            continue
        if msgtype in POSE_TYPES or msgtype == JOINT_STATE_TYPE:
            option = "joint_states=" if msgtype == JOINT_STATE_TYPE else "poses="
            what = f"not shown (type {msgtype}; read_rosbag reads it with {option})"
        else:
            what = f"not read (type {msgtype})"
        rows.append((topic, "-", what, "-", "-"))
    return (f"{path.name}: ROS bag, tf tree (other topics: their name, under parent)",
            ("parent", "child", "kind", "coverage (s)", "span (s)"), rows)


def _print_rows(tables: list[Rows], as_json: bool) -> None:
    """Tables as rich tables, or (``--json``) as a list of {title, rows: [{column: cell}]}."""
    if as_json:

        print(_dumps([{"title": title, "rows": [dict(zip(cols, r, strict=True))
                                                     for r in rows]}
                          for title, cols, rows in tables], indent=2))
        return
    for title, cols, rows in tables:
        table = _Table(title=title)
        for col in cols:
            table.add_column(col)
        for r in rows:
            table.add_row(*r)
        console.print(table)


@app.command()
def brief(files: Annotated[list[Path], typer.Argument(exists=True, readable=True,
                                                      help="kernels, CCSDS files, URDFs, bags")],
          as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
          sclk: Annotated[list[Path] | None, typer.Option(
              "--sclk", exists=True, dir_okay=False, readable=True,
              help="SCLK kernel: a CK's coverage in TDB (as ckbrief with its kernels)")] = None,
          skip_invalid: Annotated[bool, typer.Option(
              "--skip-invalid",
              help="ROS bags: drop the transforms tf2 drops (NaN, non-unit quaternion, empty or "
                   "equal frame ids) instead of failing")] = False,
          ) -> None:
    """Summarize data files: SPK/CK/frame kernels, CCSDS OEM/AEM, URDF robots, ROS bags."""
    tables = []
    for path in files:
        try:
            kind = _kind(path)
            if kind == "spk":
                tables.append(_brief_spk(path))
            elif kind == "ck":
                tables.append(_brief_ck(path, sclk))
            elif kind == "fk":
                tables.append(_brief_fk(path))
            elif kind in ("oem", "aem"):
                tables.append(_brief_ccsds(path, kind))
            elif kind == "urdf":
                tables.append(_brief_urdf(path))
            else:
                tables.append(_brief_bag(path, "skip" if skip_invalid else "raise"))
        except (OSError, gio.FormatError) as exc:
            console.print(f"[red]error[/red]: {escape(str(exc))}")
            raise typer.Exit(code=1) from None
    _print_rows(tables, as_json)


def analysis(m: gmodel.Model, sources: dict[str, Any] | None = None) -> dict[str, Any]:
    """The state-analysis report of a checked model (what ``gsv check`` prints): per
    deployment what it estimates and which proxies it needs; per composite its links (nodes
    shared between members), loops (independent cycles: where alternative derivations exist)
    and disconnected parts. ``sources``: the graphs the model's sources were read into (their
    edges are in their files, not in the model)."""
    svs = m.table("state_variables")
    gsvs = {n: dict(g) for n, g in m.table("gsvs").items()}
    for n, graph in (sources or {}).items():
        gsvs[n] = {"edges": [{"from": e.frm, "to": e.to} for e in graph.edges]}
    out: dict[str, Any] = {"model": m.name, "file": m.path, "deployments": {},
                           "composites": {}}
    for d in m.deployments:
        out["deployments"][d] = {
            "estimates": {n: sv.get("estimator", "derived from " + ", ".join(
                sv.get("inputs", []))) for n, sv in svs.items() if sv["deployment"] == d},
            "gsvs": [n for n, g in m.table("gsvs").items() if g["deployment"] == d],
            "composites": [n for n, c in m.table("composites").items()
                           if c["deployment"] == d],
            "proxies": m.proxies_needed(d),
        }
    for name in m.table("composites"):
        members = m.composite_members(name)
        nodes_of = {g: {x for e in gsvs[g].get("edges", []) for x in (e["from"], e["to"])}
                    for g in members}
        shared = sorted({n for g in members for n in nodes_of[g]
                         if sum(n in nodes_of[h] for h in members) > 1})
        parent: dict[str, str] = {}
        n_edges = 0
        for g in members:
            for e in gsvs[g].get("edges", []):
                n_edges += 1
                a, b = _root(parent, e["from"]), _root(parent, e["to"])
                if a != b:
                    parent[a] = b
        nodes = set(parent)
        parts: dict[str, list[str]] = {}
        for x in sorted(nodes):
            parts.setdefault(_root(parent, x), []).append(x)
        out["composites"][name] = {
            "deployment": m.table("composites")[name]["deployment"], "members": members,
            "links": {n: [g for g in members if n in nodes_of[g]] for n in shared},
            "loops": n_edges - len(nodes) + len(parts),
            "parts": sorted(parts.values(), key=len, reverse=True),
        }
    return out


def _load(model: Path) -> gmodel.Model:
    """The checked model; its problems printed and exit code 1 when it has any."""
    try:
        return gmodel.load_model(model)
    except gmodel.ModelError as exc:
        for p in exc.problems:
            console.print(f"[red]{escape(str(p))}[/red]", highlight=False)
        raise typer.Exit(code=1) from None


def _built(m: gmodel.Model, deployment: str | None = None, dep: Any = None) -> gmodel.Built:
    """``m`` built in one process, or for ``deployment`` with the Deployment ``dep`` (exit
    code 1 with the problems if it cannot be); a source that takes longer than a second to
    read shows a progress bar."""
    bars: dict[str, _Bar] = {}

    def progress(source: str, done: int, total: int) -> None:
        if source not in bars:
            bars[source] = _Bar(f"reading {source}")
        bars[source](done, total)

    try:
        return m.build(deployment, with_deployment=dep, progress=progress)
    except gmodel.ModelError as exc:
        for p in exc.problems:
            console.print(f"[red]{escape(str(p))}[/red]", highlight=False)
        raise typer.Exit(code=1) from None
    except GSVError as exc:  # what the checks could not foresee still gets gsv's message
        _failed(exc)
    finally:
        for bar in bars.values():
            bar.close()


def _pick(built: gmodel.Built, graph: str | None, *, composites_only: bool = False
          ) -> tuple[Any, str]:
    """The graph named ``graph`` (default: the only composite); exit code 2 for a bad name."""
    graphs = dict(built.composites) if composites_only else {**built.gsvs, **built.composites}
    if graph is None:
        if len(built.composites) != 1:
            console.print("[red]error[/red]: name the graph with --graph; "
                          f"{escape(_graph_names(built, composites_only))}")
            raise typer.Exit(code=2)
        graph = next(iter(built.composites))
    if graph not in graphs:
        console.print(f"[red]error[/red]: no graph {escape(repr(graph))}; "
                      f"{escape(_graph_names(built, composites_only))}")
        raise typer.Exit(code=2)
    return graphs[graph], graph


def _graph_names(built: gmodel.Built, composites_only: bool) -> str:
    """What --graph may name: the model's composites (and GSVs)."""
    out = f"composites: {', '.join(sorted(built.composites)) or 'none'}"
    if not composites_only:
        out += f"; GSVs: {', '.join(sorted(built.gsvs)) or 'none'}"
    return out


#: the MODEL argument of every model command
_MODEL = Annotated[Path, typer.Argument(exists=True, dir_okay=False, readable=True,
                                        help="the model file (TOML)")]


def _model_graph(model: Path, graph: str | None) -> tuple[Any, str]:
    """The model built in one process, and its graph ``graph`` (see :func:`_pick`)."""
    return _pick(_built(_load(model)), graph)


@app.command()
def show(
    model: _MODEL,
    as_json: Annotated[bool, typer.Option("--json", help="print the model as JSON")] = False,
) -> None:
    """Print what a model declares: state variables (type, deployment, estimator), constants
    (their values), sources, GSVs with their edges, composites."""

    m = _load(model)
    if as_json:
        print(_dumps(m.data, indent=2))
        return
    console.print(f"[bold]{escape(str(m.name))}[/bold] ({escape(str(model))})")
    svs = _Table(title="state variables")
    for col in ("name", "type", "deployment", "estimator", "interpolation", "window (s)"):
        svs.add_column(col)
    for name, sv in m.table("state_variables").items():
        svs.add_row(name, sv["type"], sv["deployment"],
                    sv.get("estimator", f"derived by {sv.get('function')}"),
                    str(sv.get("interpolation", "default")), str(sv.get("window", "-")))
    console.print(svs)
    consts = _Table(title="constants")
    for col in ("name", "type", "value"):
        consts.add_column(col)
    for name, value in m.constants.items():
        consts.add_row(name, type(value).__name__, repr(value))
    console.print(consts)
    for name, src in m.table("sources").items():
        where = src.get("path") or ", ".join(src.get("paths", []))
        console.print(f"source [bold]{escape(str(name))}[/bold]: "
                      f"{escape(str(src['reader']))} {escape(str(where))}", highlight=False)
    for name, g in m.table("gsvs").items():
        table = _Table(title=f"GSV {name} ({g['type']}, deployment {g['deployment']}"
                      + (f", estimator {g['estimator']})" if "estimator" in g else ")"))
        for col in ("from", "to", "source", "name"):
            table.add_column(col)
        for e in g.get("edges", []):
            held = (f"state variable {e['state_variable']}" if "state_variable" in e
                    else f"constant {e['constant']}")
            table.add_row(e["from"], e["to"], held, str(e.get("name", "")))
        console.print(table)
    for name, c in m.table("composites").items():
        console.print(f"composite [bold]{escape(str(name))}[/bold] in "
                      f"{escape(str(c['deployment']))}: {escape(', '.join(c['members']))}",
                      highlight=False)


def _root(parent: dict[str, str], x: str) -> str:
    """Union-find: the representative of ``x``'s set (path halving)."""
    while parent.setdefault(x, x) != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@app.command()
def check(
    model: _MODEL,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
) -> None:
    """Check a model file and print its state analysis: per deployment what it estimates and
    which proxies it needs; per composite the nodes linking its members, its loops (where
    alternative derivations exist) and disconnected parts. Exit code 1 when the model has
    problems (each printed as file:line:column), 2 for bad usage."""

    try:
        m = gmodel.load_model(model)
    except gmodel.ModelError as exc:
        if as_json:
            print(_dumps({"problems": [vars(p) for p in exc.problems]}, indent=2))
        else:
            for p in exc.problems:
                console.print(f"[red]{p.file}:{p.line}:{p.column}[/red]: {escape(p.message)}",
                              highlight=False)
            console.print(f"{len(exc.problems)} problem(s)")
        raise typer.Exit(code=1) from None
    used = {x for c in m.table("composites") for x in m.composite_members(c)}
    read = [n for n in m.table("sources") if n in used]
    # built, as every other command builds it: what only building finds (a dependency's joint
    # covariance that is not positive semi-definite) fails the check too; and the sources'
    # edges are in their files
    built = _built(m)
    report = analysis(m, {n: built.gsvs[n] for n in read} if built else None)
    if as_json:
        print(_dumps(report, indent=2))
        return
    console.print(f"[bold]{escape(str(m.name))}[/bold] ({escape(str(model))}): "
                  f"{len(m.deployments)} deployments, "
                  f"{len(m.table('state_variables'))} state variables, "
                  f"{len(m.table('gsvs'))} GSVs, {len(m.table('composites'))} composites; "
                  "no problems")
    table = _Table(title="deployments")
    for col in ("deployment", "estimates (estimator)", "basis GSVs", "composites",
                "proxy GSVs it needs (from)"):
        table.add_column(col)
    for d, r in report["deployments"].items():
        table.add_row(d, "\n".join(f"{n} ({e})" for n, e in r["estimates"].items()) or "-",
                      ", ".join(r["gsvs"]) or "-", ", ".join(r["composites"]) or "-",
                      ", ".join(f"{g} ({s})" for g, s in r["proxies"].items()) or "-")
    console.print(table)
    for name, c in report["composites"].items():
        links = "; ".join(f"{n} ({', '.join(gs)})" for n, gs in c["links"].items()) or "none"
        console.print(f"composite [bold]{escape(str(name))}[/bold] in "
                      f"{escape(str(c['deployment']))}: members "
                      f"{escape(', '.join(c['members']))}; links {escape(links)}; "
                      f"{c['loops']} loop(s) (alternative derivations); "
                      f"{len(c['parts'])} connected part(s)"
                      + ("" if len(c["parts"]) == 1 else ": " + " | ".join(
                          ", ".join(p) for p in c["parts"])), highlight=False)


_TIME_HELP = "seconds, or an ISO date: UTC, or TDB ('2001-06-21T12:00:00 TDB')"


def _time(text: str) -> float:
    """A query time: seconds on the graph's clock (a number), or an ISO-8601 date, UTC or
    ``... TDB`` (converted to TDB seconds past J2000, as SPICE's str2et)."""
    try:
        return float(text)
    except ValueError:
        pass
    from . import time as gtime

    try:
        return float(gtime.from_iso(text))
    except (ValueError, TypeError) as exc:
        raise typer.BadParameter(f"{text!r} is neither seconds nor an ISO date, UTC "
                                 f"(2001-06-21T12:00:00) or TDB (2001-06-21T12:01:04.184 "
                                 f"TDB): {exc}") from None


@app.command()
def query(
    model: _MODEL,
    frm: Annotated[str, typer.Argument(metavar="FROM", help="the node the answer is from")],
    to: Annotated[str, typer.Argument(metavar="TO", help="the node whose state it is")],
    at: Annotated[str | None, typer.Option(
        "--at", help=_TIME_HELP)] = None,
    graph: Annotated[str | None, typer.Option(
        "--graph", help="the composite, GSV or source to ask (default: the only composite)")
    ] = None,
    n: Annotated[int, typer.Option("--n", min=1, help="how many derivations, best first")] = 1,
    explain: Annotated[bool, typer.Option("--explain", help="show every hop")] = False,
    policy: Annotated[str | None, typer.Option(
        "--policy", help="a named arbitration policy of the model (\\[policies.NAME])")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """The relationship FROM -> TO in a model's graph at a time: value, position and
    attitude sigma (the true ones: position_std, not rho), velocity, and the derivations
    ranked with their utility (--n), hop by hop (--explain)."""

    import numpy as np

    m = _load(model)
    if policy is not None and policy not in m.policies:
        # an option's value, not a place in the file
        raise typer.BadParameter(
            f"{model} has no policy {policy!r}; its policies: "
            f"{', '.join(map(repr, sorted(m.policies))) or 'none (no [policies.NAME] table)'}",
            param_hint="--policy")
    built = _built(m)
    g, graph = _pick(built, graph)
    hints = m.policy(policy, built)  # a policy's GSV names stand for the GSVs (not nodes)
    t = None if at is None else _time(at)
    try:
        ds = g.derivations(frm, to, t=t, n=n, **hints)
    except GSVError as exc:
        _failed(exc)
    rows = []
    for rank, d in enumerate(ds, start=1):
        v = d.value
        row: dict[str, Any] = {"rank": rank, "path": list(d.path), "utility": float(d.utility)}
        if isinstance(v, Transform):
            row["translation_m"] = np.asarray(v.translation).tolist()
            row["quaternion_xyzw"] = v.rotation.as_quat().tolist()
            if v.has_covariance:
                row["position_sigma_m"] = float(np.sqrt(np.trace(v.position_covariance())))
                row["attitude_sigma_deg"] = float(np.degrees(np.sqrt(np.trace(
                    np.asarray(v.covariance)[3:, 3:]))))
            if v.has_derivative:
                row["velocity_m_s"] = np.asarray(v.velocity).tolist()
        elif isinstance(v, Gain):
            row["db"] = float(np.asarray(v.db).reshape(-1)[0])
            row["sigma_db"] = float(np.asarray(v.db_std).reshape(-1)[0])
        else:  # Offset, Link (rate), Traversability (cost)
            row["value"] = float(np.asarray(v.params).reshape(-1)[0])
            row["sigma"] = float(np.sqrt(np.asarray(v.covariance).reshape(-1)[0])) \
                if v.has_covariance else 0.0
        if explain:
            row["hops"] = [repr(h) for h in d.hops]
        row["_via"] = ", ".join(repr(h) for h in d.hops)
        rows.append(row)
    # paths through the same nodes (parallel edges: two navigators of one frame pair) are told
    # apart by their hops
    same: dict[tuple[str, ...], int] = {}
    for row in rows:
        same[tuple(row["path"])] = same.get(tuple(row["path"]), 0) + 1
    for row in rows:
        via = row.pop("_via")
        row["shown"] = " → ".join(row["path"]) + (
            f" via {via}" if same[tuple(row["path"])] > 1 else "")
    if as_json:
        print(_dumps({"graph": graph, "from": frm, "to": to, "t": t,
                      "derivations": [{k: v for k, v in r.items() if k != "shown"}
                                      for r in rows]}, indent=2))
        return
    table = _Table(title=f"{frm} → {to} in {graph}" + ("" if t is None else f" at t = {t!r} s"))
    rt = g.relation_type
    unit = {"Offset": "", "Link": " (bit/s)", "Traversability": " (cost)"}.get(rt.__name__, "")
    moving = any("velocity_m_s" in row for row in rows)  # edges with rates (SPK, CK, ...)
    cols = ((("translation (m)", "roll, pitch, yaw (°)", "σ position (m)", "σ attitude (°)")
             + (("velocity (m/s)",) if moving else ())) if rt is Transform
            else ("gain (dB)", "σ (dB)") if rt is Gain else (f"value{unit}", "σ"))
    for col in ("rank", "path", *cols, "utility"):
        table.add_column(col)
    for row in rows:
        if rt is Transform:
            # the attitude itself (extrinsic x-y-z angles: roll, pitch, yaw), not only its σ
            from scipy.spatial.transform import Rotation

            rpy, locked = None, False
            if "quaternion_xyzw" in row:
                # at pitch +-90 deg roll and yaw are one angle: SciPy warns and sets yaw to 0;
                # the table says so instead of a UserWarning on stderr
                with warnings.catch_warnings(record=True) as said:
                    warnings.simplefilter("always")
                    rpy = Rotation.from_quat(row["quaternion_xyzw"]).as_euler(
                        "xyz", degrees=True)
                locked = any("Gimbal lock" in str(w.message) for w in said)
            cells = [np.array2string(np.asarray(row["translation_m"]), precision=6),
                     "-" if rpy is None else np.array2string(rpy, precision=4)
                     + (" (gimbal lock: yaw 0, roll holds both)" if locked else ""),
                     f"{row['position_sigma_m']:.6g}" if "position_sigma_m" in row else "0",
                     f"{row['attitude_sigma_deg']:.6g}" if "attitude_sigma_deg" in row else "0"]
            if moving:
                cells.append(np.array2string(np.asarray(row["velocity_m_s"]), precision=6)
                             if "velocity_m_s" in row else "-")
        elif rt is Gain:
            cells = [f"{row['db']:.6g}", f"{row['sigma_db']:.6g}"]
        else:
            cells = [f"{row['value']:.6g}", f"{row['sigma']:.6g}"]
        table.add_row(str(row["rank"]), row["shown"], *cells, f"{row['utility']:.6g}")
    console.print(table)
    if explain:
        for row in rows:
            console.print(f"{row['rank']}: " + "  ".join(row["hops"]), highlight=False,
                          markup=False)  # hop labels name GSVs in brackets: "[rf]"


@app.command()
def draw(
    model: _MODEL,
    output: Annotated[Path, typer.Option("-o", "--output",
                                         help="frames.svg, frames.png or frames.dot")],
    graph: Annotated[str | None, typer.Option(
        "--graph", help="the composite or GSV to draw (default: the only composite; a model "
        "without composites: every GSV)")] = None,
    highlight: Annotated[tuple[str, str] | None, typer.Option(
        "--query", help="FROM TO: highlight the derivation chosen for it")] = None,
    at: Annotated[str | None, typer.Option("--at", help="the query's time")] = None,
    engine: Annotated[str, typer.Option(
        "--engine", help="auto (Graphviz's dot if installed, else matplotlib), dot, "
        "matplotlib")] = "auto",
) -> None:
    """Draw a model's frame graph (tf2's view_frames): nodes grouped by GSV and deployment,
    links between GSVs marked, edges labelled by source and GSV, a query's chosen derivation
    highlighted. DOT always; SVG and PNG without system packages (matplotlib)."""
    from . import draw as gdraw

    if engine not in ("auto", "dot", "matplotlib"):
        raise typer.BadParameter(f"--engine is auto, dot or matplotlib; got {engine!r}")
    m = _load(model)
    built = _built(m)
    asked: Any
    if graph is None and not built.composites:
        # every GSV of the model (a query through them all: one composite of them)
        name: str | None = None
        asked = (next(iter(built.gsvs.values())) if len(built.gsvs) == 1 else
                 CompositeGSV(f"{m.name}: all GSVs", list(built.gsvs.values())))
    else:
        asked, name = _pick(built, graph)
    chosen = None
    if highlight is not None:
        try:
            chosen = asked.derivations(
                highlight[0], highlight[1], t=None if at is None else _time(at), n=1)[0]
        except GSVError as exc:
            _failed(exc)
    try:
        pic = gdraw.model_picture(m, built, name, highlight=chosen)
    except GSVError as exc:  # a source (not a GSV of the model) named by --graph
        console.print(f"[red]error[/red]: {escape(str(exc))}")
        raise typer.Exit(code=2) from None
    try:
        gdraw.write(pic, output, engine="matplotlib" if engine == "matplotlib" else engine)
    except (ValueError, FileNotFoundError) as exc:
        console.print(f"[red]error[/red]: {escape(str(exc))}")
        raise typer.Exit(code=2) from None
    console.print(f"wrote {escape(str(output))} ({len(pic.nodes)} nodes, {len(pic.edges)} edges)")


@app.command()
def plot(
    model: _MODEL,
    frm: Annotated[str, typer.Argument(metavar="FROM")],
    to: Annotated[str, typer.Argument(metavar="TO")],
    start: Annotated[str, typer.Option("--start", help=_TIME_HELP)],
    stop: Annotated[str, typer.Option("--stop", help=_TIME_HELP)],
    step: Annotated[float, typer.Option("--step", help="seconds between samples")],
    output: Annotated[Path, typer.Option("-o", "--output", help="plot.png or plot.svg")],
    graph: Annotated[str | None, typer.Option("--graph", help="the composite to ask")] = None,
    n: Annotated[int, typer.Option("--n", min=1, help="derivations considered")] = 5,
) -> None:
    """Plot FROM -> TO over time: the position and attitude σ of each derivation, and which
    one arbitration (the default utility, per time) chooses at each time: the paper's rover
    arm switching from the arm chain to the proximity sensor as it approaches."""
    import numpy as np

    from . import draw as gdraw

    t0, t1 = _time(start), _time(stop)
    if not step > 0 or not t1 >= t0 or (t1 - t0) / step > 1e6:
        raise typer.BadParameter("--start <= --stop and --step > 0, at most 1e6 steps")
    tt = np.arange(t0, t1 + step / 2, step)
    g, graph = _model_graph(model, graph)
    try:
        a = gdraw.arbitration(g, frm, to, tt, n=n)
    except GSVError as exc:
        _failed(exc)
    try:
        gdraw.over_time(a.times, a.labels, a.sigma, a.chosen, output,
                        title=f"{frm} → {to} in {graph}", attitude=a.attitude,
                        quantity=a.quantity, unit=a.unit)
    except (ValueError, OSError) as exc:  # a suffix other than .png/.svg, an unwritable path
        console.print(f"[red]error[/red]: {escape(str(exc))}")
        raise typer.Exit(code=2) from None
    console.print(f"wrote {escape(str(output))}: {len(tt)} times, {len(a.labels)} derivations, "
                  f"{a.switches} switch(es) of the chosen one")
    if a.unanswered:
        console.print(f"[yellow]note[/yellow]: no derivation has data at {a.unanswered} of the "
                      f"{len(tt)} times (the curves stop there)")


def _failed(exc: GSVError) -> NoReturn:
    """A query that failed for a reason gsv names: say it, exit code 1."""
    hint = " (on the command line: --at)" if isinstance(exc, TimeRequiredError) else ""
    console.print(f"[red]{type(exc).__name__}[/red]: {escape(str(exc))}{hint}",
                  highlight=False)
    raise typer.Exit(code=1) from None


_AT = Annotated[str | None, typer.Option("--at", help=_TIME_HELP)]
_GRAPH = Annotated[str | None, typer.Option("--graph", help="the composite or GSV to ask")]
_JSON = Annotated[bool, typer.Option("--json", help="print JSON")]


@app.command()
def budget(model: _MODEL, frm: Annotated[str, typer.Argument(metavar="FROM")],
           to: Annotated[str, typer.Argument(metavar="TO")], at: _AT = None,
           graph: _GRAPH = None, as_json: _JSON = False,
           output: Annotated[Path | None, typer.Option(
               "-o", "--output", help="also draw it as a bar chart: budget.svg or budget.png")
           ] = None) -> None:
    """The uncertainty budget of the chosen derivation of FROM -> TO: one term per edge and
    per dependency, largest first, adding up to the derived covariance; -o draws it as a bar
    chart (each term's share of the derived variance)."""

    from . import draw as gdraw

    if output is not None and output.suffix.lower() not in (".svg", ".png"):
        raise typer.BadParameter(f"--output is a .svg or .png file; got {output.name!r}")
    g, graph = _model_graph(model, graph)
    try:
        d = g.derivations(frm, to, t=None if at is None else _time(at), n=1)[0]
        b = gbudget(d)
    except GSVError as exc:
        _failed(exc)
    if output is not None:
        when = "" if at is None else f" at t = {at}"
        try:
            gdraw.budget_chart(b, output, title=f"{frm} → {to} in {graph}{when}: "
                               f"{' → '.join(d.path)}")
        except OSError as exc:
            console.print(f"[red]error[/red]: cannot write {escape(str(output))}: "
                          f"{escape(str(exc))}")
            raise typer.Exit(code=2) from None
    if as_json:
        print(_dumps({"path": list(d.path), "terms": [
            {"label": t.label, "kind": t.kind, "trace": float(t.trace),
             "fraction": float(t.fraction)} for t in b.terms]}, indent=2))
        return
    console.print(str(b), highlight=False, markup=False)  # "[rf]" is a GSV, not a style
    if output is not None:
        console.print(f"wrote {escape(str(output))} ({len(b.terms)} terms)", highlight=False)


@app.command()
def fuse(model: _MODEL, frm: Annotated[str, typer.Argument(metavar="FROM")],
         to: Annotated[str, typer.Argument(metavar="TO")], at: _AT = None, graph: _GRAPH = None,
         as_json: _JSON = False) -> None:
    """The best linear unbiased estimate of FROM -> TO from all its derivations, shared edges
    and dependencies accounted for."""

    import numpy as np

    g, _ = _model_graph(model, graph)
    try:
        f = g.fuse(frm, to, t=None if at is None else _time(at))
    except GSVError as exc:
        _failed(exc)
    if as_json:
        v = f.value
        out: dict[str, Any] = {"derivations": [list(d.path) for d in f.derivations],
                               "value": repr(v) if v.shape == () else None,
                               "params": np.asarray(v.params).tolist(),
                               "covariance": np.asarray(v.covariance).tolist(),
                               "chi2": np.asarray(f.chi2).tolist(), "dof": f.dof,
                               "p_value": np.asarray(f.p_value).tolist()}
        print(_dumps(out, indent=2))
        return
    console.print(str(f), highlight=False, markup=False)


@app.command()
def consistency(model: _MODEL, at: _AT = None, graph: _GRAPH = None,
                alpha: Annotated[float, typer.Option("--alpha", help="the test's level")] = 0.01,
                as_json: _JSON = False) -> None:
    """Check every independent loop of a model's graph (do its derivations agree within
    their uncertainty?) and rank suspect edges. Exit code 1 when a loop is inconsistent."""

    g, _ = _model_graph(model, graph)
    try:
        r = g.consistency_report(t=None if at is None else _time(at), alpha=alpha)
    except GSVError as exc:
        _failed(exc)
    bad = [c for c in r.cycles if float(c.p_value) < alpha]
    if as_json:
        print(_dumps({"alpha": alpha, "cycles": [
            {"path": [h.start for h in c.hops] + [c.hops[-1].end], "p_value": float(c.p_value),
             "dof": c.dof} for c in r.cycles],
            "suspects": [{"edge": e.label(), "explained": float(x)} for e, x in r.suspects]},
            indent=2))
    else:
        console.print(str(r), highlight=False, markup=False)
    if bad:
        raise typer.Exit(code=1)


@app.command()
def run(
    model: _MODEL,
    deployment: Annotated[str, typer.Option("--deployment", "-d",
                                            help="the deployment to start")],
    seconds: Annotated[float | None, typer.Option(
        "--seconds", help="stop after this long (default: until interrupted)")] = None,
    store: Annotated[Path | None, typer.Option(
        "--store", help="its SQLite store (default: the model's, or NAME.db beside it)")] = None,
) -> None:
    """Start deployment NAME of a model: its basis state variables (with the model's samples,
    or restored from its store), its GSVs published to the deployments whose composites hold
    them, proxy GSVs of the others', over Zenoh on the endpoints the model gives it
    (``listen``, ``connect``). Prints what it holds every second."""
    import time as _t

    from .deploy import ZenohTransport

    if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
        console.print(f"[red]error[/red]: --seconds is a finite number of seconds >= 0; got "
                      f"{seconds!r}")
        raise typer.Exit(code=2)
    m = _load(model)
    if deployment not in m.table("deployments"):
        console.print(f"[red]error[/red]: no deployment {escape(repr(deployment))}; the model "
                      f"has {escape(', '.join(m.deployments))}")
        raise typer.Exit(code=2)
    spec = m.table("deployments")[deployment]
    here = Path(m.path).resolve().parent
    path = store or here / spec.get("store", f"{deployment}.db")
    from . import Deployment

    try:
        transport = ZenohTransport(listen=spec.get("listen", []),
                                   connect=spec.get("connect", []))
    except GSVError as exc:  # a bad endpoint: gsv's message, no traceback
        _failed(exc)
    try:
        dep = Deployment(deployment, transport, store=path)
    except GSVError as exc:  # a store that cannot be opened (or is in use)
        transport.close()
        _failed(exc)
    try:
        built = _built(m, deployment, dep)
        told = (f"estimates {', '.join(built.state_variables) or 'nothing'}; GSVs "
                f"{', '.join(built.gsvs) or 'none'}; composites "
                f"{', '.join(built.composites) or 'none'}; store {path}")
        console.print(f"deployment [bold]{escape(str(deployment))}[/bold] of "
                      f"{escape(str(m.name))}: {escape(told)}", highlight=False)
        others = [d for d in m.deployments if d != deployment]
        if others and not spec.get("listen") and not spec.get("connect"):
            note = (f"the model gives deployment {deployment!r} neither 'listen' nor 'connect' "
                    f"endpoints, so it reaches none of {', '.join(others)} (multicast scouting "
                    'is off): add e.g. listen = ["tcp/127.0.0.1:7447"] to one deployment and '
                    'connect = ["tcp/127.0.0.1:7447"] to the others')
            console.print(f"[yellow]note[/yellow]: {escape(note)}", highlight=False)
        end = None if seconds is None else _t.monotonic() + seconds
        while end is None or _t.monotonic() < end:
            _t.sleep(1.0 if end is None else max(0.0, min(1.0, end - _t.monotonic())))
            held = ", ".join(f"{n} {p.received}" for n, p in sorted(dep.proxies.items()))
            console.print(f"{deployment}: proxies {held or 'none'}; rejected "
                          f"{sum(v for k, v in dep.stats.items() if k.startswith('rejected'))}",
                          highlight=False, markup=False)
    except KeyboardInterrupt:  # pragma: no cover - interactive
        pass
    finally:
        dep.close()


def main() -> None:
    """The ``gsv`` command: a command that needs an extra not installed says which (one line,
    exit code 2), not a traceback."""
    try:
        app()
    except ModuleNotFoundError as exc:
        hint = str(exc) if "pip install" in str(exc) else (
            f"{exc}; install the extra that provides it: pip install "
            "'graph-state-variables[io,deploy,pictures,time]'")
        console.print(f"[red]error[/red]: {escape(hint)}", highlight=False)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
