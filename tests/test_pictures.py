"""Pictures (gsv.draw beyond frame graphs): the budget bar chart and `gsv budget -o`, the data
of `gsv plot` (gsv.draw.arbitration) against the library's own per-time choice, a model's
layers of GSVs, and the docs' pictures generated from the worked models (docs/_ext/pictures.py)
with what each must show."""

from __future__ import annotations

import importlib.util
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import gsv
from gsv import draw
from gsv.cli import app

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "examples" / "models"
ROVER = MODELS / "rover_arm.toml"
LINKS = MODELS / "link_budget.toml"
SVG_TEXT = "{http://www.w3.org/2000/svg}text"
DOCS = ROOT / "docs"
RED = re.compile(r"stroke: #ff0000; stroke-width: 2\.5")  # a highlighted hop's strokes


def svg_texts(path: Path) -> list[str]:
    """The text elements of a matplotlib SVG (written with svg.fonttype 'none': one element
    per line of text), as parsed XML, so entities such as &#39; are read back."""
    root = ET.parse(path).getroot()
    return ["".join(e.itertext()) for e in root.iter(SVG_TEXT)]


def rover_d_to_e(t: float) -> gsv.Derivation:
    frames = gsv.load_model(ROVER).build().composites["frames"]
    return frames.derivations("D", "E", t=t, n=1)[0]


# ------------------------------------------------------------------ budget bar chart


def test_budget_chart_has_a_bar_and_a_share_per_term(tmp_path) -> None:
    d = rover_d_to_e(2.0)
    b = gsv.budget(d)
    out = draw.budget_chart(b, tmp_path / "budget.svg")
    assert out == tmp_path / "budget.svg"
    texts = svg_texts(out)
    assert [t.label for t in b.terms] == ["A→E [BGSV2]", "A→B 'shoulder' [BGSV4]",
                                          "B→C 'elbow' [BGSV4]", "C→D 'wrist' [BGSV4]"]
    for term in b.terms:
        assert term.label in texts, term.label
        assert f"{100 * term.fraction:.1f}%" in texts
    assert "uncertainty budget of D → C → B → A → E" in texts
    assert "σ: position 0.03847 m, attitude 0.01839 rad" in texts  # the derived σ
    png = draw.budget_chart(b, tmp_path / "budget.png", title="custom")
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_budget_chart_draws_a_dependency_that_removes_variance(tmp_path) -> None:
    """chassis → ground → heater walks the first edge backwards: the shared bias between the
    two voltages removes 2 × 0.003 V² of the 0.0089 V² the edges add."""
    g = gsv.BasisGSV("volts", gsv.Offset)
    a = g.add_edge("ground", "chassis", gsv.Offset(2.5, 0.05**2))
    b = g.add_edge("ground", "heater", gsv.Offset(28.0, 0.08**2))
    g.set_dependency(a, b, 0.003)
    budget = gsv.budget(g.derivation("chassis", "heater"))
    total = 0.05**2 + 0.08**2 - 2 * 0.003
    dep = next(t for t in budget.terms if t.kind == "dependency")
    assert dep.fraction == pytest.approx(-2 * 0.003 / total)
    texts = svg_texts(draw.budget_chart(budget, tmp_path / "dep.svg"))
    assert f"{dep.label} (dependency)" in texts
    assert f"{-100 * 2 * 0.003 / total:.1f}%" in texts  # -206.9%: the bar points left
    assert f"{100 * 0.08**2 / total:.1f}%" in texts  # 220.7%: more than the total


def test_budget_chart_of_an_exactly_known_derivation_says_so(tmp_path) -> None:
    g = gsv.BasisGSV("volts", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(1.0))
    budget = gsv.budget(g.derivation("a", "b"))
    assert budget.terms == []
    texts = svg_texts(draw.budget_chart(budget, tmp_path / "exact.svg"))
    assert "exactly known: no term adds uncertainty" in texts


def test_budget_chart_rejects_what_it_cannot_draw(tmp_path) -> None:
    b = gsv.budget(rover_d_to_e(2.0))
    with pytest.raises(gsv.InvalidArgumentError, match=r"\.png or \.svg; got 'b\.pdf'"):
        draw.budget_chart(b, tmp_path / "b.pdf")
    with pytest.raises(gsv.ArgumentTypeError, match="draws a gsv.Budget"):
        draw.budget_chart("not a budget", tmp_path / "b.svg")  # type: ignore[arg-type]
    assert not list(tmp_path.iterdir())


