"""Deployments between two OS processes over Zenoh on 127.0.0.1: what gsv adds to the transport.

- latency at 100 Hz and 1 kHz: a basis deployment updates a Transform state variable (with
  covariance, each update committed to its SQLite store before it is published); the proxy
  deployment in the other process timestamps each sample when it is applied. The sample's time
  is the writer's wall clock just before ``update`` (both processes read the same kernel clock),
  so the latency is update call -> store commit -> Zenoh -> decode -> validation -> proxy holds
  it; median and p99 after a warm-up;
- sustained throughput: the basis writes as fast as it can for a few seconds (one ``update`` per
  sample, committing every 1000; and ``update_many`` of 100), the proxy counts what it applies;
- catch-up: the basis holds 100 000 samples before the proxy starts; time from the proxy's
  Deployment to holding all of them;
- restart: the basis is killed with SIGKILL and started again; time from its Deployment being
  up (store reopened, history restored) to the proxy holding its first new sample.

Goals (issue 12): median latency <= 0.5 ms at 1 kHz, sustained >= 20 000 samples/s, catch-up
>= 50 000 samples/s. The transport floor (plain ZenohTransport, no Deployment) is
benchmarks/deploy_floor.py. Run: ``.venv/bin/python benchmarks/deploy.py [--seconds 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from typing import Any

import msgpack
import numpy as np

import gsv
from gsv.deploy import NatsTransport, ZenohTransport


def _free() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _transport(endpoint: str, listen: bool) -> gsv.deploy.Transport:
    """Zenoh on a loopback endpoint, or NATS when the endpoint is a ``nats://`` URL."""
    if endpoint.startswith("nats://"):
        return NatsTransport([endpoint])
    return ZenohTransport(listen=[endpoint]) if listen else ZenohTransport(connect=[endpoint])


def _value(n: int = 1) -> gsv.Transform:
    return gsv.Transform.from_components(
        translation=np.tile([1.0, 2.0, 3.0], (n, 1)) if n > 1 else [1.0, 2.0, 3.0],
        covariance=np.tile(np.eye(6) * 1e-4, (n, 1, 1)) if n > 1 else np.eye(6) * 1e-4)


