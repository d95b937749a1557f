"""Deployments over the in-process network: replication of values, topology and dependencies;
restarts from the store; seeded fault runs (loss, duplication, reordering, partitions,
restarts) that converge to proxy == basis, and fail without catch-up or heartbeats; bad and
unauthorized messages rejected, counted, changing nothing."""

from __future__ import annotations

import random

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import gsv
from gsv.deploy import (
    DeployError,
    Deployment,
    MemoryNetwork,
    ProxyGSV,
    Store,
    encode_batch,
    key_chunk,
    name_of_chunk,
)


def T(x: float, angle: float = 0.0, sigma: float | None = None) -> gsv.Transform:
    cov = None if sigma is None else np.diag([sigma**2] * 3 + [(sigma / 10) ** 2] * 3)
    return gsv.Transform.from_components(
        translation=[x, 1.0, 2.0], rotation=Rotation.from_euler("z", angle), covariance=cov)


def deployment(net: MemoryNetwork, name: str, path, **kw) -> Deployment:
    kw.setdefault("threaded", False)
    kw.setdefault("heartbeat", None)
    kw.setdefault("durability", "off")
    return Deployment(name, net.transport(name), store=path, **kw)


def settle(net: MemoryNetwork, *deps: Deployment, rounds: int = 4) -> None:
    for _ in range(rounds):
        for d in deps:
            d.tick()
        net.drain()
        for d in deps:
            d.pump()


def same_history(basis: gsv.StateVariable, proxy: gsv.ProxyStateVariable) -> bool:
    b, p = basis.replication_batch(0), proxy.replication_batch(0)
    def eq(x, y):
        return (x is None and y is None) or (x is not None and y is not None
                                              and np.array_equal(x, y))
    return (proxy.received == basis.timeline.sequence and np.array_equal(b.times, p.times)
            and np.array_equal(b.params, p.params) and eq(b.covariances, p.covariances)
            and eq(b.derivatives, p.derivatives))


def same_store(a: Store, b: Store, name: str) -> bool:
    x, y = a.samples(name), b.samples(name)
    return (np.array_equal(x.seqs, y.seqs) and np.array_equal(x.times, y.times)
            and np.array_equal(x.params, y.params))


# ---------------------------------------------------------------------------------- basics
def test_key_chunks_round_trip_any_name() -> None:
    for name in ["arm.shoulder", "a/b", "x*y", "$?#", "naïve name", "100%"]:
        chunk = key_chunk(name)
        assert "/" not in chunk and "*" not in chunk and "$" not in chunk
        assert name_of_chunk(chunk) == name


