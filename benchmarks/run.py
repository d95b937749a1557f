"""gsv benchmarks against its peers, measured in the same run (`make bench`).

Each case prints the median time per call for gsv and each peer, and the ratio peer / gsv
(above 1: gsv is faster). Results are saved as JSON under benchmarks/results/ with a description
of the machine. tf2 runs under the system python3 (Debian python3-tf2) in a subprocess.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

import gsv

HERE = Path(__file__).resolve().parent
REPEATS = 7
SYSTEM_PYTHON = "/usr/bin/python3"
N_TIMES = 100_000


def median_per_call(fn, number: int, repeats: int = REPEATS) -> float:
    times = timeit.repeat(fn, number=number, repeat=repeats)
    return sorted(times)[len(times) // 2] / number


def run_tf2(case: str, data: Path | None = None) -> dict | None:
    cmd = [SYSTEM_PYTHON, str(HERE / "peer_tf2.py"), case, str(REPEATS)]
    if data is not None:
        cmd.append(str(data))
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=900)
    except (OSError, subprocess.SubprocessError) as exc:
        print(f"  tf2 peer unavailable ({exc}); run benchmarks/setup_peers.sh", file=sys.stderr)
        return None
    res: dict = json.loads(out.stdout)
    return res


def table(title: str, rows: list[tuple[str, float | None, str]], ref: float) -> None:
    print(f"\n{title}\n")
    print(f"  {'implementation':58s} {'median':>12s} {'peer/gsv':>9s}")
    for name, t, note in rows:
        if t is None:
            print(f"  {name:58s} {'skipped':>12s}")
            continue
        unit = f"{t * 1e6:9.2f} µs" if t < 1e-2 else f"{t * 1e3:9.2f} ms"
        print(f"  {name:58s} {unit:>12s} {t / ref:8.2f}x {note}")


# ---------------------------------------------------------------------- case 1: constant chain


def chain_values() -> list[gsv.Transform]:
    q = np.array([0.0, 0.0, 0.0499792, 0.9987503])
    q /= np.linalg.norm(q)
    return [gsv.Transform.from_components([0.1 * (i + 1), 0.05, 0.0], q) for i in range(10)]


def case_constant_chain() -> dict[str, Any]:
    from pytransform3d.transform_manager import TransformManager

    g = gsv.BasisGSV("chain", gsv.Transform)
    for i, t in enumerate(chain_values()):
        g.add_edge(f"f{i}", f"f{i + 1}", t)
    ref = g.relationship("f0", "f10").translation
    d = g.derivation("f0", "f10")
    gsv_q = median_per_call(lambda: g.relationship("f0", "f10"), 2000)
    gsv_e = median_per_call(d.evaluate, 2000)
    rows: list[tuple[str, float | None, str]] = [
        ("gsv relationship() (path cached, compose at each query)", gsv_q, ""),
        ("gsv Derivation.evaluate() (no search)", gsv_e, ""),
    ]
    tf2 = run_tf2("chain10")
    note = "" if tf2 is None or np.allclose(tf2["translation"], ref, atol=1e-6) else "DIFFERS"
    rows.append(("tf2 BufferCore.lookup_transform_core", tf2 and tf2["per_call_s"], note))
    for check in (False, True):
        tm = TransformManager(strict_check=check, check=check)
        for i, t in enumerate(chain_values()):
            tm.add_transform(f"f{i + 1}", f"f{i}", t.as_matrix())
        ok = np.allclose(tm.get_transform("f10", "f0")[:3, 3], ref)
        t_pt = median_per_call(lambda tm=tm: tm.get_transform("f10", "f0"), 500 if check else 2000)
        label = "default checks" if check else "checks off"
        rows.append((f"pytransform3d TransformManager ({label})", t_pt, "" if ok else "DIFFERS"))
    table("10-edge chain of constant Transform edges, one query", rows, gsv_q)
    return {"rows": rows}


# ---------------------------------------------------------------------- cases 2-3: time-varying


def time_varying_data(seed: int = 7, samples: int = 100) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    edges = []
    for i in range(10):
        ns = np.sort(rng.choice(np.arange(0, 100_000_000_000, 1000), samples, replace=False))
        ns[0], ns[-1] = 0, 100_000_000_000
        rot = Rotation.from_rotvec(np.cumsum(rng.normal(size=(samples, 3)) * 0.2, axis=0))
        trans = np.cumsum(rng.normal(size=(samples, 3)) * 0.1, axis=0)
        edges.append({"frm": f"f{i}", "to": f"f{i + 1}", "ns": ns.tolist(),
                      "translation": trans.tolist(), "quat": rot.as_quat().tolist()})
    query_ns = np.sort(rng.integers(1, 99_999_999_999, N_TIMES))
    return {"edges": edges, "query_ns": query_ns.tolist()}


def case_time_varying() -> dict[str, Any]:
    from pytransform3d.transform_manager import NumpyTimeseriesTransform, TemporalTransformManager

    data = time_varying_data()
    g = gsv.BasisGSV("tv", gsv.Transform)
    ttm = TemporalTransformManager()
    for e in data["edges"]:
        sv = gsv.StateVariable(f"{e['frm']}->{e['to']}", gsv.Transform)
        t = np.array(e["ns"]) * 1e-9
        sv.update_many(t, gsv.Transform.from_components(np.array(e["translation"]),
                                                        np.array(e["quat"])))
        g.add_edge(e["frm"], e["to"], sv)
        q = np.array(e["quat"])
        pqs = np.hstack([np.array(e["translation"]), q[:, 3:], q[:, :3]])  # (x,y,z,qw,qx,qy,qz)
        ttm.add_transform(e["to"], e["frm"], NumpyTimeseriesTransform(t, pqs))
    times = np.array(data["query_ns"]) * 1e-9
    d = g.derivation("f0", "f10", t=float(times[0]))
    state = {"i": 0}

    def one() -> None:
        i = state["i"]
        state["i"] = (i + 1) % N_TIMES
        g.relationship("f0", "f10", t=float(times[i]))

    gsv_one = median_per_call(one, 2000)
    gsv_eval_one = median_per_call(lambda: d.evaluate(float(times[state["i"]])), 2000)
    gsv_all = median_per_call(lambda: d.evaluate(times), 1, 3)
    first = d.evaluate(times[:5]).translation
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(data, f)
        path = Path(f.name)
    tf2 = run_tf2("chain10_tv", path)
    path.unlink()
    agrees = "" if tf2 is None or np.allclose(tf2["first"], first, atol=1e-9) else "DIFFERS"
    pt_one = median_per_call(lambda: ttm.get_transform_at_time("f10", "f0", float(times[7])), 50)
    pt_all = median_per_call(lambda: ttm.get_transform_at_time("f10", "f0", times), 1, 3)
    # the numpy floor: composing ten precomputed (N, 4, 4) stacks
    stacks = [g.edges[i].source.at(times).as_matrix() for i in range(10)]

    def floor() -> None:
        m = stacks[0]
        for s in stacks[1:]:
            m = m @ s
    np_floor = median_per_call(floor, 1, 5)
    rows1 = [
        ("gsv relationship(t) (path cached)", gsv_one, ""),
        ("gsv Derivation.evaluate(t)", gsv_eval_one, ""),
        ("tf2 lookup_transform_core at a random time", tf2 and tf2["per_call_s"], agrees),
        ("pytransform3d TemporalTransformManager (ScLERP)", pt_one, "other interpolation"),
    ]
    table("10-edge time-varying chain (100 samples per edge), one query at a random time",
          rows1, gsv_one)
    rows2 = [
        ("gsv Derivation.evaluate(times), one call", gsv_all, ""),
        ("tf2, a Python loop of lookups", tf2 and tf2["all_times_s"], agrees),
        ("pytransform3d TemporalTransformManager, one call", pt_all, "other interpolation"),
        ("numpy floor: compose ten precomputed (N, 4, 4) stacks", np_floor, ""),
    ]
    table(f"the same chain at {N_TIMES:,} times", rows2, gsv_all)
    return {"single": rows1, "batch": rows2}


def case_covariance() -> dict[str, Any]:
    """Covariance propagation over a 10-edge correlated time-varying chain, against the same
    chain without covariance (the value-only query)."""
    data = time_varying_data(seed=11)
    rng = np.random.default_rng(3)
    values = gsv.BasisGSV("values", gsv.Transform)
    covs = gsv.BasisGSV("covariances", gsv.Transform)
    edges = []
    for e in data["edges"]:
        t = np.array(e["ns"]) * 1e-9
        trans, quat = np.array(e["translation"]), np.array(e["quat"])
        sv = gsv.StateVariable(f"{e['frm']}->{e['to']}", gsv.Transform)
        sv.update_many(t, gsv.Transform.from_components(trans, quat))
        values.add_edge(e["frm"], e["to"], sv)
        a = rng.normal(size=(6, 6)) * 0.01
        c = np.broadcast_to(a @ a.T + np.eye(6) * 1e-5, (len(t), 6, 6))
        svc = gsv.StateVariable(f"{e['frm']}->{e['to']} (cov)", gsv.Transform)
        svc.update_many(t, gsv.Transform.from_components(trans, quat, c))
        edges.append(covs.add_edge(e["frm"], e["to"], svc))
    covs.set_dependencies({(edges[i], edges[i + 1]): np.eye(6) * 2e-6 for i in range(9)})
    times = np.array(data["query_ns"]) * 1e-9
    dv = values.derivation("f0", "f10", t=float(times[0]))
    dc = covs.derivation("f0", "f10", t=float(times[0]))
    v1 = median_per_call(lambda: dv.evaluate(float(times[3])), 500)
    c1 = median_per_call(lambda: dc.evaluate(float(times[3])), 500)
    vn = median_per_call(lambda: dv.evaluate(times), 1, 3)
    cn = median_per_call(lambda: dc.evaluate(times), 1, 3)
    rows = [
        ("value only, one time", v1, ""),
        ("with covariance and 9 dependencies, one time", c1, ""),
        (f"value only, {N_TIMES:,} times", vn, ""),
        (f"with covariance and 9 dependencies, {N_TIMES:,} times", cn, ""),
    ]
    print("\n10-edge correlated chain: covariance propagation cost (ratio to value-only)\n")
    print(f"  {'query':58s} {'median':>12s} {'ratio':>9s}")
    for (name, t, _), ref in zip(rows, (v1, v1, vn, vn), strict=True):
        unit = f"{t * 1e6:9.2f} µs" if t < 1e-2 else f"{t * 1e3:9.2f} ms"
        print(f"  {name:58s} {unit:>12s} {t / ref:8.2f}x")
    return {"rows": rows}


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
    results = {"machine": machine()}
    results["chain10_constant"] = case_constant_chain()
    results["chain10_time_varying"] = case_time_varying()
    results["chain10_covariance"] = case_covariance()
    out = HERE / "results" / "latest.json"
    out.write_text(json.dumps(results, indent=2, default=str) + "\n")
    print(f"\nratio > 1: gsv faster. Saved {out.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