def test_gsv_budget_output_writes_the_chart(tmp_path) -> None:
    runner = CliRunner()
    svg = tmp_path / "budget.svg"
    res = runner.invoke(app, ["budget", str(ROVER), "D", "E", "--at", "2", "-o", str(svg)])
    assert res.exit_code == 0, res.output
    assert res.output.startswith("uncertainty budget of D → C → B → A → E")  # table as before
    assert f"wrote {svg} (4 terms)" in res.output.replace("\n", "")
    assert svg.stat().st_size > 5_000
    texts = svg_texts(svg)
    for label in ("A→E [BGSV2]", "A→B 'shoulder' [BGSV4]", "C→D 'wrist' [BGSV4]"):
        assert label in texts, label
    assert "D → E in frames at t = 2: D → C → B → A → E" in texts
    # --json stays JSON (nothing else on stdout) and the chart is still written
    png = tmp_path / "budget.png"
    res = runner.invoke(app, ["budget", str(ROVER), "D", "E", "--at", "9", "--json",
                              "--output", str(png)])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["path"] == ["D", "E"]  # the sensor, once close
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_gsv_budget_of_the_link_budget_model_keeps_lowercase_gsv_names(tmp_path) -> None:
    """The printed budget is text, not rich markup: "[rf]" (the GSV) stays in it."""
    svg = tmp_path / "rf.svg"
    res = CliRunner().invoke(app, ["budget", str(LINKS), "transmitter", "radiated", "--graph",
                                   "rf", "-o", str(svg)])
    assert res.exit_code == 0, res.output
    assert "65.8%  edge       transmitter→amplifier 'amplifier' [rf]: gain 0.5 dB" in res.output
    total = 0.5**2 + 0.2**2 + 0.3**2
    texts = svg_texts(svg)
    for label, db_std in (("transmitter→amplifier 'amplifier' [rf]", 0.5),
                          ("amplifier→feed 'cable' [rf]", 0.2),
                          ("feed→radiated 'high-gain antenna' [rf]", 0.3)):
        assert label in texts and f"{100 * db_std**2 / total:.1f}%" in texts, label
    assert f"σ: gain {np.sqrt(total):.4g} dB" in texts


def test_gsv_budget_output_bad_paths_are_usage_errors(tmp_path) -> None:
    runner = CliRunner()
    bad = tmp_path / "budget.gif"
    res = runner.invoke(app, ["budget", str(ROVER), "D", "E", "--at", "2", "-o", str(bad)])
    assert res.exit_code == 2
    assert "'budget.gif'" in res.output and ".svg or .png" in res.output
    assert not bad.exists()
    missing = tmp_path / "no such dir" / "budget.svg"
    res = runner.invoke(app, ["budget", str(ROVER), "D", "E", "--at", "2", "-o", str(missing)])
    assert res.exit_code == 2 and "cannot write" in res.output


# ------------------------------------------------------------------ arbitration over time


def test_arbitration_is_the_librarys_per_time_choice() -> None:
    """The data `gsv plot` draws: the rover arm's D → E leaves the arm chain for the proximity
    sensor once; at every time the chosen derivation's value is what
    ``relationship(..., per_time=True)`` answers, and its σ is that derivation's."""
    frames = gsv.load_model(ROVER).build().composites["frames"]
    tt = np.arange(0.0, 10.05, 0.1)
    a = draw.arbitration(frames, "D", "E", tt, n=5)
    assert a.labels == ["D → E", "D → C → B → A → E"]
    assert a.sigma.shape == (2, 101) and a.attitude is not None and a.attitude.shape == (2, 101)
    assert a.chosen[0] == 1 and a.chosen[-1] == 0 and a.switches == 1
    per_time = frames.relationship("D", "E", t=tt, per_time=True)
    ds = {" → ".join(d.path): d for d in frames.derivations("D", "E", t=5.0, n=2)}
    values = [ds[label].evaluate(tt) for label in a.labels]
    chosen_translation = np.stack([values[k].translation[i] for i, k in enumerate(a.chosen)])
    np.testing.assert_allclose(chosen_translation, per_time.translation, atol=1e-12)
    sensor = values[0]
    np.testing.assert_allclose(a.sigma[0], np.sqrt(np.trace(sensor.position_covariance(),
                                                            axis1=-2, axis2=-1)))
    assert a.sigma[0, 0] > a.sigma[1, 0] and a.sigma[0, -1] < a.sigma[1, -1]


