"""The ``gsv`` command line (an adapter: it imports the library, never the reverse).

    gsv version        the installed version
    gsv types          the relationship types and their operations
    gsv conventions    the fixed conventions (directions, rotations, uncertainty, time)
    gsv brief FILE...  what a data file holds (like SPICE's brief): SPK and CK kernels (bodies
                       or frames, coverage, segment types), CCSDS OEM and AEM (objects, frames,
                       time systems, interpolation, coverage), URDF robots, ROS bags
"""

from __future__ import annotations

import time
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from . import Gain, Link, Offset, Relationship, Transform, Traversability, __version__
from . import io as gio

app = typer.Typer(help="Graph State Variables: relationships on graphs of reference points.",
                  no_args_is_help=True, add_completion=False)
console = Console(width=140)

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
def types() -> None:
    """List the built-in relationship types and their operations."""
    table = Table(title="gsv relationship types")
    for col in ("type", "meaning", "compose (@)", "inverse (.inv())", "uncertainty", "dof"):
        table.add_column(col)
    for cls, meaning, comp, inv, unc in TYPES:
        table.add_row(cls.__name__, meaning, comp, inv, unc, str(cls.dof))
    console.print(table)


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
    if b"CCSDS_OEM_VERS" in head or b"<oem" in head:
        return "oem"
    if b"CCSDS_AEM_VERS" in head or b"<aem" in head:
        return "aem"
    if b"<robot" in head or path.suffix == ".urdf":
        return "urdf"
    if path.suffix in (".bag", ".mcap", ".db3") or head.startswith(b"#ROSBAG"):
        return "bag"
    raise gio.FormatError(
        "not a file gsv reads: expected an SPK or CK kernel (DAF), a CCSDS OEM or AEM, a URDF "
        "or a ROS bag", path=path)


def _brief_spk(path: Path) -> None:
    table = Table(title=f"{path.name}: SPK")
    for col in ("body", "center", "frame", "type", "start (TDB)", "end (TDB)"):
        table.add_column(col)
    for s in gio.spk_summary(path):
        table.add_row(f"{s.target_name} ({s.target})", f"{s.center_name} ({s.center})",
                      s.frame_name, str(s.type), _tdb(s.start), _tdb(s.end))
    console.print(table)


def _brief_ck(path: Path) -> None:
    table = Table(title=f"{path.name}: CK (coverage in encoded SCLK ticks)")
    for col in ("instrument", "reference", "type", "angular velocity", "start", "end"):
        table.add_column(col)
    for s in gio.ck_summary(path):
        table.add_row(str(s.instrument), str(s.reference), str(s.type),
                      "yes" if s.angular_velocity else "no", f"{s.start:.6g}", f"{s.end:.6g}")
    console.print(table)


def _brief_ccsds(path: Path, kind: str) -> None:
    bar = _Bar(f"reading {path.name}")
    try:
        msg: Any = (gio.read_oem if kind == "oem" else gio.read_aem)(path, progress=bar)
    finally:
        bar.close()
    table = Table(title=f"{path.name}: CCSDS {kind.upper()} {msg.version}")
    cols = (("object", "center", "frame", "time system", "interpolation", "states",
             "covariances", "useable from (TDB)", "to (TDB)") if kind == "oem" else
            ("from", "to", "attitude", "time system", "interpolation", "records",
             "useable from (TDB)", "to (TDB)"))
    for col in cols:
        table.add_column(col)
    for s in msg.segments:
        m = s.metadata
        interp = " ".join(x for x in (m.get("INTERPOLATION", ""),
                                      m.get("INTERPOLATION_DEGREE", "")) if x)
        if kind == "oem":
            table.add_row(m.get("OBJECT_NAME", "?"), m.get("CENTER_NAME", "?"),
                          m.get("REF_FRAME", "?"), m.get("TIME_SYSTEM", "?"), interp or "-",
                          str(len(s.times)), str(len(s.covariance_times)),
                          _tdb(s.useable[0]), _tdb(s.useable[1]))
        else:
            table.add_row(s.frm, s.to, m.get("ATTITUDE_TYPE", "?"), m.get("TIME_SYSTEM", "?"),
                          interp or "-", str(len(s.times)), _tdb(s.useable[0]),
                          _tdb(s.useable[1]))
    console.print(table)


def _brief_urdf(path: Path) -> None:
    robot = gio.read_urdf(path)
    table = Table(title=f"{path.name}: URDF robot {robot.name!r} ({len(robot.joints)} joints)")
    for col in ("joint", "type", "parent", "child", "axis", "limits", "mimic"):
        table.add_column(col)
    for j in robot.joints.values():
        lim = j.limit
        limits = "-" if j.type == "fixed" else f"[{lim.lower:.4g}, {lim.upper:.4g}]"
        mimic = "-" if j.mimic is None else (
            f"{j.mimic.multiplier:g} {j.mimic.joint} + {j.mimic.offset:g}")
        table.add_row(j.name, j.type, j.parent, j.child,
                      " ".join(f"{x:.3g}" for x in j.axis), limits, mimic)
    console.print(table)


def _brief_bag(path: Path) -> None:
    bar = _Bar(f"reading {path.name}")
    try:
        g = gio.read_rosbag(path, progress=bar)
    finally:
        bar.close()
    table = Table(title=f"{path.name}: ROS bag, tf tree")
    for col in ("parent", "child", "kind", "coverage (s)"):
        table.add_column(col)
    for e in g.edges:
        src: Any = e.source
        if e.is_constant:
            what, span = "constant (/tf_static)", "all time"
        else:
            what = "sampled (/tf)"
            lo, hi = src.coverage
            span = f"{lo:.9g} .. {hi:.9g}"
        table.add_row(e.frm, e.to, what, span)
    console.print(table)


@app.command()
def brief(files: list[Path]) -> None:
    """Summarize data files: SPK/CK kernels, CCSDS OEM/AEM, URDF robots, ROS bags."""
    for path in files:
        try:
            kind = _kind(path)
            if kind == "spk":
                _brief_spk(path)
            elif kind == "ck":
                _brief_ck(path)
            elif kind in ("oem", "aem"):
                _brief_ccsds(path, kind)
            elif kind == "urdf":
                _brief_urdf(path)
            else:
                _brief_bag(path)
        except (OSError, gio.FormatError) as exc:
            console.print(f"[red]error[/red]: {exc}")
            raise typer.Exit(code=1) from None


def main() -> None:
    app()


if __name__ == "__main__":
    main()