def test_values_topology_and_dependencies_replicate(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    rover = deployment(net, "rover", tmp_path / "r.db")
    orbit = gsv.StateVariable("orbit.mars", gsv.Transform)
    site = gsv.StateVariable("site", gsv.Transform)
    g = gsv.BasisGSV("PGSV1", gsv.Transform)
    e1 = g.add_edge("E", "M", orbit)
    e2 = g.add_edge("M", "L", site)
    e3 = g.add_edge("M", "F", T(3.0, 0.2, sigma=0.1))
    g.set_dependency(e2, e3, np.diag([1e-2] * 3 + [1e-4] * 3) * 0.5)
    ground.publish_graph(g)
    w_orbit, w_site = ground.writer("orbit.mars"), ground.writer("site")
    for i in range(20):
        w_orbit.update(float(i), T(float(i), 0.01 * i, sigma=0.05))
        w_site.update(float(i), T(0.5, 0.1, sigma=0.1))
    pg = rover.proxy_graph("ground", "PGSV1", gsv.Transform)
    assert isinstance(pg, ProxyGSV) and isinstance(pg, gsv.BasisGSV)
    settle(net, ground, rover)
    assert sorted(pg.nodes) == sorted(g.nodes)
    assert [(e.frm, e.to) for e in pg.edges] == [(e.frm, e.to) for e in g.edges]
    for t in (3.25, np.linspace(0, 19, 7)):
        for a, b in (("E", "F"), ("L", "F"), ("F", "E")):
            want, got = g.relationship(a, b, t=t), pg.relationship(a, b, t=t)
            assert np.allclose(got.as_matrix(), want.as_matrix(), atol=1e-12)
            assert np.allclose(got.covariance, want.covariance, atol=1e-15)
    assert same_history(orbit, rover.proxies["orbit.mars"])
    assert same_store(ground.store, rover.store, "orbit.mars")
    # topology changes: an edge added, one removed, a dependency dropped
    g.add_edge("F", "G", T(1.0))
    g.remove_dependency(e2, e3)
    g.remove_edge(e1)
    settle(net, ground, rover)
    assert [(e.frm, e.to) for e in pg.edges] == [(e.frm, e.to) for e in g.edges]
    want, got = g.relationship("L", "G", t=5.0), pg.relationship("L", "G", t=5.0)
    assert np.allclose(got.covariance, want.covariance, atol=1e-15)
    assert pg.tseq == 2
    ground.close()
    rover.close()


def test_composite_of_local_and_proxy_graphs_answers_as_in_one_process(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    rover = deployment(net, "rover", tmp_path / "r.db")
    orbit = gsv.StateVariable("orbit", gsv.Transform)
    pgsv1 = gsv.BasisGSV("PGSV1", gsv.Transform)
    pgsv1.add_edge("A", "B", orbit)
    pgsv1.add_edge("B", "L", T(2.0, 0.3, sigma=0.2))
    ground.publish_graph(pgsv1)
    arm = gsv.StateVariable("arm", gsv.Transform)
    bgsv4 = gsv.BasisGSV("BGSV4", gsv.Transform)
    bgsv4.add_edge("L", "D", arm)
    w_arm = rover.basis(arm)
    w_orbit = ground.writer("orbit")
    for i in range(30):
        w_orbit.update(float(i), T(10.0 + i, 0.02 * i, sigma=0.3))
        w_arm.update(float(i), T(0.1 * i, -0.01 * i, sigma=0.01))
    local = gsv.CompositeGSV("rover", [bgsv4, rover.proxy_graph("ground", "PGSV1",
                                                                 gsv.Transform)])
    settle(net, ground, rover)
    one = gsv.CompositeGSV("one", [bgsv4, pgsv1])
    tt = np.linspace(0.0, 29.0, 101)
    want, got = one.relationship("D", "A", t=tt), local.relationship("D", "A", t=tt)
    assert np.array_equal(got.as_matrix(), want.as_matrix())
    assert np.array_equal(got.covariance, want.covariance)
    ground.close()
    rover.close()


def test_proxy_graph_refuses_changes_from_outside(tmp_path) -> None:
    net = MemoryNetwork(0)
    rover = deployment(net, "rover", tmp_path / "r.db")
    pg = rover.proxy_graph("ground", "G", gsv.Transform)
    for call in (lambda: pg.add_edge("A", "B", T(1.0)), lambda: pg.add_node("A"),
                 lambda: pg.remove_node("A"), lambda: pg.set_dependencies({})):
        with pytest.raises(gsv.WriteAccessError, match="ground"):
            call()
    with pytest.raises(gsv.WriteAccessError, match="proxy_graph"):
        ProxyGSV("G", gsv.Transform, "ground")
    rover.close()


def test_registration_errors_are_specific(tmp_path) -> None:
    net = MemoryNetwork(0)
    dep = deployment(net, "rover", tmp_path / "r.db")
    sv = gsv.StateVariable("arm", gsv.Transform)
    dep.basis(sv)
    with pytest.raises(DeployError, match="already estimates"):
        dep.basis(gsv.StateVariable("arm", gsv.Transform))
    with pytest.raises(DeployError, match="estimates 'arm' itself"):
        dep.proxy("ground", "arm", gsv.Transform)
    claimed = gsv.StateVariable("other", gsv.Transform)
    claimed.claim_writer("someone")
    with pytest.raises(DeployError, match="already has a writer"):
        dep.basis(claimed)
    g = gsv.BasisGSV("K", gsv.Transform)
    g.add_edge("A", "B", gsv.ConstantTimeline(T(1.0)))
    with pytest.raises(DeployError, match="ConstantTimeline"):
        dep.publish_graph(g)
    with pytest.raises(gsv.WriteAccessError):
        sv.update(1.0, T(1.0))  # the deployment holds the only writer
    with pytest.raises(DeployError, match="commit_every"):
        Deployment("x", net.transport("x"), store=tmp_path / "x.db", commit_every=0)
    dep.close()


def test_a_published_graph_gains_an_edge_whose_writer_is_ready_at_once(tmp_path) -> None:
    """An edge added after publish_graph: its state variable's writer is there without
    waiting for the worker's next look; a mirror of another type is refused."""
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    g = gsv.BasisGSV("G", gsv.Offset)
    g.add_edge("A", "B", gsv.StateVariable("a", gsv.Offset))
    ground.publish_graph(g)
    g.add_edge("B", "C", gsv.StateVariable("b", gsv.Offset))
    ground.writer("b").update(0.0, gsv.Offset(2.0))
    rover = deployment(net, "rover", tmp_path / "r.db")
    pg = rover.proxy_graph("ground", "G", gsv.Offset)
    assert rover.proxy_graph("ground", "G", gsv.Offset) is pg
    with pytest.raises(DeployError, match="already mirrors GSV 'G' of 'ground' holding Offset, "
                                          "not Transform"):
        rover.proxy_graph("ground", "G", gsv.Transform)
    settle(net, ground, rover)
    assert pg.relationship("B", "C", t=0.0).value == 2.0
    ground.close()
    rover.close()


def test_a_closed_deployment_refuses_work_and_changes_nothing(tmp_path) -> None:
    """After close() (or kill()) every call that would record, publish or follow is refused
    with DeployError, before anything changes (an update was kept locally, never stored)."""
    net = MemoryNetwork(0)
    dep = deployment(net, "ground", tmp_path / "g.db")
    sv = gsv.StateVariable("x", gsv.Offset)
    w = dep.basis(sv)
    w.update(0.0, gsv.Offset(1.0))
    dep.close()
    g = gsv.BasisGSV("K", gsv.Offset)
    for call in (lambda: w.update(1.0, gsv.Offset(2.0)),
                 lambda: w.update_many([1.0, 2.0], gsv.Offset([2.0, 3.0])),
                 lambda: dep.basis(gsv.StateVariable("y", gsv.Offset)),
                 lambda: dep.proxy("rover", "z", gsv.Offset),
                 lambda: dep.proxy_graph("rover", "G", gsv.Offset),
                 lambda: dep.publish_graph(g)):
        with pytest.raises(DeployError, match="deployment 'ground' is closed"):
            call()
    assert len(sv) == 1
    dep.close()  # again: nothing to do


def test_store_problems_are_store_errors_naming_the_file(tmp_path) -> None:
    """A store in a missing directory, a directory, another program's SQLite file (left
    untouched) or a store already open elsewhere: StoreError naming the path, not sqlite3's."""
    import sqlite3

    from gsv.deploy import StoreError

    net = MemoryNetwork(0)
    with pytest.raises(StoreError, match="nope/g.db: cannot open the store .* must exist"):
        deployment(net, "ground", tmp_path / "nope" / "g.db")
    with pytest.raises(StoreError, match="cannot open the store"):
        Store(tmp_path)
    other = tmp_path / "app.db"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE users (name TEXT)")
    with pytest.raises(StoreError, match="another program's tables: users"):
        Store(other)
    with sqlite3.connect(other) as db:
        tables = [r[0] for r in db.execute("SELECT name FROM sqlite_master")]
    assert tables == ["users"]
    first = deployment(net, "ground", tmp_path / "g.db")
    with pytest.raises(StoreError, match="in use by another open Store"):
        deployment(net, "ground2", tmp_path / "g.db")
    first.kill()  # released (as by the OS for a process killed): the store opens again
    again = deployment(net, "ground", tmp_path / "g.db")
    again.close()


def test_two_deployments_of_one_name_are_reported(tmp_path, caplog) -> None:
    """A second deployment started under a running one's name (another store, so another
    epoch) hears the first one's heartbeats, and the first hears its: both count and log it."""
    net = MemoryNetwork(0)
    a = deployment(net, "ground", tmp_path / "a.db")
    b = Deployment("ground", net.transport("ground-2"), store=tmp_path / "b.db",
                   threaded=False, heartbeat=None, durability="off")
    for d in (a, b):
        d.send_heartbeat()
    net.drain()
    assert a.stats["name_conflicts"] >= 1 and b.stats["name_conflicts"] >= 1
    assert "another deployment named 'ground' is running" in caplog.text
    a.close()
    b.close()


# ---------------------------------------------------------------------------------- restarts
def test_basis_restart_continues_sequence_numbers_and_history(tmp_path) -> None:
    net = MemoryNetwork(0)
    path = tmp_path / "g.db"
    ground = deployment(net, "ground", path)
    w = ground.basis(gsv.StateVariable("x", gsv.Offset))
    for i in range(10):
        w.update(float(i), gsv.Offset(float(i), variance=0.1))
    epoch = ground.epoch
    ground.kill()  # nothing more is flushed
    again = deployment(net, "ground", path)
    assert again.epoch == epoch
    sv = gsv.StateVariable("x", gsv.Offset)
    w2 = again.basis(sv)
    assert len(sv) == 10 and sv.timeline.sequence == 10
    assert sv.at(4.5).value == pytest.approx(4.5)
    w2.update(10.0, gsv.Offset(10.0))
    assert again.store.last_seq("x") == 11
    assert list(again.store.samples("x").seqs) == list(range(1, 12))
    with pytest.raises(DeployError, match="restore into"):
        full = gsv.StateVariable("y", gsv.Offset)
        full.update(0.0, gsv.Offset(1.0))
        again.store.declare("y", "Offset", (1,), 1)
        again.store.record("y", [1], [0.0], [[1.0]])
        again.store.commit()
        again.basis(full)
    again.close()


def test_proxy_restart_answers_from_its_store_then_catches_up(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Offset))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "x", gsv.Offset)
    for i in range(50):
        w.update(float(i), gsv.Offset(float(i)))
    settle(net, ground, rover)
    assert p.received == 50
    rover.kill()
    for i in range(50, 80):
        w.update(float(i), gsv.Offset(float(i)))
    rover2 = deployment(net, "rover", tmp_path / "r.db")
    net.partition("ground", "rover")
    p2 = rover2.proxy("ground", "x", gsv.Offset)
    assert p2.received == 50 and p2.at(49.0).value == 49.0  # from its own store
    rover2.pump()
    assert p2.received == 50  # cut off: nothing new
    net.heal()
    ground.send_heartbeat()
    settle(net, ground, rover2)
    assert same_history(ground.state_variables["x"], p2)
    assert same_store(ground.store, rover2.store, "x")
    ground.close()
    rover2.close()


def test_a_history_answer_is_whole_while_the_basis_commits_during_it(tmp_path) -> None:
    """A catch-up answer reads how far the store is committed, then the samples: a commit
    between the two (the basis writing live) must not put samples past that mark in the
    answer (the proxy would refuse it as malformed, and a late joiner would never catch up
    while the basis streams). Made deterministic: a commit lands during each read."""
    from gsv.deploy._wire import decode

    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Offset))
    for i in range(10):
        w.update(float(i), gsv.Offset(float(i)))
    real = ground.store.samples
    t = [10.0]

    def racing(*args, **kw):
        w.update(t[0], gsv.Offset(t[0]))  # committed between the mark and the read
        t[0] += 1.0
        return real(*args, **kw)

    ground.store.samples = racing
    answers = ground._serve_history("gsv/ground/hist/x", {"since": "0"})
    msgs = [decode(payload) for _, payload in answers]  # a malformed one raises WireError
    assert msgs[-1].batch.through == 10 and len(msgs[-1].batch) == 10
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "x", gsv.Offset)  # a late joiner, answered while writing
    settle(net, ground, rover)
    ground.store.samples = real
    ground.send_heartbeat()
    settle(net, ground, rover)
    assert rover.stats["rejected_malformed"] == 0
    assert same_history(ground.state_variables["x"], p)
    ground.close()
    rover.close()


