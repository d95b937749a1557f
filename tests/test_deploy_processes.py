"""Deployments in separate OS processes over real Zenoh on 127.0.0.1 (tests/deploy_worker.py):
late join, ``kill -9`` of the proxy and of the basis mid-stream, a link cut. After each, the
proxy's store equals the basis's byte for byte (same samples, same sequence numbers) and the
rover's composite answer equals the same query made in one process from the basis's data.
Every process, wait and thread here is bounded in time."""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import gsv
from gsv.deploy import Store

pytest.importorskip("zenoh")

WORKER = Path(__file__).with_name("deploy_worker.py")
sys.path.insert(0, str(WORKER.parent))
import deploy_worker  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# Workers are forked from one fork server per test process, which imported what deploy_worker
# uses (gsv with numpy and SciPy, Zenoh) once: each worker is still its own OS process, with its
# own Zenoh session and store connection, killed with SIGKILL, but starts in about 20 ms
# instead of a second of imports. (Python 3.11's fork server imports its preload before it
# sets sys.path, so the preload names installed packages; each worker then imports
# deploy_worker itself, from the parent's sys.path.)
if "forkserver" not in multiprocessing.get_all_start_methods():  # (Windows: nor SIGKILL)
    pytest.skip("deployment processes need a POSIX fork server", allow_module_level=True)
_FORK = multiprocessing.get_context("forkserver")
_FORK.set_forkserver_preload(["gsv", "gsv.deploy", "zenoh"])


class Proc:
    """A worker process (deploy_worker.child) whose output goes, line by line, to a file."""

    def __init__(self, log: Path, *args: str) -> None:
        self.log = log
        self.role = args[0]
        self.p = _FORK.Process(target=deploy_worker.child, args=(list(args), str(log)))
        self.p.start()

    @property
    def lines(self) -> list[str]:
        try:
            return self.log.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            return []

    def wait_line(self, prefix: str, timeout: float = 30) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            exited = self.p.exitcode is not None  # before reading: all it wrote is there
            for line in self.lines:
                if line.startswith(prefix):
                    return line
            if exited:
                break
            time.sleep(0.01)
        raise AssertionError(f"no line {prefix!r} from the {self.role}: {self.lines[-20:]}")

    def kill9(self) -> None:
        self.p.kill()  # SIGKILL
        self.p.join(timeout=10)
        assert self.p.exitcode == -signal.SIGKILL, self.p.exitcode

    def wait(self, timeout: float = 60) -> int | None:
        """The exit code (None: still running after ``timeout`` seconds)."""
        self.p.join(timeout=timeout)
        return self.p.exitcode

    def stop(self) -> None:
        if self.p.exitcode is None:
            self.p.kill()
            self.p.join(timeout=10)


class Relay:
    """A TCP relay on 127.0.0.1 between the rover and the ground: ``cut()`` drops every
    connection and refuses new ones until ``heal()`` (a link cut the transport must survive);
    ``stall()`` stops forwarding but keeps every connection open (and accepts new ones, which
    stall too) until ``thaw()``: a link outage TCP does not see (a radio fade, a dead router),
    with the senders' buffers filling up. A stall ends by itself after 60 s."""

    def __init__(self, target: int) -> None:
        self.target = target
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.1)
        self.port = int(self.sock.getsockname()[1])
        self.open = True
        self.stopped = False
        self.stalled_until = 0.0  # time.monotonic() before which nothing is forwarded
        self.conns: list[socket.socket] = []
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def _accept(self) -> None:
        end = time.monotonic() + 120
        while not self.stopped and time.monotonic() < end:
            try:
                a, _ = self.sock.accept()
            except (TimeoutError, OSError):
                continue
            if not self.open:
                a.close()
                continue
            try:
                b = socket.create_connection(("127.0.0.1", self.target), timeout=2)
            except OSError:
                a.close()
                continue
            with self.lock:
                self.conns += [a, b]
            for x, y in ((a, b), (b, a)):
                threading.Thread(target=self._pipe, args=(x, y), daemon=True).start()

    def _hold(self) -> None:
        """Wait (bounded) while the relay stalls."""
        while time.monotonic() < self.stalled_until and not self.stopped:
            time.sleep(0.01)

    def _pipe(self, x: socket.socket, y: socket.socket) -> None:
        x.settimeout(None)
        with contextlib.suppress(OSError):
            while True:
                self._hold()  # (not reading: the sender's socket buffers fill up)
                data = x.recv(65536)
                if not data:
                    break
                self._hold()
                y.sendall(data)
        for s in (x, y):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)

    def cut(self) -> None:
        self.open = False
        with self.lock:
            for c in self.conns:
                with contextlib.suppress(OSError):
                    c.shutdown(socket.SHUT_RDWR)
                c.close()
            self.conns.clear()

    def heal(self) -> None:
        self.open = True

    def stall(self) -> None:
        self.stalled_until = time.monotonic() + 60

    def thaw(self) -> None:
        self.stalled_until = 0.0

    def close(self) -> None:
        self.stopped = True
        self.cut()
        self.sock.close()
        self.thread.join(timeout=5)