def test_arbitration_of_links_ranks_by_rate() -> None:
    links = gsv.load_model(LINKS).build().composites["comms"]
    a = draw.arbitration(links, "rover", "DSN", [0.0, 1.0], n=2)
    assert a.labels == ["rover → orbiter → DSN", "rover → DSN"]
    assert a.attitude is None and list(a.chosen) == [0, 0] and a.switches == 0
    assert np.all(a.sigma == 0.0)  # the model's links are exactly known
    assert (a.quantity, a.unit) == ("rate", "bit/s")


def test_arbitration_reads_sigma_in_the_types_units(tmp_path) -> None:
    """A Gain's σ in dB (not in ln units), an Offset's in volts; the plot's axis says so."""
    built = gsv.load_model(LINKS).build()
    a = draw.arbitration(built.gsvs["rf"], "transmitter", "radiated", [0.0, 1.0])
    assert (a.quantity, a.unit) == ("gain", "dB")
    np.testing.assert_allclose(a.sigma, np.sqrt(0.5**2 + 0.2**2 + 0.3**2))
    out = draw.over_time(a.times, a.labels, a.sigma, a.chosen, tmp_path / "rf.svg",
                         title="rf", quantity=a.quantity, unit=a.unit)
    assert "gain σ (dB)" in svg_texts(out)
    v = draw.arbitration(built.gsvs["power"], "ground", "cell", [0.0])
    assert (v.quantity, v.unit) == ("value", "V")
    np.testing.assert_allclose(v.sigma, np.hypot(0.1, 0.02))


def test_arbitration_rejects_bad_arguments() -> None:
    frames = gsv.load_model(ROVER).build().composites["frames"]
    with pytest.raises(gsv.InvalidArgumentError, match=r"got shape \(0,\)"):
        draw.arbitration(frames, "D", "E", [])
    with pytest.raises(gsv.InvalidArgumentError, match=r"got shape \(2, 2\)"):
        draw.arbitration(frames, "D", "E", [[0.0, 1.0], [2.0, 3.0]])
    with pytest.raises(gsv.InvalidArgumentError, match="integer >= 1; got 0"):
        draw.arbitration(frames, "D", "E", [1.0], n=0)
    with pytest.raises(gsv.UnknownNodeError):
        draw.arbitration(frames, "D", "nowhere", [1.0])


def test_gsv_plot_bad_suffix_is_a_usage_error(tmp_path) -> None:
    res = CliRunner().invoke(app, ["plot", str(ROVER), "D", "E", "--start", "0", "--stop",
                                   "1", "--step", "1", "-o", str(tmp_path / "plot.gif")])
    assert res.exit_code == 2 and "'plot.gif'" in res.output


# ------------------------------------------------------------------ layers and model pictures


def test_layers_of_the_rover_arm(tmp_path) -> None:
    """Ground estimates PGSV1; the rover mirrors it as a proxy and links it with its own three
    basis GSVs in the composite frames, through the nodes they share."""
    texts = svg_texts(draw.layers(gsv.load_model(ROVER), tmp_path / "layers.svg"))
    for text in ("deployment ground", "deployment rover", "PGSV1", "BGSV2", "BGSV3", "BGSV4",
                 "Transform, 4 edges", "PGSV1 (proxy)", "mirrored from ground", "frames",
                 "links: A, D, E, landing site"):
        assert text in texts, text
    assert texts.index("deployment ground") < texts.index("deployment rover")


def test_layers_of_a_model_without_proxies(tmp_path) -> None:
    texts = svg_texts(draw.layers(gsv.load_model(LINKS), tmp_path / "layers.svg"))
    assert {"power", "rf", "links", "comms", "Gain, 3 edges", "Offset, 2 edges"} <= set(texts)
    assert not [t for t in texts if t.endswith("(proxy)")]
    assert "links: none" in texts  # comms has one member: nothing to link