def test_a_state_that_changes_hands_needs_another_store(tmp_path) -> None:
    """A store holding a state variable's own estimates cannot hold a proxy of it (the old
    rows would be restored as the mirror, numbered as the other deployment's samples: wrong
    values for good), nor a mirror become a basis: refused, changing nothing."""
    from gsv.deploy import StoreError

    net = MemoryNetwork(0)
    rover = deployment(net, "rover", tmp_path / "r.db")
    w = rover.basis(gsv.StateVariable("x", gsv.Offset))
    for i in range(3):
        w.update(float(i), gsv.Offset(100.0 + i))
    rover.close()
    rover = deployment(net, "rover", tmp_path / "r.db")
    with pytest.raises(StoreError, match="stored here as a basis .* cannot become a proxy"):
        rover.proxy("ground", "x", gsv.Offset)
    assert rover.proxies == {} and rover.store.samples("x").seqs.tolist() == [1, 2, 3]
    p = rover.proxy("ground", "y", gsv.Offset)  # another state: fine
    rover.close()
    rover = deployment(net, "rover", tmp_path / "r.db")  # y's estimator moved here
    with pytest.raises(StoreError, match="stored here as a proxy .* cannot become a basis"):
        rover.basis(gsv.StateVariable("y", gsv.Offset))
    assert p.received == 0
    rover.close()


def test_a_basis_that_lost_its_store_starts_a_new_epoch_and_proxies_follow(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g1.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Offset))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "x", gsv.Offset)
    for i in range(5):
        w.update(float(i), gsv.Offset(1.0))
    settle(net, ground, rover)
    ground.kill()
    fresh = deployment(net, "ground", tmp_path / "g2.db")  # another file: a new epoch
    assert fresh.epoch > ground.epoch
    w2 = fresh.basis(gsv.StateVariable("x", gsv.Offset))
    for i in range(3):
        w2.update(100.0 + i, gsv.Offset(2.0))
    fresh.send_heartbeat()
    settle(net, fresh, rover)
    assert rover.stats["epoch_changes"] == 1
    assert same_history(fresh.state_variables["x"], p)
    fresh.close()
    rover.close()


class _Away(gsv.deploy.Transport):
    """A memory transport whose questions to deployment 'ground' (away: a radio fade) wait
    until the test lets them go, as a Zenoh get waits for its timeout; it counts the
    heartbeats this side publishes."""

    def __init__(self, inner) -> None:
        import threading

        self.inner = inner
        self.release = threading.Event()
        self.waiting = threading.Event()
        self.beats = 0

    def publish(self, key, payload) -> None:
        if key.endswith("/hb"):
            self.beats += 1
        self.inner.publish(key, payload)

    def subscribe(self, pattern, callback):
        return self.inner.subscribe(pattern, callback)

    def serve(self, pattern, handler):
        return self.inner.serve(pattern, handler)

    def query(self, key, parameters, timeout):
        if key.startswith("gsv/ground/"):
            self.waiting.set()
            self.release.wait(min(timeout, 30.0))
            return []
        return self.inner.query(key, parameters, timeout)

    def close(self) -> None:
        self.release.set()
        self.inner.close()


def test_a_catch_up_question_to_a_source_away_never_stops_heartbeats_or_commits(tmp_path):
    """The worker thread asked its catch-up questions itself: while one waited for a source
    away (Zenoh's query timeout, 2 s by default, asked again every silence period), the
    deployment sent no heartbeat and committed nothing of its own estimator's (commit_every
    with max_delay), so its own proxies elsewhere went silent too. The questions now wait on
    their own thread. Bounded: every wait below has a timeout; close() releases the question."""
    import time

    net = MemoryNetwork(0)
    away = _Away(net.transport("rover"))
    rover = Deployment("rover", away, store=tmp_path / "r.db", heartbeat=0.02,
                       commit_every=100, max_delay=0.02, durability="off", query_timeout=30.0)
    try:
        w = rover.basis(gsv.StateVariable("pose", gsv.Offset))
        rover.proxy("ground", "site", gsv.Offset)
        assert away.waiting.wait(10), "the catch-up question was never asked"
        beats = away.beats
        w.update(1.0, gsv.Offset(1.0))
        def committed() -> int:
            return len(rover.store.samples("pose", committed=True).seqs)

        end = time.monotonic() + 20
        while time.monotonic() < end and not (away.beats >= beats + 3 and committed()):
            time.sleep(0.01)
        assert away.beats >= beats + 3, "no heartbeat while a catch-up question waited"
        assert committed() == 1, "the update was not committed"
        assert not away.release.is_set()  # (all of it while the question still waited)
    finally:
        away.release.set()
        rover.close()


def _tf(parent, child, sec, x, nanosec=0):
    return {"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": parent},
            "child_frame_id": child, "transform": {
                "translation": {"x": float(x), "y": 0.0, "z": 0.0},
                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}


def test_a_deployments_ingest_replicates_tf_and_resumes_after_a_kill(tmp_path) -> None:
    """TransformIngest's graph published by a deployment made the ingest's next message fail
    (the deployment claimed the writers of its state variables: WriteAccessError), and a
    bridge of about 50 lines was the workaround. Deployment.ingest() writes through the
    deployment: new frames and a re-parented frame reach the planner's mirror; each
    TFMessage is one transaction (a kill in the middle of one commits none of its frames);
    after a kill -9 the restarted robot resumes every frame, episodes included, and the
    planner loses nothing."""
    net = MemoryNetwork(0)
    robot = deployment(net, "robot", tmp_path / "robot.db")
    planner = deployment(net, "planner", tmp_path / "planner.db")
    ingest = robot.ingest()
    ingest.add([_tf("map", "base", 0, 0.0)], static=True)
    for k in range(10):  # obj: on the table, then in the gripper from k = 5
        ingest.add({"transforms": [_tf("base", "arm", k, 0.1 * k),
                                   _tf("table" if k < 5 else "arm", "obj", k, 1.0)]})
    ingest.add([_tf("base", "table", 0, 2.0)], static=True)
    mirror = planner.proxy_graph("robot", "tf", gsv.Transform)
    settle(net, robot, planner)
    for t in (2.5, 7.5):
        want = ingest.gsv.relationship("map", "obj", t=t).translation
        assert np.allclose(mirror.relationship("map", "obj", t=t).translation, want)
    assert sorted(e.source.name for e in mirror.edges if e.to == "obj") == [
        "tf:arm->obj", "tf:table->obj"]
    with pytest.raises(gsv.InvalidArgumentError):  # a refused message: nothing recorded
        ingest.add({"transforms": [_tf("base", "arm", 10, 1.0),
                                   _tf("nope", "nope", 10, 1.0)]})
    assert len(robot.state_variables["tf:base->arm"]) == 10
    robot.kill()
    robot = deployment(net, "robot", tmp_path / "robot.db")  # restarted on its store
    ingest = robot.ingest()
    obj = sorted(e.source.name for e in ingest.gsv.edges if e.to == "obj")
    assert obj == ["tf:arm->obj", "tf:table->obj"]
    ingest.add([_tf("map", "base", 0, 0.0)], static=True)  # (latched again)
    ingest.add([_tf("base", "table", 0, 2.0)], static=True)
    ingest.add({"transforms": [_tf("base", "arm", 10, 1.0), _tf("arm", "obj", 10, 1.0)]})
    ingest.add([_tf("table", "obj", 12, 1.0)])  # put back: a new episode, its own name
    assert "tf:table->obj#2" in {getattr(e.source, "name", "") for e in ingest.gsv.edges}
    settle(net, robot, planner)
    for t in (2.5, 7.5, 10.0, 12.0):
        want = ingest.gsv.relationship("map", "obj", t=t, per_time=True).translation
        assert np.allclose(mirror.relationship("map", "obj", t=t).translation, want), t
    robot.close()
    planner.close()


