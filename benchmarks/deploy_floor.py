"""The transport floor of a deployment: plain :class:`gsv.deploy.ZenohTransport` (no
Deployment, no wire format) between two OS processes on loopback TCP, 200-byte messages.

- latency: this process publishes pings at 100 Hz and at 1 kHz (open loop, paced on the
  clock) to a child process that publishes each one back; one-way latency is half the round
  trip, timed on this process's clock alone (``time.perf_counter_ns``), so the two processes'
  clocks never meet; median and p99 over ``--seconds`` seconds per rate;
- throughput: a child publishes as fast as it can for ``--seconds`` seconds to one subscriber
  here, which counts what it receives (congestion control *block*: the publisher waits for a
  slow subscriber rather than dropping, so received should equal sent).

What a Deployment adds (encoding, the store, sequence numbers) comes on top of these numbers.

Prints a table and writes benchmarks/results/deploy_floor.json (layout in record.py). Run:
``.venv/bin/python benchmarks/deploy_floor.py [--seconds 3]`` (about 20 s by default).
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from gsv.deploy import ZenohTransport

sys.path.insert(0, str(Path(__file__).resolve().parent))
import record  # benchmarks/record.py, beside this script

SIZE = 200
HANDSHAKE_S = 15.0


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


# --- the child processes ------------------------------------------------------------------

def _child_handshake(t: ZenohTransport) -> threading.Event:
    """Say hello until the parent says go; returns the stop event the parent will set."""
    go, stop = threading.Event(), threading.Event()
    t.subscribe("bench/ctl/go", lambda k, p: go.set())
    t.subscribe("bench/ctl/stop", lambda k, p: stop.set())
    end = time.monotonic() + HANDSHAKE_S
    while not go.is_set() and time.monotonic() < end:
        t.publish("bench/ctl/hello", b"")
        go.wait(0.02)
    if not go.is_set():
        raise SystemExit("the parent never answered")
    return stop


def child_echo(endpoint: str) -> None:
    with ZenohTransport(connect=[endpoint]) as t:
        t.subscribe("bench/ping", lambda key, payload: t.publish("bench/pong", payload))
        stop = _child_handshake(t)
        stop.wait(600)


def child_flood(endpoint: str, seconds: float) -> None:
    with ZenohTransport(connect=[endpoint]) as t:
        stop = _child_handshake(t)
        payload = b"x" * SIZE
        sent = 0
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            for _ in range(100):
                t.publish("bench/flood", payload)
            sent += 100
        t.publish("bench/ctl/sent", str(sent).encode())
        stop.wait(30)


# --- this process ---------------------------------------------------------------------------

class Child:
    """A child process connected to ``t``, once it has said hello and been told to go."""

    def __init__(self, t: ZenohTransport, endpoint: str, *args: str) -> None:
        hello = threading.Event()

        def on_hello(key: str, payload: bytes) -> None:
            t.publish("bench/ctl/go", b"")  # each hello: the child stops once it has heard one
            hello.set()

        self._sub = t.subscribe("bench/ctl/hello", on_hello)
        self.t = t
        self.proc = subprocess.Popen([sys.executable, __file__, "--child", *args, endpoint])
        if not hello.wait(HANDSHAKE_S):
            self.proc.kill()
            raise SystemExit("the child process never reached this one")

    def stop(self) -> None:
        self._sub.close()
        self.t.publish("bench/ctl/stop", b"")
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def latency(t: ZenohTransport, endpoint: str, rates: list[int],
            seconds: float) -> list[dict[str, Any]]:
    """Per rate: pings sent and answered, median and p99 one-way latency (s)."""
    sent_at: dict[int, int] = {}
    rtts: dict[int, int] = {}
    lock = threading.Lock()

    def on_pong(key: str, payload: bytes) -> None:
        now = time.perf_counter_ns()
        seq = int.from_bytes(payload[:8], "little")
        with lock:
            if seq in sent_at:
                rtts[seq] = now - sent_at[seq]

    sub = t.subscribe("bench/pong", on_pong)
    child = Child(t, endpoint, "echo")
    pad = b"p" * (SIZE - 8)
    seq = 1 << 40  # warm-up pings: until one comes back (the echo's subscription reached us)
    end = time.monotonic() + HANDSHAKE_S
    while not rtts and time.monotonic() < end:
        with lock:
            sent_at[seq] = time.perf_counter_ns()
        t.publish("bench/ping", seq.to_bytes(8, "little") + pad)
        seq += 1
        time.sleep(0.01)
    if not rtts:
        raise SystemExit("no pong came back")
    rows = []
    for rate in rates:
        with lock:
            sent_at.clear()
            rtts.clear()
        n = int(rate * seconds)
        period = 1e9 / rate
        start = time.perf_counter_ns()
        for i in range(n):
            delay = start + i * period - time.perf_counter_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
            with lock:
                sent_at[i] = time.perf_counter_ns()
            t.publish("bench/ping", i.to_bytes(8, "little") + pad)
        deadline = time.monotonic() + 2.0
        while len(rtts) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        with lock:
            one_way_us = [v / 2e3 for v in rtts.values()]
        rows.append({"rate": rate, "sent": n, "received": len(one_way_us),
                     "median": statistics.median(one_way_us) / 1e6,
                     "p99": _percentile(one_way_us, 0.99) / 1e6})
    child.stop()
    sub.close()
    return rows


def throughput(t: ZenohTransport, endpoint: str, seconds: float) -> dict[str, Any]:
    """Messages sent and received, and the received rate (messages/s)."""
    count = 0
    first = last = 0.0
    sent: list[int] = []
    done = threading.Event()

    def on_flood(key: str, payload: bytes) -> None:
        nonlocal count, first, last
        last = time.perf_counter()
        if count == 0:
            first = last
        count += 1

    def on_sent(key: str, payload: bytes) -> None:
        sent.append(int(payload))
        done.set()

    subs = [t.subscribe("bench/flood", on_flood), t.subscribe("bench/ctl/sent", on_sent)]
    child = Child(t, endpoint, "flood", str(seconds))
    done.wait(seconds + 30)
    time.sleep(0.2)  # the last messages (a subscription's callbacks run on their own thread)
    child.stop()
    for s in subs:
        s.close()
    n_sent = sent[0] if sent else -1
    rate = (count - 1) / (last - first) if count > 1 and last > first else 0.0
    return {"sent": n_sent, "received": count, "rate": rate}


def results(latencies: list[dict[str, Any]], flood: dict[str, Any], *, zenoh: str,
            seconds: float, started: str | None, **fields: Any) -> dict[str, Any]:
    """The content of deploy_floor.json from latency()'s and throughput()'s numbers."""
    rows = [record.row(f"ping-pong at {r['rate']} Hz, one-way (round trip / 2)",
                       [("median", r["median"], "s"), ("p99", r["p99"], "s")],
                       note="" if r["received"] == r["sent"] else
                       f"{r['received']} of {r['sent']} answered")
            for r in latencies]
    rows.append(record.row(
        "throughput, 1 publisher → 1 subscriber", [("received", flood["rate"], "/s")],
        note="" if flood["received"] == flood["sent"] else
        f"{flood['received']} of {flood['sent']} received"))
    return record.results(
        "deploy_floor", rows, started=started,
        setup=[f"plain ZenohTransport (eclipse-zenoh {zenoh}) between two processes, loopback "
               f"TCP", f"{SIZE}-byte messages", f"{seconds:g} s per measurement"],
        latency=latencies, throughput=flood, **fields)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="per measurement (default 3)")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        role, *rest = args.child
        if role == "echo":
            child_echo(rest[-1])
        else:
            child_flood(rest[-1], float(rest[0]))
        return

    import zenoh  # for its version only

    started = record.now()
    endpoint = _free_endpoint()
    with ZenohTransport(listen=[endpoint]) as t:
        rows = latency(t, endpoint, [100, 1000], args.seconds)
        flood = throughput(t, endpoint, args.seconds)
    version = getattr(zenoh, "__version__", None) or _dist_version()
    print(f"transport floor: ZenohTransport (eclipse-zenoh {version}) between two processes, "
          f"loopback TCP, {SIZE}-byte messages, {args.seconds:g} s each")
    print(f"{'latency (one-way = RTT/2)':24s} {'sent':>9s} {'received':>9s} "
          f"{'median':>12s} {'p99':>12s}")
    for r in rows:
        case = f"ping-pong at {r['rate']} Hz"
        print(f"{case:24s} {r['sent']:>9d} {r['received']:>9d} "
              f"{r['median'] * 1e6:>9.1f} us {r['p99'] * 1e6:>9.1f} us")
    print(f"{'throughput':24s} {'sent':>9s} {'received':>9s} {'rate':>15s}")
    print(f"{'1 publisher -> 1 sub':24s} {flood['sent']:>9d} {flood['received']:>9d} "
          f"{flood['rate']:>9.0f} msg/s {flood['rate'] * SIZE * 8 / 1e6:>6.0f} Mbit/s (payload)")
    record.write(results(rows, flood, zenoh=version, seconds=args.seconds, started=started,
                         finished=record.now(), machine=record.machine("eclipse-zenoh")))


def _dist_version() -> str:
    from importlib.metadata import version

    return version("eclipse-zenoh")


if __name__ == "__main__":
    main()