def test_layers_and_model_picture_reject_bad_input(tmp_path) -> None:
    m = gsv.load_model(ROVER)
    with pytest.raises(gsv.InvalidArgumentError, match="'layers.dot'"):
        draw.layers(m, tmp_path / "layers.dot")
    with pytest.raises(gsv.InvalidArgumentError, match="no GSVs"):
        draw.layers(gsv.model.loads("gsv_model = 1\n"), tmp_path / "empty.svg")
    with pytest.raises(gsv.InvalidArgumentError,
                       match="no composite or GSV 'frame'; composites: frames; GSVs: BGSV2"):
        draw.model_picture(m, m.build(), "frame")
    partial = m.build("ground")  # the ground's graphs only
    with pytest.raises(gsv.InvalidArgumentError, match="does not hold"):
        draw.model_picture(m, partial, "frames")


def test_model_picture_highlights_each_hop_of_the_chosen_derivation(tmp_path) -> None:
    """At t = 2 s the arm chain (four hops) is chosen for D → E, at t = 9 s the proximity
    sensor (one hop): the first picture has four times the highlighted strokes."""
    m = gsv.load_model(ROVER)
    built = m.build()
    frames = built.composites["frames"]
    counts = {}
    for t in (2.0, 9.0):
        d = frames.derivations("D", "E", t=t, n=1)[0]
        pic = draw.model_picture(m, built, "frames", highlight=d)
        assert pic.title == "rover arm: frames"
        assert pic.deployments == {"PGSV1": "ground", "BGSV2": "rover", "BGSV3": "rover",
                                   "BGSV4": "rover"}
        svg = draw.write(pic, tmp_path / f"frames-{t:g}.svg", engine="matplotlib")
        counts[len(d.hops)] = len(RED.findall(svg.read_text()))
    assert set(counts) == {4, 1} and counts[1] > 0
    assert counts[4] == 4 * counts[1]


# ------------------------------------------------------------------ the docs' pictures