def test_a_mirror_of_the_wrong_type_is_told_once_with_the_type_to_pass(tmp_path, caplog):
    """proxy_graph(..., gsv.Offset) of a Transform GSV logged an unhelpful warning at every
    topology message; now once, naming the type to pass (and counted)."""
    net = MemoryNetwork(0)
    robot = deployment(net, "robot", tmp_path / "r.db")
    ingest = robot.ingest()
    ingest.add([_tf("map", "base", 1, 0.0)])
    planner = deployment(net, "planner", tmp_path / "p.db")
    planner.proxy_graph("robot", "tf", gsv.Offset)
    with caplog.at_level("WARNING", logger="gsv.deploy"):
        for k in range(2, 6):
            ingest.add([_tf("base", f"f{k}", k, 0.0)])  # a new topology each time
            settle(net, robot, planner)
    told = [r.getMessage() for r in caplog.records if "mirrors the GSV as" in r.getMessage()]
    assert len(told) == 1 and "proxy_graph('robot', 'tf', gsv.Transform)" in told[0]
    assert planner.stats["rejected_invalid"] >= 4
    robot.close()
    planner.close()


def test_a_clean_close_is_told_apart_from_a_crash(tmp_path, caplog) -> None:
    """After the robot's close() the planner said it was silent and asked it again every
    silence period, as after a kill -9; close() now sends a last heartbeat saying so: the
    source counts as closed (not silent, not asked) until it is heard from anew. A kill
    still goes silent."""
    import time

    net = MemoryNetwork(0)
    planner = deployment(net, "planner", tmp_path / "p.db", heartbeat=0.01)
    for how in ("close", "kill", "close"):
        robot = deployment(net, "robot", tmp_path / "r.db", heartbeat=0.01)
        w = robot.basis(gsv.StateVariable("x", gsv.Offset)) if "x" not in robot.state_variables \
            else robot.writer("x")
        if not planner.proxies:
            planner.proxy("robot", "x", gsv.Offset)
        w.update(float(len(w.state_variable)), gsv.Offset(1.0))
        robot.send_heartbeat()
        settle(net, robot, planner)
        assert not planner.sources["robot"].silent and not planner.sources["robot"].closed
        getattr(robot, how)()
        net.drain()
        planner.pump()
        asked = planner.stats["catch_ups"]
        time.sleep(0.06)  # more than the planner's silence (4 heartbeats)
        planner.tick()
        planner.pump()
        status = planner.sources["robot"]
        assert status.closed == (how == "close") and status.silent == (how == "kill"), status
        if how == "close":
            assert planner.stats["catch_ups"] == asked  # not asked
    planner.close()


def test_a_transaction_commits_all_its_updates_or_none(tmp_path) -> None:
    net = MemoryNetwork(0)
    robot = deployment(net, "robot", tmp_path / "r.db")
    a = robot.basis(gsv.StateVariable("a", gsv.Offset))
    b = robot.basis(gsv.StateVariable("b", gsv.Offset))
    with robot.transaction():
        a.update(1.0, gsv.Offset(1.0))
        b.update(1.0, gsv.Offset(2.0))
        assert robot.store.committed_seq("a") == 0  # not yet: at the end
    assert robot.store.committed_seq("a") == robot.store.committed_seq("b") == 1
    with robot.transaction():
        a.update(2.0, gsv.Offset(1.0))
        robot.kill()  # killed inside: nothing of it committed
    again = deployment(net, "robot", tmp_path / "r.db")
    assert again.store.committed_seq("a") == again.store.committed_seq("b") == 1
    again.close()


# ---------------------------------------------------------------------------------- faults
_VALUES = [gsv.Offset(0.1 * k, variance=0.01 * (k % 2)) for k in range(8)]


def fault_run(seed: int, *, catch_up: bool = True, heartbeats: bool = True,
              tmp_path=None, steps: int = 30) -> bool:
    """One seeded run: a basis writing Offsets (some with a covariance), a proxy following,
    over a network that loses, duplicates and reorders, with partitions and restarts of
    either side; then the faults stop. True when the proxy equals the basis byte for byte
    (history and store)."""
    rng = random.Random(seed)
    net = MemoryNetwork(seed, loss=0.25, duplicate=0.1, reorder=0.3, delay=4)
    gpath, rpath = tmp_path / f"g{seed}.db", tmp_path / f"r{seed}.db"

    def start_ground():
        dep = deployment(net, "ground", gpath, catch_up=catch_up)
        return dep, dep.basis(gsv.StateVariable("x", gsv.Offset))

    def start_rover():
        dep = deployment(net, "rover", rpath, catch_up=catch_up)
        return dep, dep.proxy("ground", "x", gsv.Offset)

    ground, w = start_ground()
    rover, p = start_rover()
    t = 0.0
    for step in range(steps):
        for _ in range(rng.randint(0, 3)):
            t += rng.choice([0.5, 1.0, 1.5])
            w.update(t, rng.choice(_VALUES))
        r = rng.random()
        if r < 0.05:
            ground.kill()
            ground, w = start_ground()
        elif r < 0.10:
            rover.kill()
            rover, p = start_rover()
        elif r < 0.13:
            net.partition("ground", "rover")
        elif r < 0.18:
            net.heal()
        if heartbeats and step % 4 == 0:
            ground.send_heartbeat()
        net.step()
        rover.pump()
    net.heal()
    net.faults()
    for _ in range(3):
        if heartbeats:
            ground.send_heartbeat()
        net.drain()
        rover.pump()
    ok = same_history(ground.state_variables["x"], p) and same_store(
        ground.store, rover.store, "x")
    ground.close()
    rover.close()
    return ok


@pytest.mark.parametrize("first", [0, 50, 100, 150])
def test_seeded_fault_runs_all_converge(tmp_path, first) -> None:
    """200 seeds in four groups (so that the suite's workers share them)."""
    failed = [s for s in range(first, first + 50) if not fault_run(s, tmp_path=tmp_path)]
    assert failed == []


def test_without_catch_up_fault_runs_fail(tmp_path) -> None:
    ok = [fault_run(s, catch_up=False, tmp_path=tmp_path) for s in range(30)]
    assert sum(ok) <= 3, f"{sum(ok)} of 30 converged without catch-up"


def test_without_heartbeats_fault_runs_fail(tmp_path) -> None:
    """Without heartbeats a run whose last samples were lost never learns of them (7 of
    these 60 seeds; gaps before the end are still noticed by the next sample)."""
    ok = [fault_run(s, heartbeats=False, tmp_path=tmp_path) for s in range(60)]
    assert sum(ok) <= 55, f"{sum(ok)} of 60 converged without heartbeats"


# ---------------------------------------------------------------------------------- bad input
def _rover_with_proxy(tmp_path):
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "x", gsv.Transform)
    for i in range(5):
        w.update(float(i), T(float(i), sigma=0.1))
    settle(net, ground, rover)
    return net, ground, rover, p


def _good_message(p, since=5, t=10.0, **change):
    q = T(t, sigma=0.1)
    batch = gsv.timelines.ReplicationBatch(
        "x", "Transform", since, since + 1, np.array([t]), q.params[None],
        q.covariance[None], None, np.array([since + 1]))
    msg = msgpack.unpackb(encode_batch(batch, "ground", change.pop("epoch", 0) or 1))
    msg.update(change)
    return msg


