"""Model files whose sources are SPICE C-kernels and frame kernels, and ROS bags: the model's
composite answers as CSPICE (spkpos through a CK and TK frames) and as the bag's own tf tree
composed with the model's constants; a source's reader options are checked like every key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import gsv
from gsv.cli import app
from gsv.model import ModelError, load_model, loads

sp = pytest.importorskip("spiceypy")

from test_io_ck import FK, SC, SCLK, segment, write, write_ck  # noqa: E402  (the CK oracle's files)
from test_io_rosbag import BagWriter  # noqa: E402
from test_io_spk import DE421, cheb_segment, write_spk  # noqa: E402


@pytest.fixture
def spice():
    sp.kclear()
    yield sp
    sp.kclear()


def test_ck_fk_and_spk_sources_answer_as_cspice(tmp_path, spice):
    """A model of DE421, a spacecraft SPK, its CK (centers = true) with SCLK and FK, and a
    model constant (a sensor on the camera): the Sun relative to the sensor, in the composite,
    is CSPICE's spkpos('SUN', et, 'SC_CAMERA', 'NONE', '-999') carried to the sensor; the
    FK-only source gives the TK frames as pxform does."""
    rng = np.random.default_rng(5)
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    fk = write(tmp_path / "sc.tf", FK)
    ticks = np.sort(rng.choice(np.arange(1_000, 900_000, 97), 300, replace=False)) * 1.0
    write_ck(tmp_path / "sc.bc", [segment(rng, ticks, ticks[[0]], av=True)])
    clock = gsv.io.read_sclk(sclk, SC)
    lo, hi = clock.to_et(np.array([ticks[0], ticks[-1]]))
    write_spk(tmp_path / "sc.bsp", [cheb_segment(rng, 3, SC, 399, lo - 10.0, hi + 10.0,
                                                 lo - 10.0, 2_000.0,
                                                 int(np.ceil((hi - lo + 20.0) / 2_000.0)))])
    model = tmp_path / "probe.toml"
    model.write_text(f"""gsv_model = 1
name = "probe"
[deployments.ground]
[sources.ephemeris]
reader = "spk"
paths = ["{DE421}", "sc.bsp"]
[sources.attitude]
reader = "ck"
path = "sc.bc"
sclk = "sc.tsc"
fk = ["sc.tf"]
centers = true
[sources.frames]
reader = "fk"
path = "sc.tf"
[constants.sensor]
type = "Transform"
translation = [0.1, 0.0, 0.0]
rotation = {{ rpy = [0.0, 0.0, 90.0], unit = "deg" }}
[gsvs.mounts]
type = "Transform"
deployment = "ground"
edges = [{{ from = "SC_CAMERA", to = "sensor", constant = "sensor" }}]
[composites.all]
deployment = "ground"
members = ["ephemeris", "attitude", "mounts"]
""")
    m = load_model(model)
    built = m.build()
    for k in (sclk, fk, tmp_path / "sc.bc", DE421, tmp_path / "sc.bsp"):
        spice.furnsh(str(k))
    ets = clock.to_et(rng.uniform(ticks[0], ticks[-1], 50))
    want = np.array([spice.spkpos("SUN", float(t), "SC_CAMERA", "NONE", str(SC))[0]
                     for t in ets]) * 1000.0
    mount = m.constants["sensor"]
    got = built.composites["all"].relationship("sensor", "SUN", t=ets, per_time=True)
    expected = mount.inv().rotation.apply(want - mount.translation)  # camera -> sensor axes
    assert np.max(np.abs(got.translation - expected)) <= 5e-13 * 1.5e11
    frames = built.gsvs["frames"]
    want_rot = np.array(spice.pxform("SC_CAMERA", "SC_BUS", 0.0))
    np.testing.assert_allclose(frames.relationship("SC_BUS", "SC_CAMERA").rotation.as_matrix(),
                               want_rot, atol=1e-14)
    # the model round-trips with its reader options
    again = loads(m.to_toml(), str(model))
    assert again.table("sources") == m.table("sources")
    # and the CLI queries it, at a TDB time
    res = CliRunner().invoke(app, ["query", str(model), "sensor", "SUN", "--at",
                                   repr(float(ets[0])), "--json"])
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(json.loads(res.output)["derivations"][0]["translation_m"],
                               expected[0], rtol=1e-9)


def test_rosbag_source_with_model_constants(tmp_path):
    """A bag (ROS 2, sqlite3) of odom -> base_link over 3 s and a static base_link -> laser,
    read as a model source, joined with a model constant laser -> lens: the composite's
    odom -> lens at 1.5 s is the interpolated tf composed with both constants."""
    w = BagWriter(tmp_path / "run", "sqlite3")
    for k in range(4):
        w.tf("/tf", [{"frame_id": "odom", "child_frame_id": "base_link", "ns": k * 10**9,
                      "translation": [2.0 * k, 0, 0], "quat": [0, 0, 0, 1]}])
    w.tf("/tf_static", [{"frame_id": "base_link", "child_frame_id": "laser", "ns": 0,
                         "translation": [0, 0, 1], "quat": [0, 0, 0, 1]}])
    w.close()
    model = tmp_path / "robot.toml"
    model.write_text("""gsv_model = 1
