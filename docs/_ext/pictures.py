"""Sphinx extension: the documentation's pictures, drawn at every build from the worked models in
``examples/models/`` by gsv's own code (:mod:`gsv.draw`), so that they show what the library
does today and cannot go stale.

On ``builder-inited`` it writes one SVG per entry of :data:`PICTURES` into ``docs/_generated/``
(not in git); the pages embed them with MyST's ``{figure}``. Each entry is a function
``(directory) -> path`` that ``tests/test_pictures.py`` runs too, checking what each picture
must show.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import gsv
from gsv import draw

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "examples" / "models"
ROVER = MODELS / "rover_arm.toml"
#: the directory under docs/ the pictures are written to (the pages refer to it)
GENERATED = "_generated"
#: the rover arm's query whose budget and frame-graph highlight the pages show: at t = 2 s
#: the proximity sensor is still far (σ 35 mm) and the arm chain is chosen
QUERY_T = 2.0


def _rover() -> tuple[gsv.model.Model, gsv.model.Built]:
    m = gsv.load_model(ROVER)
    return m, m.build()


def rover_frames(out: Path) -> Path:
    """The rover arm's frame graph, GSVs coloured, deployments in the legend, the derivation
    chosen for D → E at t = 2 s drawn bold red (the arm chain)."""
    m, built = _rover()
    chosen = built.composites["frames"].derivations("D", "E", t=QUERY_T, n=1)[0]
    pic = draw.model_picture(m, built, "frames", highlight=chosen)
    return draw.write(pic, out / "rover-arm-frames.svg", engine="matplotlib")


def rover_layers(out: Path) -> Path:
    """The rover arm's basis GSVs per deployment, the ground's PGSV1 mirrored on the rover as
    a proxy GSV, and the composite linking them."""
    m, _ = _rover()
    return draw.layers(m, out / "rover-arm-layers.svg")


def rover_switch(out: Path) -> Path:
    """D → E over the model's ten seconds (every 0.1 s): each derivation's σ and the one the
    default utility chooses, switching from the arm chain to the proximity sensor."""
    _, built = _rover()
    tt = np.arange(0.0, 10.0 + 0.05, 0.1)
    a = draw.arbitration(built.composites["frames"], "D", "E", tt, n=5)
    return draw.over_time(a.times, a.labels, a.sigma, a.chosen, out / "rover-arm-switch.svg",
                          title="rover arm: D → E in frames, chosen per time",
                          attitude=a.attitude, quantity=a.quantity, unit=a.unit)


def rover_budget(out: Path) -> Path:
    """The uncertainty budget of D → E at t = 2 s (the arm chain): which edge to improve."""
    _, built = _rover()
    d = built.composites["frames"].derivations("D", "E", t=QUERY_T, n=1)[0]
    return draw.budget_chart(gsv.budget(d), out / "rover-arm-budget.svg",
                             title=f"rover arm: D → E at t = {QUERY_T:g} s, "
                                   f"{' → '.join(d.path)}")


def link_routes(out: Path) -> Path:
    """The link budget model's links (composite comms), the route chosen by rate from the
    rover to the DSN highlighted (through the relay orbiter)."""
    m = gsv.load_model(MODELS / "link_budget.toml")
    built = m.build()
    chosen = built.composites["comms"].derivations("rover", "DSN", n=1)[0]
    pic = draw.model_picture(m, built, "comms", highlight=chosen)
    return draw.write(pic, out / "link-budget-routes.svg", engine="matplotlib")


def edl_frames(out: Path) -> Path:
    """The Mars EDL model's frame composite (the paper's figure 7): its five basis GSVs, the
    navigators' one a proxy on the lander, and the derivation of roll thruster 1 about the
    moving centre of mass at t = 60 s (COM → SC → RT1) highlighted."""
    m = gsv.load_model(MODELS / "mars_edl.toml")
    built = m.build()
    chosen = built.composites["frames"].derivations("COM", "RT1", t=60.0, n=1)[0]
    pic = draw.model_picture(m, built, "frames", highlight=chosen)
    return draw.write(pic, out / "mars-edl-frames.svg", engine="matplotlib")


#: every picture the pages embed, by the function that draws it
PICTURES: list[Callable[[Path], Path]] = [rover_frames, rover_layers, rover_switch,
                                          rover_budget, link_routes, edl_frames]


def generate(out: Path) -> list[Path]:
    """Draw every picture into directory ``out`` (created if missing); their paths."""
    out.mkdir(parents=True, exist_ok=True)
    return [make(out) for make in PICTURES]


def _builder_inited(app: Any) -> None:
    generate(Path(app.srcdir) / GENERATED)


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", _builder_inited)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