@pytest.mark.parametrize("why, mutate", [
    ("malformed", lambda m, ep: b"\x93\x01\x02"),
    ("malformed", lambda m, ep: msgpack.packb({**m, "gsv": 2})),
    ("malformed", lambda m, ep: msgpack.packb({**m, "epoch": ep})[:-7]),
    ("authority", lambda m, ep: msgpack.packb({**m, "from": "mallory", "epoch": ep})),
    ("invalid", lambda m, ep: msgpack.packb({**m, "epoch": ep, "params": np.full(
        16, np.nan).tobytes()})),
    ("invalid", lambda m, ep: msgpack.packb({**m, "epoch": ep, "params": (
        np.eye(4) * 2).tobytes()})),  # not a rotation
    ("invalid", lambda m, ep: msgpack.packb({**m, "epoch": ep, "cov": (
        -np.eye(6)).tobytes()})),  # not PSD
    ("stale_epoch", lambda m, ep: msgpack.packb({**m, "epoch": ep - 1})),
])
def test_bad_messages_are_rejected_counted_and_change_nothing(tmp_path, why, mutate) -> None:
    net, ground, rover, p = _rover_with_proxy(tmp_path)
    before = p.replication_batch(0)
    msg = _good_message(p)
    ground.transport.publish("gsv/ground/sv/x", mutate(msg, ground.epoch))
    net.drain()
    rover.pump()
    assert rover.stats[f"rejected_{why}"] == 1, rover.stats
    after = p.replication_batch(0)
    assert p.received == 5 and np.array_equal(before.params, after.params)
    assert rover.store.last_seq("x") == 5
    ground.close()
    rover.close()


