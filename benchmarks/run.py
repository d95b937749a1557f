"""gsv benchmarks against its peers, measured in the same run (`make bench`).

Each row: median time per call over several repeats, for gsv and each peer, and the ratio
peer / gsv (above 1: gsv is faster). Results are printed and saved as JSON under
benchmarks/results/ with a description of the machine.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import timeit
from pathlib import Path

import numpy as np

import gsv

HERE = Path(__file__).resolve().parent
REPEATS = 7
SYSTEM_PYTHON = "/usr/bin/python3"


def median_per_call(fn, number: int) -> float:
    times = timeit.repeat(fn, number=number, repeat=REPEATS)
    return sorted(times)[len(times) // 2] / number


def chain_values() -> list[gsv.Transform]:
    # The same values as peer_tf2.py: translation (0.1 (i + 1), 0.05, 0), ~5.7° about z.
    q = np.array([0.0, 0.0, 0.0499792, 0.9987503])
    q /= np.linalg.norm(q)
    return [gsv.Transform.from_components([0.1 * (i + 1), 0.05, 0.0], q) for i in range(10)]


def bench_gsv_chain10() -> dict:
    g = gsv.BasisGSV("chain", gsv.Transform)
    for i, t in enumerate(chain_values()):
        g.add_edge(f"f{i}", f"f{i + 1}", t)
    result = g.relationship("f0", "f10")
    d = g.derivation("f0", "f10")
    return {
        "query_s": median_per_call(lambda: g.relationship("f0", "f10"), 2000),
        "evaluate_s": median_per_call(d.evaluate, 2000),
        "translation": result.translation.tolist(),
    }


def bench_pytransform3d_chain10(check: bool) -> dict:
    from pytransform3d.transform_manager import TransformManager

    tm = TransformManager(strict_check=check, check=check)
    for i, t in enumerate(chain_values()):
        # T_fi_fi+1 maps points in f{i+1} into f{i}: pytransform3d's "f{i+1}" → "f{i}"
        tm.add_transform(f"f{i + 1}", f"f{i}", t.as_matrix())
    m = tm.get_transform("f10", "f0")
    return {
        "query_s": median_per_call(lambda: tm.get_transform("f10", "f0"), 500 if check else 2000),
        "translation": m[:3, 3].tolist(),
    }


def bench_tf2_chain10() -> dict | None:
    try:
        out = subprocess.run(
            [SYSTEM_PYTHON, str(HERE / "peer_tf2.py"), "chain10", str(REPEATS)],
            capture_output=True, text=True, check=True, timeout=300,
        )
    except (OSError, subprocess.SubprocessError) as exc:
        print(f"tf2 peer unavailable ({exc}); run benchmarks/setup_peers.sh", file=sys.stderr)
        return None
    res: dict = json.loads(out.stdout)
    return res


def machine() -> dict:
    return {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "gsv": gsv.__version__,
    }


def main() -> None:
    g = bench_gsv_chain10()
    peers = {
        "tf2 lookup_transform_core (C++, from Python)": bench_tf2_chain10(),
        "pytransform3d TransformManager (checks off)": bench_pytransform3d_chain10(False),
        "pytransform3d TransformManager (default checks)": bench_pytransform3d_chain10(True),
    }
    ref = np.array(g["translation"])
    rows = [("gsv relationship() (search cached + compose)", g["query_s"]),
            ("gsv Derivation.evaluate() (no search)", g["evaluate_s"])]
    print("\n10-edge chain of constant Transform edges, one query (median per call)\n")
    print(f"{'implementation':52s} {'time':>10s} {'peer/gsv query':>15s} {'peer/gsv eval':>14s}")
    for name, t in rows:
        print(f"{name:52s} {t * 1e6:8.2f} µs")
    results = {"case": "chain10_constant_one_query", "gsv": g, "peers": {}, "machine": machine()}
    for name, res in peers.items():
        if res is None:
            print(f"{name:52s} {'skipped':>10s}")
            continue
        same = np.allclose(res["translation"], ref, atol=1e-6)
        t = res["per_call_s"] if "per_call_s" in res else res["query_s"]
        print(
            f"{name:52s} {t * 1e6:8.2f} µs {t / g['query_s']:14.2f}x {t / g['evaluate_s']:13.2f}x"
            + ("" if same else "  (RESULT DIFFERS)")
        )
        results["peers"][name] = {"per_call_s": t, "agrees": bool(same)}
    out = HERE / "results" / "chain10.json"
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nratio > 1: gsv faster. Saved {out.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