def ground_args(store: Path, port: int, total: int, rate: float = 0, burst: int = 0):
    return ["ground", str(store), "--listen", f"tcp/127.0.0.1:{port}", "--total", str(total),
            "--rate", str(rate), "--burst", str(burst)]


def rover_args(store: Path, port: int | None, connect: int, total: int, out: Path):
    listen = [] if port is None else ["--listen", f"tcp/127.0.0.1:{port}"]
    return ["rover", str(store), *listen, "--connect", f"tcp/127.0.0.1:{connect}", "--total",
            str(total), "--out", str(out)]


def check(tmp: Path, total: int) -> None:
    """The rover's store holds the ground's samples byte for byte, sequence numbers 1..total
    once each, and its composite's answer equals the same query in one process."""
    g, r = Store(tmp / "g.db"), Store(tmp / "r.db")
    try:
        a, b = g.samples("orbit"), r.samples("orbit")
        assert list(a.seqs) == list(range(1, total + 1))  # none lost, none repeated
        assert np.all(np.diff(a.times) > 0)
        assert np.array_equal(a.seqs, b.seqs) and np.array_equal(a.times, b.times)
        assert np.array_equal(a.params, b.params) and np.array_equal(a.covariances,
                                                                      b.covariances)
        arm = r.samples("arm")
        orbit_sv = gsv.StateVariable("orbit", gsv.Transform)
        orbit_sv.restore(a.seqs, a.times, a.params, a.covariances)
        arm_sv = gsv.StateVariable("arm", gsv.Transform)
        arm_sv.restore(arm.seqs, arm.times, arm.params, arm.covariances)
    finally:
        g.close()
        r.close()
    bgsv4 = gsv.BasisGSV("BGSV4", gsv.Transform)
    bgsv4.add_edge("L", "D", arm_sv)
    one = gsv.CompositeGSV("one", [bgsv4, deploy_worker.pgsv1(orbit_sv)])
    got = np.load(tmp / "answer.npz")
    want = one.relationship("D", "E", t=got["t"])
    np.testing.assert_allclose(got["m"], want.as_matrix(), rtol=1e-15, atol=1e-9)
    np.testing.assert_allclose(got["c"], want.covariance, rtol=1e-12, atol=1e-18)


@pytest.fixture
def procs(tmp_path):
    started: list[Proc] = []

    def start(*args: str) -> Proc:
        p = Proc(tmp_path / f"{args[0]}-{len(started)}.log", *args)
        started.append(p)
        return p

    yield start
    for p in started:
        p.stop()


def finish(tmp: Path, ground: Proc, rover: Proc) -> None:
    assert rover.wait(timeout=90) == 0, rover.lines[-20:]
    (tmp / "g.db.stop").touch()
    assert ground.wait(timeout=30) == 0, ground.lines[-20:]


def test_late_join_after_5000_samples(tmp_path, procs) -> None:
    pg, pr = free_port(), free_port()
    ground = procs(*ground_args(tmp_path / "g.db", pg, 6000, rate=2000, burst=5000))
    ground.wait_line("ground at 5000")
    rover = procs(*rover_args(tmp_path / "r.db", pr, pg, 6000, tmp_path / "answer.npz"))
    finish(tmp_path, ground, rover)
    check(tmp_path, 6000)


def test_kill_9_of_the_proxy_mid_stream(tmp_path, procs) -> None:
    pg, pr = free_port(), free_port()
    ground = procs(*ground_args(tmp_path / "g.db", pg, 3000, rate=1500))
    rover = procs(*rover_args(tmp_path / "r.db", pr, pg, 3000, tmp_path / "answer.npz"))
    rover.wait_line("rover has")
    time.sleep(0.2)  # what it received is committed to its store (every max_delay, 50 ms)
    rover.kill9()
    rover = procs(*rover_args(tmp_path / "r.db", pr, pg, 3000, tmp_path / "answer.npz"))
    line = rover.wait_line("rover start")
    assert int(line.split()[-1]) > 0  # it answered from its own store at once
    finish(tmp_path, ground, rover)
    check(tmp_path, 3000)