def test_back_in_time_samples_of_a_strict_basis_are_rejected(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    g = gsv.BasisGSV("G", gsv.Transform)
    g.add_edge("A", "B", gsv.StateVariable("x", gsv.Transform))
    ground.publish_graph(g)
    w = ground.writer("x")
    for i in range(5):
        w.update(float(i), T(float(i)))
    rover = deployment(net, "rover", tmp_path / "r.db")
    pg = rover.proxy_graph("ground", "G", gsv.Transform)
    settle(net, ground, rover)
    assert rover.proxies["x"].received == 5
    msg = _good_message(None, since=5, t=2.0, epoch=ground.epoch)
    msg["cov"] = None
    ground.transport.publish("gsv/ground/sv/x", msgpack.packb(msg))
    net.drain()
    rover.pump()
    assert rover.stats["rejected_back_in_time"] == 1
    assert rover.proxies["x"].received == 5
    assert len(pg.edges) == 1
    ground.close()
    rover.close()


def test_a_second_publisher_of_a_name_is_rejected(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    mallory = deployment(net, "mallory", tmp_path / "m.db")
    rover = deployment(net, "rover", tmp_path / "r.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Offset))
    wm = mallory.basis(gsv.StateVariable("x", gsv.Offset))
    p = rover.proxy("ground", "x", gsv.Offset)
    rover.proxy("mallory", "y", gsv.Offset)  # follows mallory for something else
    for i in range(4):
        w.update(float(i), gsv.Offset(1.0))
        wm.update(float(i), gsv.Offset(666.0))
    settle(net, ground, mallory, rover)
    assert rover.stats["rejected_authority"] >= 4
    assert p.received == 4 and np.all(p.replication_batch(0).params == 1.0)
    # a deployment estimating a name sees another deployment claim it
    wr = rover.basis(gsv.StateVariable("z", gsv.Offset))
    wr.update(0.0, gsv.Offset(0.0))
    wz = ground.basis(gsv.StateVariable("z", gsv.Offset))
    wz.update(0.0, gsv.Offset(1.0))
    ground.send_heartbeat()
    settle(net, ground, rover)
    assert rover.stats["rejected_conflict"] >= 1
    for d in (ground, mallory, rover):
        d.close()


def test_threaded_deployments_replicate_without_pumping(tmp_path) -> None:
    net = MemoryNetwork(0)
    # the memory network delivers when stepped: a thread steps it, bounded in time
    import threading
    import time
    stop = threading.Event()

    def stepper():
        end = time.monotonic() + 20
        while not stop.is_set() and time.monotonic() < end:
            net.step()
            time.sleep(0.001)

    th = threading.Thread(target=stepper, daemon=True)
    th.start()
    ground = Deployment("ground", net.transport("ground"), store=tmp_path / "g.db",
                        heartbeat=0.05, durability="off", commit_every=10)
    rover = Deployment("rover", net.transport("rover"), store=tmp_path / "r.db",
                       heartbeat=0.05, durability="off")
    try:
        w = ground.basis(gsv.StateVariable("x", gsv.Offset))
        p = rover.proxy("ground", "x", gsv.Offset)
        for i in range(95):
            w.update(float(i), gsv.Offset(float(i)))
        # 5 samples wait for commit_every; max_delay publishes them
        assert rover.wait_for(lambda: p.received == 95, timeout=10)
        assert same_history(ground.state_variables["x"], p)
    finally:
        stop.set()
        th.join()
        ground.close()
        rover.close()


def test_restore_keeps_sequence_numbers_and_validates() -> None:
    sv = gsv.StateVariable("a", gsv.Offset, on_duplicate="replace")
    for i in range(5):
        sv.update(float(i), gsv.Offset(float(i)))
    sv.update(2.0, gsv.Offset(20.0))  # replaces: seq 6
    b = sv.replication_batch(0)
    assert list(b.seqs) == [1, 2, 4, 5, 6]
    again = gsv.StateVariable("a", gsv.Offset)
    again.restore(b.seqs, b.times, b.params, through=b.through)
    assert again.at(2.0).value == 20.0 and again.timeline.sequence == 6
    again.update(7.0, gsv.Offset(1.0))
    assert list(again.replication_batch(6).seqs) == [7]
    with pytest.raises(gsv.WriteAccessError):
        again.restore(b.seqs, b.times, b.params)
    fresh = gsv.StateVariable("a", gsv.Offset)
    with pytest.raises(gsv.InvalidArgumentError):
        fresh.restore([2, 1], [0.0, 1.0], [[0.0], [1.0]])
    with pytest.raises(gsv.InvalidRelationshipError):
        fresh.restore([1], [0.0], [[np.nan]])
    assert len(fresh) == 0


_POSES = [T(0.7 * k, 0.05 * k, sigma=0.1 + 0.01 * k) for k in range(12)]


def topology_fault_run(seed: int, tmp_path) -> bool:
    """A published GSV whose edges and dependencies change at random while the network loses,
    duplicates and reorders, and the proxy side restarts: the proxy GSV ends equal to it."""
    rng = random.Random(seed)
    net = MemoryNetwork(seed, loss=0.3, duplicate=0.1, reorder=0.3, delay=3)
    ground = deployment(net, "ground", tmp_path / f"tg{seed}.db")
    g = gsv.BasisGSV("G", gsv.Transform)
    svs = [gsv.StateVariable(f"s{k}", gsv.Transform) for k in range(3)]
    g.add_edge("A", "B", svs[0])
    ground.publish_graph(g)
    writers = [ground.basis(sv) for sv in svs]

    def start_rover():
        dep = deployment(net, "rover", tmp_path / f"tr{seed}.db")
        return dep, dep.proxy_graph("ground", "G", gsv.Transform)

    rover, pg = start_rover()
    nodes = "ABCDE"
    for step in range(20):
        for k, w in enumerate(writers):
            w.update(float(step), _POSES[(step + k) % len(_POSES)])
        r = rng.random()
        if r < 0.35:
            a, b = rng.sample(nodes, 2)
            free = [sv for sv in svs if not any(e.source is sv for e in g.edges)]
            g.add_edge(a, b, rng.choice([rng.choice(free or _POSES), rng.choice(_POSES)]))
        elif r < 0.55 and len(g.edges) > 1:
            g.remove_edge(rng.choice(g.edges))
        elif r < 0.7 and len(g.edges) >= 2:
            e1, e2 = rng.sample(list(g.edges), 2)
            g.set_dependency(e1, e2, np.diag([1e-3] * 3 + [1e-5] * 3))
        elif r < 0.75:
            rover.kill()
            rover, pg = start_rover()
        ground.tick()
        if step % 3 == 0:
            ground.send_heartbeat()
        net.step()
        rover.pump()
    net.faults()
    for _ in range(3):
        ground.send_heartbeat()
        net.drain()
        rover.pump()

    def shape(graph):
        return sorted((e.frm, e.to, str(e.name), str(getattr(e.source, "name", "-")))
                      for e in graph.edges)

    ok = shape(pg) == shape(g) and sorted(pg.nodes) == sorted(g.nodes)
    deps = {(min(a, b), max(a, b)) for a, b in g._dependency_table()}
    ok = ok and len(pg._dependency_table()) == len(deps)
    if ok and len(g.edges) and nx_connected(g, "A", "B"):
        want, got = g.relationship("A", "B", t=15.5), pg.relationship("A", "B", t=15.5)
        ok = bool(np.allclose(got.as_matrix(), want.as_matrix(), atol=1e-9)
                  and np.allclose(got.covariance, want.covariance, atol=1e-12))
    ground.close()
    rover.close()
    return ok


def nx_connected(g, a, b) -> bool:
    try:
        g.derivations(a, b, t=15.5, n=1)
    except (gsv.NoPathError, gsv.UnknownNodeError, gsv.TimelineRangeError):
        return False
    return True


def test_seeded_topology_fault_runs_converge(tmp_path) -> None:
    failed = [s for s in range(30) if not topology_fault_run(s, tmp_path)]
    assert failed == []


_FUZZ_STATE: dict = {}


def _fuzz_target(tmp_path_factory):
    if not _FUZZ_STATE:
        net = MemoryNetwork(0)
        path = tmp_path_factory.mktemp("fuzz")
        ground = deployment(net, "ground", path / "g.db")
        g = gsv.BasisGSV("G", gsv.Transform)
        g.add_edge("A", "B", gsv.StateVariable("x", gsv.Transform))
        ground.publish_graph(g)
        w = ground.writer("x")
        for i in range(3):
            w.update(float(i), T(float(i), sigma=0.1))
        rover = deployment(net, "rover", path / "r.db")
        pg = rover.proxy_graph("ground", "G", gsv.Transform)
        settle(net, ground, rover)
        good = [m for m in (
            encode_batch(ground.state_variables["x"].replication_batch(2), "ground",
                         ground.epoch),)]
        _FUZZ_STATE.update(net=net, ground=ground, rover=rover, pg=pg, good=good)
    return _FUZZ_STATE


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_messages_never_crash_a_deployment_nor_change_it(tmp_path_factory, data) -> None:
    """Random bytes, and valid messages with random bytes changed, cut or added, on any key
    the rover listens to: the rover never raises and its proxies change only by a message
    that is a valid continuation (none here: the basis's last sample is already held)."""
    s = _fuzz_target(tmp_path_factory)
    rover, pg = s["rover"], s["pg"]
    p = rover.proxies["x"]
    before = (p.received, p.replication_batch(0).params.tobytes(), len(pg.edges), pg.tseq)
    base = data.draw(st.sampled_from(s["good"]))
    kind = data.draw(st.sampled_from(["random", "flip", "cut", "append"]))
    if kind == "random":
        payload = data.draw(st.binary(max_size=400))
    elif kind == "flip":
        i = data.draw(st.integers(0, len(base) - 1))
        payload = base[:i] + bytes([base[i] ^ data.draw(st.integers(1, 255))]) + base[i + 1:]
    elif kind == "cut":
        payload = base[:data.draw(st.integers(0, len(base) - 1))]
    else:
        payload = base + data.draw(st.binary(min_size=1, max_size=20))
    key = data.draw(st.sampled_from(["gsv/ground/sv/x", "gsv/ground/hb", "gsv/ground/graph/G",
                                     "gsv/ground/hist/x"]))
    rover._arrived(key, payload)
    rover.pump()
    after = (p.received, p.replication_batch(0).params.tobytes(), len(pg.edges), pg.tseq)
    assert after == before


def test_a_proxy_graph_of_a_gsv_its_source_does_not_publish_is_warned(tmp_path, caplog) -> None:
    """proxy_graph with a misspelt name mirrored nothing, silently: the source's heartbeat
    lists what it publishes, so the mirror warns once, naming the close match."""
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    rover = deployment(net, "rover", tmp_path / "r.db")
    g = gsv.BasisGSV("PGSV1", gsv.Transform)
    g.add_edge("A", "B", T(1.0))
    ground.publish_graph(g)
    pg = rover.proxy_graph("ground", "PGSV1typo", gsv.Transform)
    with caplog.at_level("WARNING", logger="gsv.deploy"):
        for _ in range(2):
            ground.send_heartbeat()
            settle(net, ground, rover)
    warned = [r.getMessage() for r in caplog.records if "does not publish" in r.getMessage()]
    assert len(warned) == 1 and "did you mean 'PGSV1'?" in warned[0], warned
    assert rover.stats["unpublished"] == 1 and len(pg.edges) == 0
    ground.close()
    rover.close()


# ------------------------------------------------------------------------- replaced samples
def _replacing_ground(net, tmp_path):
    """A basis that replaced a sample: t=5 re-estimated (seq 11) after t=0..9 (seqs 1..10)."""
    ground = deployment(net, "ground", tmp_path / "g.db")
    sv = gsv.StateVariable("pos", gsv.Transform, on_duplicate="replace")
    w = ground.basis(sv)
    for i in range(10):
        w.update(float(i), T(float(i)))
    w.update(5.0, T(500.0))  # a smoother's correction of t=5
    return ground, sv, w


def test_a_late_joiner_of_a_basis_that_replaced_a_sample_catches_up(tmp_path) -> None:
    net = MemoryNetwork(3)
    ground, sv, w = _replacing_ground(net, tmp_path)
    net.drain()
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "pos", gsv.Transform)
    settle(net, ground, rover)
    assert rover.stats["rejected_invalid"] == 0, rover.stats
    assert same_history(sv, p) and p.received == 11
    assert p.at(5.0).translation[0] == 500.0
    # the answer holds one sample per time: the replaced one (seq 6) stays out
    (_, payload), = ground._history("gsv/ground/hist/pos", {"since": "0"})
    msg = gsv.deploy.decode(payload)
    assert list(msg.batch.seqs) == [1, 2, 3, 4, 5, 7, 8, 9, 10, 11]
    assert msg.batch.since == 0 and msg.batch.through == 11
    (_, payload), = ground._history("gsv/ground/hist/pos", {"since": "8"})
    assert list(gsv.deploy.decode(payload).batch.seqs) == [9, 10, 11]
    w.update(10.0, T(10.0))
    settle(net, ground, rover)
    assert same_history(sv, p) and rover.stats["applied"] == 11
    rover.close()
    rover = deployment(net, "rover", tmp_path / "r.db")  # restarted from its store
    p = rover.proxy("ground", "pos", gsv.Transform)
    assert same_history(sv, p)
    ground.close()
    rover.close()


def test_history_chunks_leave_replaced_samples_out_and_stay_valid(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db", chunk=3)
    sv = gsv.StateVariable("pos", gsv.Transform, on_duplicate="replace")
    w = ground.basis(sv)
    for i in range(8):
        w.update(float(i), T(float(i)))
    for i in (2, 3, 4, 2):  # seqs 9..12: t=2 twice, so seq 9 is replaced by seq 12
        w.update(float(i), T(100.0 + i))
    replies = ground._history("gsv/ground/hist/pos", {"since": "0"})
    batches = [gsv.deploy.decode(payload).batch for _, payload in replies]
    seqs = np.concatenate([b.seqs for b in batches])
    assert list(seqs) == [1, 2, 6, 7, 8, 10, 11, 12]  # 3, 4, 5 and 9 were replaced later
    assert [b.since for b in batches[1:]] == [b.through for b in batches[:-1]]
    assert batches[0].since == 0 and batches[-1].through == 12
    for b in batches:
        assert len(np.unique(b.times)) == len(b.times)
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "pos", gsv.Transform)
    settle(net, ground, rover)
    assert same_history(sv, p)
    ground.close()
    rover.close()


def test_a_batch_with_two_samples_at_one_time_applies_them_in_sequence_order() -> None:
    # what an older basis sends (its history answers held replaced samples), or live batches
    # joined on arrival: the later sample replaces the earlier one, as in the basis
    basis = gsv.StateVariable("pos", gsv.Transform, on_duplicate="replace")
    for i in range(4):
        basis.update(float(i), T(float(i)))
    basis.update(1.0, T(100.0))
    p = gsv.ProxyStateVariable("pos", gsv.Transform)
    q = [T(float(i)) for i in range(4)] + [T(100.0)]
    batch = gsv.timelines.ReplicationBatch(
        "pos", "Transform", 0, 5, np.array([0.0, 1.0, 2.0, 3.0, 1.0]),
        np.stack([v.params for v in q]), None, None, np.arange(1, 6))
    assert p.receive(batch) == 5
    assert same_history(basis, p)
    assert p.at(1.0).translation[0] == 100.0
    assert p.receive(batch) == 0  # applied already: nothing new
    bad = gsv.timelines.ReplicationBatch(
        "pos", "Transform", 5, 7, np.array([4.0, 5.0]), np.stack([q[0].params] * 2), None,
        None, np.array([7, 6]))
    with pytest.raises(gsv.InvalidArgumentError, match="increase strictly"):
        p.receive(bad)
    assert p.received == 5


def test_applied_counts_each_sequence_number_once_over_overlapping_catch_ups(tmp_path) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "x", gsv.Transform)
    for i in range(10):
        w.update(float(i), T(float(i)))
    settle(net, ground, rover)
    assert p.received == 10 and rover.stats["applied"] == 10
    for i in range(10, 20):
        w.update(float(i), T(float(i)))
    # an answer to an older question (since=0) arrives after the live samples up to 10
    for key, payload in ground._history("gsv/ground/hist/x", {"since": "0"}):
        rover._handle(key, payload, confirmed=True)
    for key, payload in ground._history("gsv/ground/hist/x", {"since": "5"}):
        rover._handle(key, payload, confirmed=True)
    settle(net, ground, rover)
    assert p.received == 20 and rover.stats["applied"] == 20, rover.stats
    ground.close()
    rover.close()


# ------------------------------------------------------------------------- proxies follow the spec
def test_a_proxy_made_before_its_graph_interpolates_as_its_basis(tmp_path, caplog) -> None:
    net = MemoryNetwork(1)
    ground = deployment(net, "ground", tmp_path / "g.db")
    sv = gsv.StateVariable("pos", gsv.Transform, interpolation="hold", window=100.0)
    g = gsv.BasisGSV("G", gsv.Transform)
    g.add_edge("A", "B", sv)
    ground.publish_graph(g)
    w = ground.writer("pos")
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "pos", gsv.Transform)  # first: the linear default
    caplog.set_level("WARNING", logger="gsv.deploy")
    p2 = rover.proxy("ground", "pos", gsv.Transform, interpolation="linear")  # asked for
    assert p2 is p
    pg = rover.proxy_graph("ground", "G", gsv.Transform)
    for i in range(3):
        w.update(float(i), T(10.0 * i))
    settle(net, ground, rover)
    assert p.timeline.interpolation == "hold" and p.timeline.window == 100.0
    want = g.relationship("A", "B", t=0.5).translation
    np.testing.assert_array_equal(pg.relationship("A", "B", t=0.5).translation, want)
    np.testing.assert_array_equal(p.at(0.5).translation, want)
    assert rover.stats["spec_changes"] == 1
    warned = [r.getMessage() for r in caplog.records if "asked for" in r.getMessage()]
    assert len(warned) == 1 and "'linear'" in warned[0] and "'hold'" in warned[0], warned
    settle(net, ground, rover)
    assert len([r for r in caplog.records if "asked for" in r.getMessage()]) == 1  # once
    ground.close()

    # the basis restarts keeping the state otherwise: the proxy (and the compiled paths of
    # its proxy GSV and of a composite holding it) follow
    ground = deployment(net, "ground", tmp_path / "g.db")
    sv = gsv.StateVariable("pos", gsv.Transform, interpolation="linear")
    g = gsv.BasisGSV("G", gsv.Transform)
    g.add_edge("A", "B", sv)
    local = gsv.BasisGSV("L", gsv.Transform)
    local.add_edge("B", "C", T(1.0))
    both = gsv.CompositeGSV("both", [pg, local])
    before = both.relationship("A", "C", t=0.5).translation  # compiled under "hold"
    ground.publish_graph(g)
    settle(net, ground, rover)
    assert p.timeline.interpolation == "linear" and p.timeline.window is None
    assert len(p) == 3 and same_history(sv, p)
    want = g.relationship("A", "B", t=0.5).translation
    assert want[0] == 5.0
    np.testing.assert_array_equal(pg.relationship("A", "B", t=0.5).translation, want)
    np.testing.assert_array_equal(p.at(0.5).translation, want)
    assert both.relationship("A", "C", t=0.5).translation[0] == before[0] + 5.0
    ground.close()
    rover.close()


