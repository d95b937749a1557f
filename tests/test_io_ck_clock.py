"""The spacecraft clock of a CK instrument without ``CK_<id>_SCLK`` in a frame kernel is the
instrument id divided by 1000, truncated toward zero as SPICE divides: instrument -999123 (a
scan platform) counts in spacecraft -999's clock. Checked against CSPICE's pxform."""

from __future__ import annotations

import numpy as np
import pytest

sp = pytest.importorskip("spiceypy")

from test_io_ck import SC, SCLK, random_quats, write  # noqa: E402

import gsv  # noqa: E402


def test_clock_of_an_instrument_that_is_not_a_multiple_of_1000(tmp_path):
    inst = -999123
    rng = np.random.default_rng(3)
    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    ticks = np.arange(1, 101) * 4096.0
    q = random_quats(rng, len(ticks))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ck = tmp_path / "platform.bc"
    h = sp.ckopn(str(ck), "gsv test", 0)
    try:
        sp.ckw03(h, float(ticks[0]), float(ticks[-1]), inst, "J2000", False, "platform",
                 len(ticks), ticks, np.ascontiguousarray(q), np.zeros((len(ticks), 3)), 1,
                 ticks[:1])
    finally:
        sp.ckcls(h)
    g = gsv.io.read_ck(ck, sclk=sclk)  # no FK: the frame is named by its id
    assert SC == -999
    clock = gsv.io.read_sclk(sclk, SC)
    et = clock.to_et(np.linspace(ticks[0] + 10.0, ticks[-1] - 10.0, 40))
    sp.kclear()
    try:
        for k in (sclk, ck):
            sp.furnsh(str(k))
        want = np.array([sp.ckgp(inst, float(clock.from_et(t)), 0.0, "J2000")[0]
                         for t in et])  # C-matrices: J2000 components to the platform's
    finally:
        sp.kclear()
    (node,) = [n for n in g.nodes if n != "J2000"]
    R = g.relationship("J2000", node, t=et).as_matrix()[:, :3, :3]
    np.testing.assert_allclose(R, np.swapaxes(want, 1, 2), atol=1e-12)


def test_brief_of_a_ck_in_ticks_or_in_tdb_with_its_clock(tmp_path):
    """``gsv brief x.bc`` gives each segment's coverage in encoded ticks; with ``--sclk`` in
    TDB, through the spacecraft's clock (instrument -999123: spacecraft -999)."""
    import json
    from datetime import datetime, timedelta

    from typer.testing import CliRunner

    from gsv.cli import app

    sclk = write(tmp_path / "sc.tsc", SCLK.format(system=1))
    ticks = np.arange(1, 11) * 65536.0
    ck = tmp_path / "p.bc"
    h = sp.ckopn(str(ck), "gsv test", 0)
    try:
        q = np.tile([1.0, 0.0, 0.0, 0.0], (len(ticks), 1))
        sp.ckw03(h, float(ticks[0]), float(ticks[-1]), -999123, "J2000", False, "p",
                 len(ticks), ticks, q, np.zeros((len(ticks), 3)), 1, ticks[:1])
    finally:
        sp.ckcls(h)
    runner = CliRunner()
    plain = json.loads(runner.invoke(app, ["brief", str(ck), "--json"]).output)
    assert plain[0]["rows"][0]["start"] == f"{ticks[0]:.6g} ticks"
    res = runner.invoke(app, ["brief", str(ck), "--sclk", str(sclk), "--json"])
    assert res.exit_code == 0, res.output
    row = json.loads(res.output)[0]["rows"][0]
    clock = gsv.io.read_sclk(sclk, -999)
    for key, t in (("start", ticks[0]), ("end", ticks[-1])):
        et = float(clock.to_et(t))
        assert row[key] == (datetime(2000, 1, 1, 12) + timedelta(seconds=et)).strftime(
            "%Y-%m-%d %H:%M:%S")
    assert row["instrument"] == "-999123"
