"""A deployment in its own OS process, for tests/test_deploy_processes.py (run as a script).

    python deploy_worker.py ground STORE --listen EP [--connect EP] --total N --rate HZ
    python deploy_worker.py rover STORE --listen EP --connect EP --total N --out FILE

``ground`` estimates the orbit (the paper's PGSV1: E -> M sampled, M -> L constant) and writes
samples until its state variable holds ``--total`` of them (continuing after a restart from its
store): the first ``--burst`` at once, then ``--rate`` per second (0: in batches, as fast as it
can), then keeps serving catch-up
queries until the file STORE.stop appears (bounded: 60 s). ``rover`` estimates the arm (L -> D)
and mirrors PGSV1; once its proxy holds ``--total`` samples it writes the composite's D -> E
answer at 200 times to ``--out`` (numpy .npz) and exits 0 (1 after 60 s without them).
Every session binds and connects only the given loopback endpoints, multicast scouting off.

tests/test_deploy_processes.py starts these roles through :func:`child` in processes forked
from a multiprocessing fork server that imported this module (gsv, numpy, SciPy, Zenoh) once:
each is its own OS process (its own Zenoh session, store connection and pid, killed with
SIGKILL), without paying Python's and those libraries' start-up (about 1.5 CPU-s) each time.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

import gsv
from gsv.deploy import ZenohTransport


def _transform(i: Any) -> Any:
    i = np.asarray(i, dtype=float)
    c = np.zeros((*i.shape, 6, 6))
    c[..., range(6), range(6)] = [4.0, 4.0, 4.0, 1e-6, 1e-6, 1e-6]
    return gsv.Transform.from_components(
        translation=np.stack([2.0e11 + 1e3 * i, 1e3 * np.sin(i / 100), 0 * i], axis=-1),
        rotation=np.stack([0 * i, 0 * i, np.sin(i / 2000), np.cos(i / 2000)], axis=-1),
        covariance=c)


def pgsv1(orbit: Any) -> Any:
    g = gsv.BasisGSV("PGSV1", gsv.Transform)
    g.add_edge("E", "M", orbit)
    g.add_edge("M", "L", gsv.Transform.from_components(
        translation=[3.39e6, 0.0, 0.0], rotation=[0, 0, 0, 1],
        covariance=np.diag([25.0, 25.0, 25.0, 1e-8, 1e-8, 1e-8])))
    return g


def arm_value(i: Any) -> Any:
    i = np.asarray(i, dtype=float)
    return gsv.Transform.from_components(
        translation=np.stack([0.5 + 0 * i, 0.1 * np.sin(i), 1.0 + 0 * i], axis=-1),
        rotation=[0, 0, 0, 1], covariance=np.eye(6) * 1e-6)


def _transport(args: argparse.Namespace) -> Any:
    return ZenohTransport(listen=args.listen or (), connect=args.connect or ())


def ground(args: argparse.Namespace) -> int:
    dep = gsv.Deployment("ground", _transport(args), store=args.store, heartbeat=0.1,
                         commit_every=1 if args.rate else 500)
    orbit = gsv.StateVariable("orbit", gsv.Transform)
    dep.publish_graph(pgsv1(orbit))
    w = dep.writer("orbit")
    i = len(orbit)  # restored from the store after a restart
    print(f"ground start {i}", flush=True)
    start = time.monotonic()
    first = i
    while i < args.total:
        if args.rate and i >= args.burst:
            w.update(float(i), _transform(i))
            i += 1
            lag = (i - first) / args.rate - (time.monotonic() - start)
            if lag > 0:
                time.sleep(lag)
        else:
            n = min(500, args.total - i, max(args.burst - i, 1) if args.rate else 500)
            w.update_many(np.arange(i, i + n, dtype=float), _transform(np.arange(i, i + n)))
            i += n
            if args.rate:
                start, first = time.monotonic(), i
        if i % 500 == 0:
            print(f"ground at {i}", flush=True)
    dep.flush()
    print(f"ground wrote {i}", flush=True)
    end = time.monotonic() + 60
    while not os.path.exists(str(args.store) + ".stop") and time.monotonic() < end:
        time.sleep(0.02)
    dep.close()
    return 0


def rover(args: argparse.Namespace) -> int:
    dep = gsv.Deployment("rover", _transport(args), store=args.store, heartbeat=0.1)
    arm = gsv.StateVariable("arm", gsv.Transform)
    w = dep.basis(arm)
    if not len(arm):
        w.update_many(np.arange(0.0, args.total, 10.0), arm_value(np.arange(0.0, args.total,
                                                                           10.0)))
    bgsv4 = gsv.BasisGSV("BGSV4", gsv.Transform)
    bgsv4.add_edge("L", "D", arm)
    pg = dep.proxy_graph("ground", "PGSV1", gsv.Transform)
    composite = gsv.CompositeGSV("rover", [bgsv4, pg])

    def held() -> int:
        p = dep.proxies.get("orbit")
        return 0 if p is None else p.received

    print(f"rover start {held()}", flush=True)
    said = [held() // 500]

    def done() -> bool:
        n = held()
        if n // 500 > said[0]:  # progress, for the tests to act on
            said[0] = n // 500
            print(f"rover has {n}", flush=True)
        return n >= args.total

    if not dep.wait_for(done, timeout=60):
        print(f"rover timed out at {held()}", flush=True)
        dep.close()
        return 1
    tt = np.linspace(0.0, args.total - 10.0, 200)
    v = composite.relationship("D", "E", t=tt)
    np.savez(args.out, t=tt, m=v.as_matrix(), c=v.covariance)
    print(f"rover done gaps={dep.stats['gaps']} catch_ups={dep.stats['catch_ups']}",
          flush=True)
    dep.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=["ground", "rover"])
    p.add_argument("store")
    p.add_argument("--listen", action="append")
    p.add_argument("--connect", action="append")
    p.add_argument("--total", type=int, required=True)
    p.add_argument("--rate", type=float, default=0.0)
    p.add_argument("--burst", type=int, default=0, help="samples written at once first")
    p.add_argument("--out")
    args = p.parse_args(argv)
    return ground(args) if args.role == "ground" else rover(args)


def child(argv: list[str], log: str) -> None:
    """A role run in a forked process: its standard output and error (Python's and Zenoh's)
    go to the file ``log``, line by line; its exit code is :func:`main`'s."""
    out = open(log, "a", buffering=1, encoding="utf-8")  # noqa: SIM115 (the process's own)
    os.dup2(out.fileno(), 1)
    os.dup2(out.fileno(), 2)
    sys.stdout = sys.stderr = out
    code = main(argv)
    out.flush()
    sys.exit(code)


if __name__ == "__main__":
    sys.exit(main())
