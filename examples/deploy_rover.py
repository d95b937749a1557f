"""The paper's rover arm split into two deployments, as two OS processes over Eclipse Zenoh.

- ``ground`` estimates navigation: Sun->Earth and Sun->Mars (orbits) and Mars->landing site
  (an estimate that improves over time), grouped in PGSV1, and publishes PGSV1;
- ``rover`` estimates its own location (BGSV2: landing site->A, A->rock E by vision), the
  proximity sensor (BGSV3: D->E) and its arm (BGSV4: A->B->C->D); it mirrors PGSV1 as a proxy
  GSV and answers, in its composite, D->E (arbitrating between the arm chain and the proximity
  sensor as the arm approaches the rock) and landing site->E, Earth->E across both
  deployments.

Halfway through, the ground process is killed with SIGKILL and started again: the rover keeps
answering from its proxies, the restarted ground resumes from its SQLite store (its sequence
numbers continue), and the rover catches up. Both bind only 127.0.0.1, multicast scouting off.

    python examples/deploy_rover.py            # or: make demo-deploy
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

import gsv

DEG = np.pi / 180


def _cov(sigma_t: float, sigma_r_deg: float) -> np.ndarray:
    return np.diag([sigma_t**2] * 3 + [(sigma_r_deg * DEG) ** 2] * 3)


def _transport(args: argparse.Namespace) -> Any:
    from gsv.deploy import ZenohTransport

    return ZenohTransport(listen=[args.listen], connect=args.connect or [])


# ---------------------------------------------------------------------------------- ground
def orbit(t: float, radius: float, period: float, phase: float) -> gsv.Transform:
    a = 2 * np.pi * t / period + phase
    return gsv.Transform.from_components(
        [radius * np.cos(a), radius * np.sin(a), 0.0], covariance=_cov(2e3, 1e-4))


def landing_site(t: float) -> gsv.Transform:
    sigma = 50.0 / (1.0 + t)  # the estimate improves as tracking data accumulate
    return gsv.Transform.from_components(
        [3.3895e6, 0.0, 0.0], Rotation.from_euler("y", 90, degrees=True), _cov(sigma, 0.01))


def ground(args: argparse.Namespace) -> int:
    dep = gsv.Deployment("ground", _transport(args), store=args.store, heartbeat=0.2)
    earth = gsv.StateVariable("orbit.earth", gsv.Transform)
    mars = gsv.StateVariable("orbit.mars", gsv.Transform)
    site = gsv.StateVariable("landing site", gsv.Transform)
    pgsv1 = gsv.BasisGSV("PGSV1", gsv.Transform)
    pgsv1.add_edge("Sun", "Earth", earth)
    pgsv1.add_edge("Sun", "Mars", mars)
    pgsv1.add_edge("Mars", "landing site", site)
    dep.publish_graph(pgsv1)  # restores the three histories after a restart
    writers = [dep.writer(n) for n in ("orbit.earth", "orbit.mars", "landing site")]
    t = float(earth.latest_time()) + 0.1 if len(earth) else 0.0
    print(f"ground: estimating from t={t:.1f} s (sequence {earth.timeline.sequence})",
          flush=True)
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        writers[0].update(t, orbit(t, 1.496e11, 3.156e7, 0.0))
        writers[1].update(t, orbit(t, 2.279e11, 5.936e7, 2.0))
        writers[2].update(t, landing_site(t))
        t = round(t + 0.1, 6)
        time.sleep(0.1)
    dep.close()
    return 0


# ---------------------------------------------------------------------------------- rover
def rover(args: argparse.Namespace) -> int:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from rover_arm import PROXIMITY_BIAS, T_A_B, T_A_E, T_B_C, T_C_D, TRUE_T_D_E

    dep = gsv.Deployment("rover", _transport(args), store=args.store, heartbeat=0.2)
    location = gsv.StateVariable("rover location", gsv.Transform)
    vision = gsv.StateVariable("rock by vision", gsv.Transform)
    proximity = gsv.StateVariable("proximity sensor", gsv.Transform)
    w_loc, w_vis, w_prox = (dep.basis(sv) for sv in (location, vision, proximity))
    bgsv2 = gsv.BasisGSV("BGSV2", gsv.Transform)
    bgsv2.add_edge("landing site", "A", location)
    bgsv2.add_edge("A", "E", vision)
    bgsv3 = gsv.BasisGSV("BGSV3", gsv.Transform)
    bgsv3.add_edge("D", "E", proximity)
    bgsv4 = gsv.BasisGSV("BGSV4", gsv.Transform)
    bgsv4.add_edge("A", "B", T_A_B)
    bgsv4.add_edge("B", "C", T_B_C)
    bgsv4.add_edge("C", "D", T_C_D)
    pgsv1 = dep.proxy_graph("ground", "PGSV1", gsv.Transform)
    frames = gsv.CompositeGSV("frames", [pgsv1, bgsv2, bgsv3, bgsv4])
    print("rover: composite 'frames' = PGSV1 (proxy of ground's) + BGSV2 + BGSV3 + BGSV4",
          flush=True)
    t0 = time.monotonic()
    shown = -1.0
    t = 0.0
    while time.monotonic() - t0 < args.seconds:
        approach = min(1.0, t / (0.8 * args.seconds))  # the arm approaches the rock
        sigma = 0.05 * (1 - approach) + 0.0005  # and the proximity sensor sharpens
        w_loc.update(t, gsv.Transform.from_components(
            [120.0, -35.0, 0.0], Rotation.from_euler("z", 75, degrees=True), _cov(0.5, 1.0)))
        w_vis.update(t, T_A_E)
        w_prox.update(t, gsv.Transform.from_components(
            TRUE_T_D_E.translation + PROXIMITY_BIAS, TRUE_T_D_E.rotation, _cov(sigma, 0.2)))
        if t - shown >= 1.0:
            shown = t
            report(dep, frames, t)
        t = round(t + 0.1, 6)
        time.sleep(0.1)
    report(dep, frames, round(t - 0.1, 6))  # the last time written
    ok = dep.wait_for(lambda: all(p.received for p in dep.proxies.values()), timeout=5)
    dep.close()
    return 0 if ok else 1


def report(dep: gsv.Deployment, frames: gsv.CompositeGSV, t: float) -> None:
    held = ", ".join(f"{n} {p.received}" for n, p in sorted(dep.proxies.items()))
    line = f"rover t={t:4.1f} s  proxies: {held or 'none yet'}"
    try:
        d = frames.derivations("D", "E", t=t, n=2)[0]
        via = "proximity sensor" if len(d.path) == 2 else "arm chain " + "->".join(d.path)
        site = frames.relationship("landing site", "E", t=t)
        tl = dep.proxies["landing site"].latest_time()
        earth = frames.relationship("Earth", "E", t=min(t, tl))
        sigma_mm = np.sqrt(np.trace(d.value.position_covariance())) * 1e3
        line += (f"\n      D->E via {via}: σ {sigma_mm:.1f} mm;  landing site->E "
                 f"{np.linalg.norm(site.translation):.1f} m;  Earth->E "
                 f"{np.linalg.norm(earth.translation) / 1e9:.3f} Gm")
    except (gsv.GSVError, KeyError) as exc:
        line += f"\n      (waiting for the ground's estimates: {type(exc).__name__})"
    print(line, flush=True)


# ---------------------------------------------------------------------------------- both
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _relay(proc: subprocess.Popen[str]) -> threading.Thread:
    def run() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            print(line, end="", flush=True)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def both(seconds: float) -> int:
    here = os.path.abspath(__file__)
    tmp = tempfile.mkdtemp(prefix="gsv-deploy-")
    pg, pr = _free_port(), _free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}

    def start(role: str, extra: list[str], secs: float) -> subprocess.Popen[str]:
        cmd = [sys.executable, here, role, "--store", os.path.join(tmp, f"{role}.db"),
               "--seconds", str(secs), *extra]
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, env=env)

    print(f"two processes on 127.0.0.1 (ports {pg}, {pr}), stores in {tmp}", flush=True)
    g_args = ["--listen", f"tcp/127.0.0.1:{pg}"]
    r_args = ["--listen", f"tcp/127.0.0.1:{pr}", "--connect", f"tcp/127.0.0.1:{pg}"]
    ground_p = start("ground", g_args, seconds)
    relays = [_relay(ground_p)]
    rover_p = start("rover", r_args, seconds + 1.5)
    relays.append(_relay(rover_p))
    time.sleep(seconds / 2)
    print(">>> kill -9 ground", flush=True)
    ground_p.send_signal(signal.SIGKILL)
    ground_p.wait(timeout=10)
    time.sleep(1.0)
    print(">>> ground restarted from its store", flush=True)
    ground_p = start("ground", g_args, seconds / 2)
    relays.append(_relay(ground_p))
    codes = [rover_p.wait(timeout=seconds + 60), ground_p.wait(timeout=seconds + 60)]
    for th in relays:
        th.join(timeout=5)
    print("rover exit", codes[0], "ground exit", codes[1], flush=True)
    return 0 if codes == [0, 0] else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("role", nargs="?", choices=["ground", "rover", "both"], default="both")
    p.add_argument("--store")
    p.add_argument("--listen")
    p.add_argument("--connect", action="append")
    p.add_argument("--seconds", type=float, default=6.0)
    args = p.parse_args(argv)
    if args.role == "ground":
        return ground(args)
    if args.role == "rover":
        return rover(args)
    return both(args.seconds)


if __name__ == "__main__":
    sys.exit(main())