# ------------------------------------------------------------------------- silent sources
def test_a_silent_source_is_reported_and_asked_until_it_answers(tmp_path, caplog) -> None:
    import time

    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db", heartbeat=0.05, silence=0.2)
    p = rover.proxy("ground", "x", gsv.Transform)
    w.update(0.0, T(0.0))
    settle(net, ground, rover)
    assert p.received == 1
    status = rover.sources["ground"]
    assert not status.silent and status.last_heard is not None and status.silences == 0
    net.partition("ground", "rover")  # nothing passes, queries go unanswered
    for i in range(1, 4):
        w.update(float(i), T(float(i)))
    caplog.set_level("WARNING", logger="gsv.deploy")
    asked = rover.stats["catch_ups"]
    end = time.monotonic() + 1.0
    for _ in range(400):  # about 1 s of pumping: at most one question per 0.2 s
        if time.monotonic() >= end:
            break
        net.drain()
        rover.pump()
        time.sleep(0.0025)
    status = rover.sources["ground"]
    assert status.silent and status.silences == 1 and status.last_heard > 0.2
    assert 2 <= rover.stats["catch_ups"] - asked <= 6, rover.stats  # bounded rate
    assert len([r for r in caplog.records if "is silent" in r.getMessage()]) == 1
    net.heal()
    for _ in range(100):  # bounded: the next question is answered, no new sample needed
        if p.received == 4:
            break
        net.drain()
        rover.pump()
        time.sleep(0.005)
    assert p.received == 4 and not rover.sources["ground"].silent
    with pytest.raises(DeployError, match="silence"):
        deployment(net, "other", tmp_path / "o.db", silence=-1)
    ground.close()
    rover.close()


def test_a_restart_restores_only_what_the_window_keeps(tmp_path, monkeypatch) -> None:
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("x", gsv.Transform, window=10.0))
    for i in range(200):
        w.update(float(i), T(float(i)))
    ground.close()
    read = []  # how many samples each read of the store returned

    def counting(original):
        def counted(self, *a, **kw):
            got = original(self, *a, **kw)
            read.append(len(got.seqs))
            return got
        return counted

    monkeypatch.setattr(Store, "samples", counting(Store.samples))
    monkeypatch.setattr(Store, "recent", counting(Store.recent))
    ground = deployment(net, "ground", tmp_path / "g.db")
    sv = gsv.StateVariable("x", gsv.Transform, window=10.0)
    w = ground.basis(sv)
    assert sum(read) <= 12, read  # not the 200 stored (the chunk before the window at most)
    monkeypatch.undo()
    assert len(sv) == 11 and list(sv.times) == [float(t) for t in range(189, 200)]
    assert sv.timeline.sequence == 200
    w.update(200.0, T(200.0))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "x", gsv.Transform)  # a late joiner gets all 201 from the store
    settle(net, ground, rover)
    assert p.received == 201 and len(p) == 201
    assert list(ground.store.samples("x").seqs) == list(range(1, 202))
    ground.close()
    rover.close()


