"""A gsv deployment over real Zenoh (in this process, on 127.0.0.1), read by a client that uses
only ``zenoh`` and ``msgpack``: it decodes the live samples, the heartbeats, the topology and a
catch-up answer by the wire format's documentation alone (docs/wire-format.md)."""

from __future__ import annotations

import json
import socket
import time

import msgpack
import numpy as np
import pytest

import gsv

zenoh = pytest.importorskip("zenoh")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def plain_session(connect: str):
    """A Zenoh session as any client would open it (no gsv): peer, loopback, no multicast."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def until(cond, timeout=10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


def test_a_plain_zenoh_and_msgpack_client_decodes_everything(tmp_path) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    dep = gsv.Deployment("ground", gsv.deploy.ZenohTransport(listen=[ep]),
                         store=tmp_path / "g.db", heartbeat=0.05)
    client = plain_session(ep)
    got: list[tuple[str, dict]] = []
    sub = client.declare_subscriber(
        "gsv/ground/**",
        lambda s: got.append((str(s.key_expr), msgpack.unpackb(s.payload.to_bytes()))))
    try:
        sv = gsv.StateVariable("rover.arm", gsv.Transform)
        g = gsv.BasisGSV("ARM", gsv.Transform)
        g.add_edge("base", "tool", sv)
        g.add_edge("tool", "cam", gsv.Transform.from_components(translation=[0, 0, 0.1]))
        assert until(lambda: any(k == "gsv/ground/hb" for k, _ in got))  # the client is on
        dep.publish_graph(g)
        w = dep.writer("rover.arm")
        values = gsv.Transform.from_components(
            translation=np.c_[np.arange(50.0), np.zeros(50), np.ones(50)],
            covariance=np.tile(np.eye(6) * 1e-4, (50, 1, 1)))
        for i in range(50):
            w.update(float(i), values[i])
        assert until(lambda: sum(k == "gsv/ground/sv/rover.arm" for k, _ in got) >= 50)
        live = [m for k, m in got if k == "gsv/ground/sv/rover.arm"]
        assert [m["through"] for m in live][:50] == list(range(1, 51))
        m = live[-1]
        assert (m["gsv"], m["kind"], m["from"], m["type"]) == (1, "samples", "ground",
                                                              "Transform")
        pose = np.frombuffer(m["params"], "<f8").reshape(-1, *m["shape"])[-1]
        assert np.array_equal(pose, values[49].as_matrix())
        assert list(np.frombuffer(m["seqs"], "<i8")) == [50]
        beats = [m for k, m in got if k == "gsv/ground/hb"]
        assert until(lambda: any(b["last"].get("rover.arm") == 50 for _, b in got
                                 if b["kind"] == "heartbeat"))
        assert beats[-1]["epoch"] == dep.epoch
        topo = next(m for k, m in got if k == "gsv/ground/graph/ARM")
        assert [(e["from"], e["to"], e["sv"]) for e in topo["edges"]] == [
            ("base", "tool", "rover.arm"), ("tool", "cam", None)]
        # catch-up: every committed sample after 20, with consolidation off
        replies = client.get("gsv/ground/hist/rover.arm?since=20",
                             consolidation=zenoh.ConsolidationMode.NONE, timeout=5.0)
        answers = [msgpack.unpackb(r.ok.payload.to_bytes()) for r in replies if r.ok]
        assert len(answers) == 1 and answers[0]["kind"] == "history"
        a = answers[0]
        times = np.frombuffer(a["times"], "<f8")
        poses = np.frombuffer(a["params"], "<f8").reshape(-1, *a["shape"])
        cov = np.frombuffer(a["cov"], "<f8").reshape(-1, a["dof"], a["dof"])
        assert (a["since"], a["through"]) == (20, 50)
        assert np.array_equal(times, np.arange(20.0, 50.0))
        assert np.array_equal(poses, values.as_matrix()[20:])
        assert np.array_equal(cov, values.covariance[20:])
        topo_now = [msgpack.unpackb(r.ok.payload.to_bytes()) for r in client.get(
            "gsv/ground/topo/ARM", consolidation=zenoh.ConsolidationMode.NONE, timeout=5.0)]
        assert topo_now[0]["tseq"] == topo["tseq"]
    finally:
        sub.undeclare()
        client.close()
        dep.close()


def test_two_deployments_over_zenoh_in_one_process(tmp_path) -> None:
    """Proxies and a proxy GSV over a real Zenoh link (threaded deployments)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    ground = gsv.Deployment("ground", gsv.deploy.ZenohTransport(listen=[ep]),
                            store=tmp_path / "g.db", heartbeat=0.05)
    rover = gsv.Deployment("rover", gsv.deploy.ZenohTransport(connect=[ep]),
                           store=tmp_path / "r.db", heartbeat=0.05)
    try:
        sv = gsv.StateVariable("orbit", gsv.Offset)
        g = gsv.BasisGSV("V", gsv.Offset)
        g.add_edge("bus", "battery", sv)
        e1 = g.add_edge("battery", "cell", gsv.Offset(0.5, variance=0.01))
        e2 = g.add_edge("cell", "sensor", gsv.Offset(0.1, variance=0.04))
        g.set_dependency(e1, e2, np.array([[0.015]]))
        ground.publish_graph(g)
        w = ground.writer("orbit")
        pg = rover.proxy_graph("ground", "V", gsv.Offset)
        w.update_many(np.arange(1000.0), gsv.Offset(np.linspace(28.0, 27.0, 1000),
                                                    variance=np.full(1000, 1e-4)))
        assert rover.wait_for(lambda: "orbit" in rover.proxies
                              and rover.proxies["orbit"].received == 1000, timeout=20)
        assert rover.wait_for(lambda: len(pg.edges) == 3, timeout=20)
        for a, b in (("bus", "cell"), ("battery", "sensor"), ("sensor", "bus")):
            want, got = g.relationship(a, b, t=500.5), pg.relationship(a, b, t=500.5)
            assert got.value == want.value and got.variance == want.variance
        # the dependency travelled: battery -> sensor is 0.01 + 0.04 + 2 * 0.015
        assert pg.relationship("battery", "sensor").variance == pytest.approx(0.08)
    finally:
        for d in (rover, ground):
            d.close()