[deployments.robot]
[sources.tf]
reader = "rosbag"
path = "run"
topics = ["/tf", "/tf_static"]
static_topics = ["/tf_static"]
[constants.lens]
type = "Transform"
translation = [0.0, 0.05, 0.0]
[gsvs.optics]
type = "Transform"
deployment = "robot"
edges = [{ from = "laser", to = "lens", constant = "lens" }]
[composites.robot]
deployment = "robot"
members = ["tf", "optics"]
""")
    m = load_model(model)
    g = m.build().composites["robot"]
    t = g.relationship("odom", "lens", t=1.5)
    np.testing.assert_allclose(t.translation, [3.0, 0.05, 1.0], atol=1e-12)
    assert loads(m.to_toml(), str(model)).table("sources") == m.table("sources")


def test_source_options_are_checked(tmp_path):
    """Every problem of the sources at once: a CK without its SCLK, a key of another reader,
    a misspelt option with a did-you-mean, options of the wrong shape, a missing bag."""
    (tmp_path / "a.bc").write_bytes(b"")
    text = """gsv_model = 1
[deployments.d]
[sources.att]
reader = "ck"
path = "a.bc"
centers = "yes"
topics = ["/tf"]
[sources.bag]
reader = "rosbag"
path = "nowhere"
static_topic = ["/tf_static"]
poses = 3
epoch_ns = 1.5
[sources.many]
reader = "rosbag"
paths = ["a.bc", "a.bc"]
[composites.c]
deployment = "d"
members = ["att", "bag", "many"]
"""
    with pytest.raises(ModelError) as info:
        loads(text, str(tmp_path / "m.toml"))
    got = [(p.line, p.message) for p in info.value.problems]
    msgs = [x for _, x in got]
    assert any("ck source 'att' needs 'sclk'" in x for x in msgs)
    assert any("'centers' is true or false; got 'yes'" in x for x in msgs)
    assert any("'topics' is an option of rosbag sources, not of a ck source" in x for x in msgs)
    assert any("unknown key 'static_topic'; did you mean 'static_topics'?" in x for x in msgs)
    assert any("'poses' is a table" in x for x in msgs)
    assert any("'epoch_ns' is an integer; got 1.5" in x for x in msgs)
    assert any("no file 'nowhere'" in x for x in msgs)
    assert any("a rosbag source reads one file" in x for x in msgs)
    lines = dict((x, line) for line, x in got)
    centers = next(x for x in msgs if "'centers'" in x)
    assert lines[centers] == 6  # the line of `centers = "yes"`


def test_a_source_that_cannot_be_read_names_its_line_and_progress_is_reported(tmp_path):
    """A corrupt kernel: building refuses with the source's line and the reader's reason
    (``gsv query`` exits 1 with it, no traceback); a good one reports progress per source."""
    bad = tmp_path / "bad.bsp"
    bad.write_bytes(b"DAF/SPK " + bytes(2000))
    model = tmp_path / "m.toml"
    model.write_text(f"""gsv_model = 1
[deployments.d]
[sources.good]
reader = "spk"
path = "{DE421}"
[sources.broken]
reader = "spk"
path = "bad.bsp"
[composites.c]
deployment = "d"
members = ["good", "broken"]
""")
    m = load_model(model)
    seen: list[tuple[str, int, int]] = []
    with pytest.raises(ModelError) as info:
        m.build(progress=lambda *a: seen.append(a))
    (p,) = info.value.problems
    assert (p.line, p.column) == (7, 1)
    assert "source 'broken' cannot be read" in p.message and "bad summary format" in p.message
    assert seen and {s for s, _, _ in seen} == {"good"}
    assert seen[-1][1] == seen[-1][2]  # the good kernel was read to the end
    res = CliRunner().invoke(app, ["query", str(model), "EARTH", "MOON", "--at", "0"])
    assert res.exit_code == 1 and "cannot be read" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    pytest.importorskip("zenoh")
    res = CliRunner().invoke(app, ["run", str(model), "-d", "d", "--seconds", "0.1",
                                   "--store", str(tmp_path / "d.db")])
    assert res.exit_code == 1 and "source 'broken' cannot be read" in res.output


def test_query_times_in_seconds_utc_and_tdb():
    """``--at`` as seconds, as a TDB calendar time, and as UTC: J2000 TDB three ways gives
    the same answer (UTC to the millisecond the string carries)."""
    planets = Path(__file__).resolve().parent.parent / "examples" / "models" / "planets.toml"
    runner = CliRunner()
    out = []
    for at in ("0", "2000-01-01T12:00:00 TDB", "2000-01-01T11:58:55.816Z"):
        res = runner.invoke(app, ["query", str(planets), "EARTH", "MOON", "--at", at, "--json"])
        assert res.exit_code == 0, res.output
        out.append(json.loads(res.output)["derivations"][0]["translation_m"])
    assert out[0] == out[1]
    np.testing.assert_allclose(out[2], out[0], atol=2.0)  # the Moon moves ~1 km/s: 1e-4 s
    res = runner.invoke(app, ["query", str(planets), "EARTH", "MOON", "--at",
                              "2000-01-01T12:00:60 TDB"])
    assert res.exit_code == 2 and "leap second" in res.output