# ------------------------------------------------------------------------- what is told
def _told(caplog, dep: str, text: str) -> list[str]:
    """The messages deployment ``dep`` logged on ``gsv.deploy`` that contain ``text``."""
    return [r.getMessage() for r in caplog.records
            if r.name == "gsv.deploy" and r.getMessage().startswith(f"{dep}: ")
            and text in r.getMessage()]


def _beat(net, *deps, rounds: int = 1) -> None:
    """``rounds`` heartbeats of every deployment in ``deps``, delivered and applied."""
    for _ in range(rounds):
        for d in deps:
            d.send_heartbeat()
        settle(net, *deps, rounds=1)


def test_a_proxy_of_a_state_variable_its_source_does_not_estimate_is_warned_once(
        tmp_path, caplog) -> None:
    """proxy() with a misspelt name received nothing, silently: the source's heartbeat lists
    the state variables it estimates, so the proxy warns once, naming the close match."""
    caplog.set_level("WARNING", logger="gsv.deploy")
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("orbit.mars", gsv.Transform))
    ground.basis(gsv.StateVariable("arm", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "orbit.mras", gsv.Transform)
    good = rover.proxy("ground", "arm", gsv.Transform)  # listed: no warning
    w.update(0.0, T(0.0))
    _beat(net, ground, rover, rounds=3)
    warned = _told(caplog, "rover", "estimates no state variable")
    assert len(warned) == 1, warned
    assert "'orbit.mras'" in warned[0] and "did you mean 'orbit.mars'?" in warned[0]
    assert "'arm'" in warned[0]  # what it does estimate
    assert rover.stats["unestimated"] == 1 and p.received == 0 and good.received == 0
    ground.close()
    rover.close()


def test_a_proxy_of_a_source_never_heard_is_warned_once_naming_those_heard(
        tmp_path, caplog) -> None:
    """A misspelt source was silent: once another deployment's heartbeats have been heard
    for a few periods (three of them) and none came from the named source, one warning
    names the sources heard, with the close match."""
    caplog.set_level("WARNING", logger="gsv.deploy")
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    ground.basis(gsv.StateVariable("orbit.mars", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db")
    rover.proxy("grond", "orbit.mars", gsv.Transform)  # follows nothing else
    _beat(net, ground, rover, rounds=2)
    assert _told(caplog, "rover", "no deployment named") == []  # not yet: only two periods
    _beat(net, ground, rover, rounds=4)
    warned = _told(caplog, "rover", "no deployment named 'grond'")
    assert len(warned) == 1, warned
    assert "did you mean 'ground'?" in warned[0] and "proxy('grond', 'orbit.mars')" in warned[0]
    assert rover.stats["unheard_sources"] == 1
    # the real source claims the name the proxy follows from 'grond': told once, counted
    assert rover.stats["rival_claims"] == 6
    claims = _told(caplog, "rover", "claims to estimate 'orbit.mars'")
    assert len(claims) == 1 and "'grond'" in claims[0] and "never heard" in claims[0], claims
    ground.close()
    rover.close()


def test_samples_from_a_deployment_that_is_not_the_proxys_source_are_told_once(
        tmp_path, caplog) -> None:
    """The rejection of samples from a deployment that is not the proxy's source says which
    source the proxy follows and which one sent them, once per (sender, name); every
    rejected message is counted."""
    caplog.set_level("WARNING", logger="gsv.deploy")
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("orbit.mars", gsv.Transform))
    wx = ground.basis(gsv.StateVariable("x", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("grond", "orbit.mars", gsv.Transform)
    px = rover.proxy("ground", "x", gsv.Transform)  # so the rover hears the ground's samples
    for i in range(3):
        w.update(float(i), T(float(i)))
        wx.update(float(i), T(float(i)))
        settle(net, ground, rover, rounds=1)
    assert rover.stats["rejected_authority"] == 3 and p.received == 0 and px.received == 3
    warned = _told(caplog, "rover", "rejected (authority)")
    assert len(warned) == 1, warned
    assert ("deployment 'ground' claims to estimate 'orbit.mars'" in warned[0]
            and "follows 'orbit.mars' from deployment 'grond'" in warned[0]
            and "proxy('ground', 'orbit.mars')" in warned[0]), warned
    ground.close()
    rover.close()


def test_a_proxy_of_another_relationship_type_is_warned_once(tmp_path, caplog) -> None:
    """A proxy declared with the wrong type was refused on every catch-up, each logged: now
    one warning names both types and the fix; the refusals are counted; heartbeats no longer
    ask again for a history that would be refused again."""
    caplog.set_level("WARNING", logger="gsv.deploy")
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    w = ground.basis(gsv.StateVariable("orbit.mars", gsv.Transform))
    rover = deployment(net, "rover", tmp_path / "r.db")
    p = rover.proxy("ground", "orbit.mars", gsv.Offset)
    w.update(0.0, T(0.0))
    _beat(net, ground, rover)
    asked = rover.stats["catch_ups"]
    for i in range(1, 4):
        w.update(float(i), T(float(i)))
        _beat(net, ground, rover)
    warned = _told(caplog, "rover", "holds Offset")
    assert len(warned) == 1, warned
    assert ("gsv.Offset" in warned[0] and "as a Transform" in warned[0]
            and "make the proxy with gsv.Transform" in warned[0]), warned
    assert rover.stats["rejected_type"] >= 4 and rover.stats["rejected_invalid"] == 0
    assert rover.stats["catch_ups"] == asked and p.received == 0
    assert _told(caplog, "rover", "rejected (") == []  # the one warning only
    ground.close()
    rover.close()


def test_two_deployments_estimating_one_state_are_each_told_once(tmp_path, caplog) -> None:
    """Two deployments that both estimate a state hear each other's heartbeats, though
    neither follows the other: each warns once naming both; a third that follows the state
    from one of them and hears the other claim it warns once naming both too."""
    caplog.set_level("WARNING", logger="gsv.deploy")
    net = MemoryNetwork(0)
    ground = deployment(net, "ground", tmp_path / "g.db")
    orbiter = deployment(net, "orbiter", tmp_path / "o.db")
    rover = deployment(net, "rover", tmp_path / "r.db")
    wg = ground.basis(gsv.StateVariable("orbit.mars", gsv.Transform))
    wo = orbiter.basis(gsv.StateVariable("orbit.mars", gsv.Transform))
    p = rover.proxy("ground", "orbit.mars", gsv.Transform)
    wg.update(0.0, T(1.0))
    wo.update(0.0, T(2.0))
    _beat(net, ground, orbiter, rover, rounds=3)
    for me, other in (("ground", "orbiter"), ("orbiter", "ground")):
        warned = _told(caplog, me, "claims to estimate 'orbit.mars'")
        assert len(warned) == 1, warned
        assert f"deployment {other!r} claims" in warned[0] and f"deployment, {me!r}" in warned[0]
    assert ground.stats["rejected_conflict"] == 3 and orbiter.stats["rejected_conflict"] == 3
    warned = _told(caplog, "rover", "claims to estimate 'orbit.mars'")
    assert len(warned) == 1, warned
    assert ("deployment 'orbiter' claims" in warned[0]
            and "follows 'orbit.mars' from deployment 'ground'" in warned[0]), warned
    assert rover.stats["rival_claims"] == 3
    assert p.received == 1 and p.at(0.0).translation[0] == 1.0  # the ground's
    for d in (ground, orbiter, rover):
        d.close()