def _docs_pictures():
    spec = importlib.util.spec_from_file_location("docs_pictures", DOCS / "_ext" / "pictures.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("generated")
    paths = _docs_pictures().generate(out)
    return {p.name: p for p in paths}


def test_docs_pictures_are_generated_svgs(generated) -> None:
    assert sorted(generated) == ["link-budget-routes.svg", "mars-edl-frames.svg",
                                 "rover-arm-budget.svg", "rover-arm-frames.svg",
                                 "rover-arm-layers.svg", "rover-arm-switch.svg"]
    for path in generated.values():
        assert path.stat().st_size > 5_000, path.name
        assert ET.parse(path).getroot().tag == "{http://www.w3.org/2000/svg}svg"


def test_docs_frame_graph_shows_the_rover_arm_and_the_chosen_path(generated) -> None:
    path = generated["rover-arm-frames.svg"]
    texts = svg_texts(path)
    for node in ("A", "B", "C", "D", "E", "Sun", "Mars", "landing site", "antenna"):
        assert node in texts, node
    for edge in ("shoulder [BGSV4]", "wrist [BGSV4]", "rock by vision [BGSV2]",
                 "proximity sensor [BGSV3]", "orbit.mars [PGSV1]"):
        assert edge in texts, edge
    assert {"PGSV1 (ground)", "BGSV4 (rover)"} <= set(texts)  # GSVs with their deployments
    assert RED.search(path.read_text())  # the derivation of D → E highlighted


def test_docs_layers_show_basis_proxy_and_composite(generated) -> None:
    texts = svg_texts(generated["rover-arm-layers.svg"])
    for text in ("basis GSVs", "proxy GSVs", "composite GSVs", "PGSV1 (proxy)",
                 "mirrored from ground", "frames", "deployment ground", "deployment rover"):
        assert text in texts, text


def test_docs_switch_plot_names_both_derivations(generated) -> None:
    texts = svg_texts(generated["rover-arm-switch.svg"])
    for label in ("D → E", "D → C → B → A → E"):
        assert texts.count(label) == 2, label  # in the legend and on the choice's axis
    assert {"chosen", "derivation chosen", "position σ (m)", "attitude σ (°)"} <= set(texts)


def test_docs_budget_chart_names_the_terms(generated) -> None:
    texts = svg_texts(generated["rover-arm-budget.svg"])
    for label in ("A→E [BGSV2]", "A→B 'shoulder' [BGSV4]", "B→C 'elbow' [BGSV4]",
                  "C→D 'wrist' [BGSV4]", "81.2%"):
        assert label in texts, label


def test_docs_link_routes_highlight_the_relay(generated) -> None:
    path = generated["link-budget-routes.svg"]
    texts = svg_texts(path)
    for text in ("rover", "orbiter", "DSN", "links (ground)"):
        assert text in texts, text
    for link in ("UHF to orbiter", "orbiter to DSN", "direct to Earth"):  # named by constant
        assert f"{link} [links]" in texts, link
    # two hops highlighted (rover → orbiter → DSN), as many strokes each as in the frame graph
    one_hop = len(RED.findall(generated["rover-arm-frames.svg"].read_text())) // 4
    assert len(RED.findall(path.read_text())) == 2 * one_hop


def test_docs_pages_embed_exactly_the_generated_pictures(generated) -> None:
    """Every picture the extension draws is embedded in a page, and every page's
    _generated/ reference is a picture it draws (a renamed one cannot leave a hole)."""
    referenced: dict[str, list[str]] = {}
    for page in DOCS.glob("*.md"):
        for name in re.findall(r"\{figure\} _generated/([\w.-]+)", page.read_text()):
            referenced.setdefault(name, []).append(page.name)
    assert sorted(referenced) == sorted(generated)
    assert referenced["rover-arm-switch.svg"] == ["arbitration.md"]
    assert referenced["rover-arm-budget.svg"] == ["uncertainty.md"]
    assert referenced["link-budget-routes.svg"] == ["link-budget.md"]
    assert "docs/_generated/" in (ROOT / ".gitignore").read_text().splitlines()
    conf = (DOCS / "conf.py").read_text()
    assert '"pictures"' in conf and '"docs" / "_ext"' in conf


def test_arbitration_shows_a_derivation_where_its_edges_have_data() -> None:
    """A derivation whose state variable covers only part of the times is drawn (and can be
    chosen) where it has data, NaN elsewhere, as per-time arbitration chooses: the sharp
    sensor from its first sample at 5 s, the coarse constant before."""
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("a", "b", gsv.Transform.from_components([1.0, 0, 0], position_std=0.5))
    sensor = gsv.StateVariable("sensor", gsv.Transform)
    for t in (5.0, 10.0):
        sensor.update(t, gsv.Transform.from_components([1.01, 0, 0], position_std=0.01))
    g.add_edge("a", "c", gsv.Transform.identity())
    g.add_edge("c", "b", sensor)
    tt = np.linspace(0.0, 10.0, 21)
    a = draw.arbitration(g, "a", "b", tt)
    k = a.labels.index("a → c → b")
    assert np.all(np.isnan(a.sigma[k][tt < 5])) and np.allclose(
        a.sigma[k][tt >= 5], 0.01 * np.sqrt(3))
    assert np.all(a.chosen[tt < 5] == 1 - k) and np.all(a.chosen[tt >= 5] == k)
    want = g.relationship("a", "b", t=tt, per_time=True)
    got_x = np.where(tt < 5, 1.0, 1.01)
    np.testing.assert_allclose(want.translation[:, 0], got_x, atol=1e-12)


def test_docs_edl_frames_show_figure_7(generated) -> None:
    """The EDL picture holds the model's five basis GSVs with their deployments, every frame
    of figure 7, and the two hops of COM → SC → RT1 drawn red."""
    path = generated["mars-edl-frames.svg"]
    texts = svg_texts(path)
    for node in ("MCI", "MCMF", "MSF", "retarget", "SC", "COM", "RT1", "RT4", "DE", "IS"):
        assert node in texts, node
    for gsv_name in ("Mars frames (ground)", "attitude and position (lander)",
                     "mass properties (lander)", "device alignments (lander)",
                     "hazard avoidance (lander)"):
        assert gsv_name in texts, gsv_name
    one_hop = len(RED.findall(generated["rover-arm-frames.svg"].read_text())) // 4
    assert len(RED.findall(path.read_text())) == 2 * one_hop