# ---------------------------------------------------------------------------------- children
def basis(a: argparse.Namespace) -> None:
    dep = gsv.Deployment("bench", _transport(a.listen, True), store=a.store,
                         heartbeat=0.2, commit_every=a.commit_every)
    sv = gsv.StateVariable("x", gsv.Transform)
    w = dep.basis(sv)
    print(json.dumps({"ready": time.time(), "held": len(sv)}), flush=True)
    v = _value()
    t_last = sv.latest_time() if len(sv) else 0.0
    if a.mode == "fill":
        vs = _value(1000)
        for k in range(a.count // 1000):
            w.update_many(np.arange(k * 1000, (k + 1) * 1000, dtype=float) + 1.0, vs)
        dep.flush()
        print(json.dumps({"filled": a.count}), flush=True)
    else:
        time.sleep(a.wait)  # the proxy meets us: what follows is live
        start = time.monotonic()
        n = 0
        spent: list[float] = []
        if a.mode == "rate":
            while n < a.count:
                t = max(time.time(), t_last + 1e-6)
                c0 = time.perf_counter()
                w.update(t, v)
                spent.append(time.perf_counter() - c0)
                t_last = t
                n += 1
                lag = start + n / a.rate - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
        elif a.mode == "flood":
            while time.monotonic() - start < a.seconds:
                t = max(time.time(), t_last + 1e-6)
                w.update(t, v)
                t_last = t
                n += 1
        elif a.mode == "batches":
            vs = _value(100)
            while time.monotonic() - start < a.seconds:
                t0 = max(time.time(), t_last + 1e-6)
                tt = t0 + np.arange(100) * 1e-6
                w.update_many(tt, vs)
                t_last = float(tt[-1])
                n += 100
        dep.flush()
        print(json.dumps({"wrote": n, "seconds": time.monotonic() - start,
                          "update_ms": float(np.median(spent) * 1e3) if spent else None}),
              flush=True)
    end = time.monotonic() + a.linger
    while time.monotonic() < end and not os.path.exists(a.store + ".stop"):
        time.sleep(0.02)
    dep.close()


def proxy(a: argparse.Namespace) -> None:
    # the transport's hand-over, timed: (arrival - sample time) is the basis's update, commit
    # and publish plus Zenoh; the rest of the latency is the proxy's decoding and checking
    arrived: list[float] = []
    hand_over = gsv.Deployment._arrived

    def stamped(self: gsv.Deployment, key: str, payload: bytes) -> None:
        now = time.time()
        m = msgpack.unpackb(payload)
        if m.get("kind") == "samples" and m["times"]:
            arrived.append(now - float(np.frombuffer(m["times"], "<f8")[-1]))
        hand_over(self, key, payload)

    gsv.Deployment._arrived = stamped  # type: ignore[method-assign]
    t_made = time.time()
    dep = gsv.Deployment("proxy", _transport(a.connect, False), store=a.store,
                         heartbeat=0.2)
    p = dep.proxy("bench", "x", gsv.Transform)
    lat: list[np.ndarray] = []
    first: list[float] = []
    last = [0.0]
    recv = p.receive

    def timed(batch: gsv.timelines.ReplicationBatch) -> int:
        added = recv(batch)
        now = time.time()
        if added and len(batch):
            lat.append(now - np.asarray(batch.times)[-added:])
            if not first:
                first.append(now)
            last[0] = now
        return added

    p.receive = timed  # type: ignore[method-assign]

    print(json.dumps({"ready": time.time()}), flush=True)
    if a.count:
        ok = dep.wait_for(lambda: p.received >= a.count, timeout=a.timeout)
    else:  # until nothing new for a second after the first sample
        ok = dep.wait_for(lambda: bool(first) and time.time() - last[0] > 1.0,
                          timeout=a.timeout)
    t_done = last[0] if not a.count else time.time()
    x = np.concatenate(lat) if lat else np.zeros(0)
    out = {"ok": ok, "received": p.received, "made": t_made, "done": t_done,
           "first": first[0] if first else None}
    if len(x):
        warm = x[len(x) // 10:]
        out.update(median_ms=float(np.median(warm) * 1e3),
                   p99_ms=float(np.percentile(warm, 99) * 1e3))
        if arrived:  # update + commit + publish + Zenoh: the rest is the proxy's
            out["arrive_ms"] = float(np.median(arrived[len(arrived) // 10:]) * 1e3)
    print(json.dumps(out), flush=True)
    dep.close()


# ---------------------------------------------------------------------------------- parent
def _spawn(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, os.path.abspath(__file__), *args],
                            stdout=subprocess.PIPE, text=True)


def _json(p: subprocess.Popen[str], key: str, timeout: float = 120) -> dict:
    end = time.monotonic() + timeout
    assert p.stdout is not None
    while time.monotonic() < end:
        line = p.stdout.readline()
        if not line:
            break
        try:
            d = json.loads(line)
        except json.JSONDecodeError:
            continue
        if key in d:
            return d
    raise RuntimeError(f"no {key!r} from {p.args}")


def _pair(tmp: str, tag: str, basis_args: list[str], count: int,
          fresh: Any) -> tuple[dict, dict]:
    ep = fresh()
    store = os.path.join(tmp, f"{tag}-b.db")
    b = _spawn("basis", "--listen", ep, "--store", store, *basis_args)
    pr = _spawn("proxy", "--connect", ep, "--store", os.path.join(tmp, f"{tag}-p.db"),
                "--count", str(count))
    try:
        res = _json(pr, "ok")
        wrote = _json(b, "wrote")
    finally:
        open(store + ".stop", "w").close()
        for p in (b, pr):
            p.wait(timeout=30)
    return res, wrote


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("role", nargs="?", default="main")
    ap.add_argument("--listen")
    ap.add_argument("--connect")
    ap.add_argument("--store")
    ap.add_argument("--mode", default="rate")
    ap.add_argument("--rate", type=float, default=1000)
    ap.add_argument("--count", type=int, default=3000)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--wait", type=float, default=2.0)
    ap.add_argument("--linger", type=float, default=60)
    ap.add_argument("--timeout", type=float, default=60)
    ap.add_argument("--commit-every", type=int, default=1)
    ap.add_argument("--transport", choices=["zenoh", "both"], default="both",
                    help="both: also through a NATS server when nats-server is installed")
    a = ap.parse_args()
    if a.role == "basis":
        return basis(a)
    if a.role == "proxy":
        return proxy(a)
    with tempfile.TemporaryDirectory() as tmp:
        for sub in ("zenoh", "nats"):
            os.mkdir(os.path.join(tmp, sub))
        tables = [("Zenoh, peer to peer", measure(a, os.path.join(tmp, "zenoh"), _free))]
        server = None if a.transport == "zenoh" else _nats_server(tmp)
        if server is not None:
            try:
                tables.append(("NATS, through nats-server",
                               measure(a, os.path.join(tmp, "nats"), lambda: server[1])))
            finally:
                server[0].terminate()
                server[0].wait(timeout=10)
    print(f"gsv {gsv.__version__} deployments, two processes on 127.0.0.1")
    for title, rows in tables:
        width = max(len(r[0]) for r in rows)
        print(f"{title}:")
        for name, value, goal in rows:
            print(f"  {name:<{width}}  {value:<48} {goal}")


def measure(a: argparse.Namespace, tmp: str, fresh: Any) -> list[tuple[str, str, str]]:
    """Every row, over the transport whose endpoints ``fresh()`` gives."""
    rows = []
    for hz in (100, 1000):
        n = int(hz * a.seconds)
        r, wr = _pair(tmp, f"lat{hz}", ["--mode", "rate", "--rate", str(hz), "--count",
                                        str(n)], n, fresh)
        rows.append((f"latency at {hz} Hz, median / p99", f"{r['median_ms']:.3f} / "
                     f"{r['p99_ms']:.3f} ms", "<= 0.5 ms median" if hz == 1000 else ""))
        rows.append(("  of which: update (commit, publish) / to arrival",
                     f"{wr['update_ms']:.3f} / {r.get('arrive_ms', float('nan')):.3f} ms",
                     ""))
    for mode, label in (("flood", "update per sample, commit every 1000"),
                        ("batches", "update_many of 100")):
        # the proxy waits for as many as the basis wrote: count is a bound, it stops on
        # the basis's report
        ep = fresh()
        store = os.path.join(tmp, f"{mode}-b.db")
        b = _spawn("basis", "--listen", ep, "--store", store, "--mode", mode, "--seconds",
                   str(a.seconds), "--commit-every", "1000")
        pr = _spawn("proxy", "--connect", ep, "--store", os.path.join(tmp, f"{mode}-p.db"),
                    "--count", "0", "--timeout", str(a.seconds + 30))
        wrote = _json(b, "wrote")
        res = _json(pr, "ok", timeout=a.seconds + 40)
        open(store + ".stop", "w").close()
        for p in (b, pr):
            p.wait(timeout=30)
        span = res["done"] - res["first"]
        rows.append((f"sustained, {label}",
                     f"{wrote['wrote'] / wrote['seconds']:,.0f}/s written, "
                     f"{res['received'] / span:,.0f}/s applied "
                     f"({res['received']} of {wrote['wrote']})", ">= 20 000/s"))
    # catch-up of 100 000 samples
    ep = fresh()
    store = os.path.join(tmp, "cu-b.db")
    b = _spawn("basis", "--listen", ep, "--store", store, "--mode", "fill", "--count",
               "100000", "--commit-every", "1000")
    _json(b, "filled")
    pr = _spawn("proxy", "--connect", ep, "--store", os.path.join(tmp, "cu-p.db"),
                "--count", "100000")
    res = _json(pr, "ok")
    open(store + ".stop", "w").close()
    b.wait(timeout=30)
    pr.wait(timeout=30)
    span = res["done"] - res["made"]
    rows.append(("catch-up of 100 000 samples", f"{span * 1e3:.0f} ms "
                 f"({100000 / span:,.0f} samples/s)", ">= 50 000/s"))
    # basis restart: killed, started again; proxy current again
    ep = fresh()
    store = os.path.join(tmp, "rs-b.db")
    b = _spawn("basis", "--listen", ep, "--store", store, "--mode", "rate", "--rate",
               "100", "--count", "100", "--wait", "1.0")
    pr = _spawn("proxy", "--connect", ep, "--store", os.path.join(tmp, "rs-p.db"),
                "--count", "101", "--timeout", "60")
    _json(b, "wrote")
    b.send_signal(signal.SIGKILL)
    b.wait(timeout=10)
    spawned = time.time()
    b = _spawn("basis", "--listen", ep, "--store", store, "--mode", "rate", "--rate",
               "100", "--count", "1", "--wait", "0")
    ready = _json(b, "ready")
    res = _json(pr, "ok")
    open(store + ".stop", "w").close()
    b.wait(timeout=30)
    pr.wait(timeout=30)
    rows.append(("basis restart to proxy current", f"{(res['done'] - ready['ready']) * 1e3:.0f}"
                 f" ms from its Deployment up ({(res['done'] - spawned):.2f} s from spawn)",
                 ""))
    return rows


def _nats_server(tmp: str) -> tuple[subprocess.Popen[bytes], str] | None:
    exe = shutil.which("nats-server") or os.path.join(os.path.dirname(sys.executable),
                                                       "nats-server")
    if not os.path.exists(exe):
        return None
    port = _free().rsplit(":", 1)[1]
    proc = subprocess.Popen([exe, "-a", "127.0.0.1", "-p", port], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", int(port))) == 0:
                return proc, f"nats://127.0.0.1:{port}"
        time.sleep(0.02)
    proc.kill()
    return None




if __name__ == "__main__":
    main()
