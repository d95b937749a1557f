"""The ``gsv`` command line (an adapter: it imports the library, never the reverse).

    gsv version        the installed version
    gsv types          the relationship types and their operations
    gsv conventions    the fixed conventions (directions, rotations, uncertainty, time)
"""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

from . import Gain, Link, Offset, Relationship, Transform, Traversability, __version__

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


def main() -> None:
    app()


if __name__ == "__main__":
    main()