def test_kill_9_of_the_basis_mid_stream(tmp_path, procs) -> None:
    pg, pr = free_port(), free_port()
    ground = procs(*ground_args(tmp_path / "g.db", pg, 3000, rate=1500))
    rover = procs(*rover_args(tmp_path / "r.db", pr, pg, 3000, tmp_path / "answer.npz"))
    ground.wait_line("ground at 1000")
    ground.kill9()
    ground = procs(*ground_args(tmp_path / "g.db", pg, 3000, rate=1500))
    line = ground.wait_line("ground start")
    assert int(line.split()[-1]) >= 1000  # resumed from its store
    finish(tmp_path, ground, rover)
    check(tmp_path, 3000)


def test_a_link_cut_and_healed(tmp_path, procs) -> None:
    pg = free_port()
    ground = procs(*ground_args(tmp_path / "g.db", pg, 3000, rate=1500))
    relay = Relay(pg)
    try:
        # the rover listens nowhere: the ground cannot reach it but through the relay
        rover = procs(*rover_args(tmp_path / "r.db", None, relay.port, 3000,
                                  tmp_path / "answer.npz"))
        ground.wait_line("ground at 1000")
        relay.cut()
        ground.wait_line("ground at 2000")
        relay.heal()
        finish(tmp_path, ground, rover)
    finally:
        relay.close()
    check(tmp_path, 3000)
    done = dict(kv.split("=") for kv in rover.wait_line("rover done").split()[2:])
    assert int(done["catch_ups"]) >= 2, done  # on start, and after the cut


def test_a_stalled_link_never_blocks_the_writer_and_the_proxy_catches_up_after(tmp_path) -> None:
    """A 12 s stall with the TCP connections left open (longer than Zenoh's 10 s lease and its
    5 s block/wait_before_close): the basis's update_many never waits for the link (it waited
    5 s with congestion control BLOCK), the proxy says its source is silent and keeps asking,
    and after the thaw it catches up without a new live sample (replication used to stop for
    good)."""
    from gsv.deploy import ZenohTransport

    pg = free_port()
    ground = gsv.Deployment("ground", ZenohTransport(listen=[f"tcp/127.0.0.1:{pg}"]),
                            store=tmp_path / "g.db", heartbeat=0.1, durability="off")
    relay = Relay(pg)
    rover = gsv.Deployment("rover", ZenohTransport(connect=[f"tcp/127.0.0.1:{relay.port}"]),
                           store=tmp_path / "r.db", heartbeat=0.1, durability="off")
    try:
        w = ground.basis(gsv.StateVariable("pos", gsv.Transform))
        p = rover.proxy("ground", "pos", gsv.Transform)
        batch = deploy_worker._transform(np.arange(100))  # 100 samples with covariances
        t = [0.0]

        def write(seconds: float) -> int:
            """Write 100 samples every 10 ms for ``seconds``; how many batches were written."""
            written = 0
            end = time.monotonic() + seconds
            for _ in range(int(seconds * 200)):  # bounded in count as in time
                if time.monotonic() >= end:
                    break
                w.update_many(t[0] + np.arange(100) * 1e-4, batch)
                written += 1
                t[0] += 0.01
                time.sleep(0.01)
            return written

        w.update(-1.0, deploy_worker._transform(0))
        assert rover.wait_for(lambda: p.received == 1, timeout=30), rover.stats
        assert not rover.sources["ground"].silent
        write(1.0)
        relay.stall()
        written = write(12.0)
        silent = rover.sources["ground"]
        relay.thaw()
        # the estimator kept writing through the stall (about 600 batches of 100; with
        # congestion control BLOCK each write waited up to 5 s for the link: 3 batches)
        assert written > 50, written
        assert silent.silent and silent.last_heard is not None and silent.last_heard > 5
        probes = rover.stats["catch_ups"]
        total = w.state_variable.timeline.sequence
        # no new sample: the proxy catches up by asking
        assert rover.wait_for(lambda: p.received == total, timeout=60), (
            p.received, total, dict(rover.stats))
        assert rover.stats["catch_ups"] > probes
        status = rover.sources["ground"]
        assert not status.silent and status.silences >= 1, status
        assert np.array_equal(p.times, w.state_variable.times)
    finally:
        rover.close()
        ground.close()
        relay.close()
