"""gsv benchmarks against its peers, measured in the same run (`make bench`).

Each case prints the median time per call for gsv and each peer, and the ratio peer / gsv
(above 1: gsv is faster). Results are saved to benchmarks/results/latest.json (layout in
record.py): the machine, the run's times, every case's measurements as printed (``cases``) and
the documentation's rows with their goals (:func:`summary`). tf2 runs under the system python3
(Debian python3-tf2) in a subprocess.
"""

from __future__ import annotations

import itertools
import json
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
sys.path.insert(0, str(HERE))
import record  # noqa: E402 (benchmarks/record.py, beside this script)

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
        ("gsv relationship() (answer cached under the GSV version)", gsv_q, ""),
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
    from astropy.coordinates import BaseCoordinateFrame, StaticMatrixTransform, TransformGraph

    ag = TransformGraph()
    frames = [type(f"C{i}", (BaseCoordinateFrame,), {}) for i in range(11)]
    for i, t in enumerate(chain_values()):
        StaticMatrixTransform(t.as_matrix()[:3, :3], frames[i + 1], frames[i], register_graph=ag)
    ag.get_transform(frames[10], frames[0])
    t_ap = median_per_call(lambda: ag.get_transform(frames[10], frames[0]), 2000)
    rows.append(("astropy TransformGraph.get_transform (composite cached; rotations only)",
                 t_ap, ""))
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

    def kernel_one() -> None:
        i = state["i"]
        state["i"] = (i + 1) % N_TIMES
        kernel.evaluate(float(times[i]))

    one()
    kernel = native_kernel(g, "f0", "f10")
    gsv_one = median_per_call(one, 2000)
    gsv_all = median_per_call(lambda: g.relationship("f0", "f10", t=times), 1, 3)
    k_one = median_per_call(kernel_one, 5000) if kernel is not None else None
    k_all = median_per_call(lambda: kernel.evaluate_many(times), 1, 3) if kernel else None
    old = gsv.use_native(False) if gsv.native_available() else False
    try:
        py_one = median_per_call(one, 2000)
        py_all = median_per_call(lambda: g.relationship("f0", "f10", t=times), 1, 3)
    finally:
        if gsv.native_available():
            gsv.use_native(old)
    gsv_eval_one = median_per_call(lambda: d.evaluate(float(times[state["i"]])), 2000)
    first = g.relationship("f0", "f10", t=times[:5]).translation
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
        ("gsv relationship(t), compiled kernel", gsv_one, ""),
        ("gsv kernel alone: TransformPath.evaluate(t)", k_one, ""),
        ("gsv relationship(t), pure Python (use_native(False))", py_one, ""),
        ("gsv Derivation.evaluate(t) (pure Python, no fast lane)", gsv_eval_one, ""),
        ("tf2 lookup_transform_core at a random time", tf2 and tf2["per_call_s"], agrees),
        ("pytransform3d TemporalTransformManager (ScLERP)", pt_one, "other interpolation"),
    ]
    table("10-edge time-varying chain (100 samples per edge), one query at a random time",
          rows1, gsv_one)
    rows2 = [
        ("gsv relationship(times), compiled kernel", gsv_all, ""),
        ("gsv kernel alone: TransformPath.evaluate_many", k_all, ""),
        ("gsv relationship(times), pure Python", py_all, ""),
        ("tf2, a Python loop of lookups", tf2 and tf2["all_times_s"], agrees),
        ("pytransform3d TemporalTransformManager, one call", pt_all, "other interpolation"),
        ("numpy floor: compose ten precomputed (N, 4, 4) stacks", np_floor, ""),
    ]
    table(f"the same chain at {N_TIMES:,} times", rows2, gsv_all)
    return {"single": rows1, "batch": rows2}


def native_kernel(g: Any, frm: str, to: str) -> Any:
    """The compiled kernel bound to the fast lane's path frm -> to (None without one): the
    kernel alone, without the public call around it."""
    bound = g._bound_paths.get((frm, to, 64))
    native = None if bound is None else bound.native
    return None if native is None else native._kernel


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
    t3 = float(times[3])
    values.relationship("f0", "f10", t=t3)
    covs.relationship("f0", "f10", t=t3)
    kv, kc = native_kernel(values, "f0", "f10"), native_kernel(covs, "f0", "f10")
    rows = []
    for label, native in (("compiled kernel", True), ("pure Python", False)):
        old = gsv.use_native(native) if gsv.native_available() else False
        try:
            v1 = median_per_call(lambda: values.relationship("f0", "f10", t=t3), 500)
            c1 = median_per_call(lambda: covs.relationship("f0", "f10", t=t3), 500)
            vn = median_per_call(lambda: values.relationship("f0", "f10", t=times), 1, 3)
            cn = median_per_call(lambda: covs.relationship("f0", "f10", t=times), 1, 3)
        finally:
            if gsv.native_available():
                gsv.use_native(old)
        rows += [
            (f"{label}: value only, one time", v1, v1),
            (f"{label}: with covariance and 9 dependencies, one time", c1, v1),
            (f"{label}: value only, {N_TIMES:,} times", vn, vn),
            (f"{label}: with covariance and 9 dependencies, {N_TIMES:,} times", cn, vn),
        ]
    if kv is not None and kc is not None:
        k1 = median_per_call(lambda: kv.evaluate(t3), 5000)
        rows += [("kernel alone: value only, one time", k1, k1),
                 ("kernel alone: with covariance, one time",
                  median_per_call(lambda: kc.evaluate_cov(t3), 5000), k1)]
    print("\n10-edge correlated chain through relationship(): covariance cost (ratio to "
          "value-only)\n")
    print(f"  {'query':66s} {'median':>12s} {'ratio':>9s}")
    for name, t, ref in rows:
        unit = f"{t * 1e6:9.2f} µs" if t < 1e-2 else f"{t * 1e3:9.2f} ms"
        print(f"  {name:66s} {unit:>12s} {t / ref:8.2f}x")
    return {"rows": [(name, t, "") for name, t, _ in rows]}


def case_update(n: int = 20_000) -> dict[str, Any]:
    """StateVariable.update(t, value) of a ready Transform value, with and without a 6x6
    covariance (the value was checked when it was made; update checks the time and the kind)."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=(6, 6)) * 0.01
    cov = np.broadcast_to(a @ a.T + np.eye(6) * 1e-5, (n, 6, 6))
    rows = []
    for label, c in (("without covariance", None), ("with covariance", cov)):
        values = gsv.Transform.from_components(rng.normal(size=(n, 3)),
                                               Rotation.random(n, random_state=1), c)
        one = [values[i] for i in range(n)]
        best = np.inf
        for _ in range(REPEATS):
            sv = gsv.StateVariable("updates", gsv.Transform)
            it = iter(range(n))

            def update(sv: Any = sv, it: Any = it, one: Any = one) -> None:
                i = next(it)
                sv.update(float(i), one[i])

            best = min(best, timeit.timeit(update, number=n) / n)
        rows.append((f"StateVariable.update, {label}", best, ""))
    print("\nStateVariable.update of a ready Transform value (best of 7 runs of 20,000)\n")
    for name, t, _ in rows:
        print(f"  {name:58s} {t * 1e6:9.2f} µs")
    return {"rows": rows}


def random_tree(n: int = 1000, seed: int = 2) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    parents = [int(rng.integers(0, i)) for i in range(1, n)]
    trans = rng.normal(size=(n - 1, 3)).tolist()
    pairs = [tuple(int(x) for x in rng.choice(n, 2, replace=False)) for _ in range(200)]
    return {"parents": parents, "translations": trans, "pairs": pairs}


def case_tree() -> dict[str, Any]:
    """Add 1000 edges then the first query; a random 1000-node tree, cold and warm queries."""
    import time

    from astropy.coordinates import BaseCoordinateFrame, StaticMatrixTransform, TransformGraph
    from pytransform3d.transform_manager import TransformManager

    data = random_tree()
    parents, trans, pairs = data["parents"], data["translations"], data["pairs"]
    n = len(parents) + 1
    last = f"n{n - 1}"
    rows_build: list[tuple[str, float | None, str]] = []
    rows_cold: list[tuple[str, float | None, str]] = []
    rows_warm: list[tuple[str, float | None, str]] = []

    t0 = time.perf_counter()
    g = gsv.BasisGSV("tree", gsv.Transform)
    for i, p in enumerate(parents, start=1):
        g.add_edge(f"n{p}", f"n{i}", gsv.Transform.from_components(trans[i - 1]))
    g.relationship("n0", last)
    rows_build.append(("gsv: 999 add_edge + first relationship()", time.perf_counter() - t0, ""))
    t0 = time.perf_counter()
    for a, b in pairs:
        g.relationship(f"n{a}", f"n{b}", max_paths=1)
    rows_cold.append(("gsv (path search per new pair, max_paths=1)",
                      (time.perf_counter() - t0) / len(pairs), ""))
    a, b = pairs[0]
    rows_warm.append(("gsv (cached)", median_per_call(
        lambda: g.relationship(f"n{a}", f"n{b}", max_paths=1), 2000), ""))

    t0 = time.perf_counter()
    tm = TransformManager(strict_check=False, check=False)
    for i, p in enumerate(parents, start=1):
        m = np.eye(4)
        m[:3, 3] = trans[i - 1]
        tm.add_transform(f"n{i}", f"n{p}", m)
    tm.get_transform(last, "n0")
    rows_build.append(("pytransform3d TransformManager (checks off)",
                       time.perf_counter() - t0, ""))
    t0 = time.perf_counter()
    for a, b in pairs:
        tm.get_transform(f"n{b}", f"n{a}")
    rows_cold.append(("pytransform3d", (time.perf_counter() - t0) / len(pairs), ""))
    rows_warm.append(("pytransform3d", median_per_call(
        lambda: tm.get_transform(f"n{pairs[0][1]}", f"n{pairs[0][0]}"), 500), ""))

    classes = [type(f"F{i}", (BaseCoordinateFrame,), {}) for i in range(n)]
    t0 = time.perf_counter()
    ag = TransformGraph()
    for i, p in enumerate(parents, start=1):
        StaticMatrixTransform(np.eye(3), classes[p], classes[i], register_graph=ag)
    ag.get_transform(classes[0], classes[n - 1])
    rows_build.append(("astropy TransformGraph (rotation-only matrices)",
                       time.perf_counter() - t0, ""))
    t0 = time.perf_counter()
    for a, b in pairs:
        ag.get_transform(classes[a], classes[b])
    rows_cold.append(("astropy", (time.perf_counter() - t0) / len(pairs), ""))
    rows_warm.append(("astropy (composite cached)", median_per_call(
        lambda: ag.get_transform(classes[pairs[0][0]], classes[pairs[0][1]]), 2000), ""))

    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(data, f)
        path = Path(f.name)
    tf2 = run_tf2("tree1000", path)
    path.unlink()
    rows_build.append(("tf2 BufferCore (static)", tf2 and tf2["build_first_s"], ""))
    rows_cold.append(("tf2 (no cache: every query walks the tree)", tf2 and tf2["cold_s"], ""))
    rows_warm.append(("tf2", tf2 and tf2["warm_s"], ""))
    table("add 999 edges to a 1000-node tree, then the first query", rows_build,
          rows_build[0][1] or 1.0)
    table("random 1000-node tree: cold queries (a new pair each time)", rows_cold,
          rows_cold[0][1] or 1.0)
    table("random 1000-node tree: warm query (the same pair again)", rows_warm,
          rows_warm[0][1] or 1.0)
    return {"build": rows_build, "cold": rows_cold, "warm": rows_warm}


def case_n_best() -> dict[str, Any]:
    """n = 3 best derivations in a 1000-node graph with 3000 edges."""
    import networkx as nx

    rng = np.random.default_rng(5)
    n = 1000
    g = gsv.BasisGSV("graph", gsv.Transform)
    ng = nx.MultiGraph()
    mats: dict[int, np.ndarray] = {}
    parents = [int(rng.integers(0, i)) for i in range(1, n)]
    pairs = [(p, i) for i, p in enumerate(parents, start=1)]
    while len(pairs) < 3000:
        a, b = (int(x) for x in rng.choice(n, 2, replace=False))
        pairs.append((a, b))
    for k, (a, b) in enumerate(pairs):
        t = gsv.Transform.from_components(rng.normal(size=3))
        g.add_edge(f"n{a}", f"n{b}", t)
        ng.add_edge(a, b, key=k)
        mats[k] = t.as_matrix()
    queries = [tuple(int(x) for x in rng.choice(n, 2, replace=False)) for _ in range(20)]

    def gsv_query() -> None:
        for a, b in queries:
            g.cache = False
            g.derivations(f"n{a}", f"n{b}", n=3, max_paths=3)
        g.cache = True

    def nx_query() -> None:
        gs = nx.Graph(ng)  # shortest_simple_paths needs a simple graph
        for a, b in queries:
            for _, path in zip(range(3), nx.shortest_simple_paths(gs, a, b), strict=False):
                m = np.eye(4)
                for u, v in itertools.pairwise(path):
                    k = next(iter(ng.get_edge_data(u, v)))
                    m = m @ mats[k]  # (direction ignored: an upper bound on work)
    t_g = median_per_call(gsv_query, 1, 3) / len(queries)
    t_n = median_per_call(nx_query, 1, 3) / len(queries)
    rows = [("gsv derivations(n=3, max_paths=3), caches off", t_g, ""),
            ("networkx shortest_simple_paths (3) + composing", t_n, "")]
    table("n = 3 best derivations, 1000 nodes, 3000 edges (per query)", rows, t_g)
    return {"rows": rows}


def case_traversability(n: int = 1000) -> dict[str, Any]:
    import time

    import networkx as nx

    sys.path.insert(0, str(HERE.parent / "examples"))
    import traversability as tv

    g, emap = tv.build(n)
    t0 = time.perf_counter()
    search = tv.GridAStar()
    d = g.derivation((0, 0), (n - 1, n - 1), search=search)
    t_gsv = time.perf_counter() - t0
    cost_gsv = float(d.value.cost)  # type: ignore[attr-defined]
    h = emap.heights
    t0 = time.perf_counter()
    G = nx.DiGraph()
    for i in range(n):
        for j in range(n):
            for di, dj in tv.MOVES:
                a, b = i + di, j + dj
                if 0 <= a < n and 0 <= b < n:
                    c = tv.move_cost(float(h[a, b] - h[i, j]))
                    if c is not None:
                        G.add_edge((i, j), (a, b), weight=c)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    goal = (n - 1, n - 1)
    path = nx.astar_path(G, (0, 0), goal, heuristic=lambda u, v: tv.CELL * (
        abs(u[0] - v[0]) + abs(u[1] - v[1])), weight="weight")
    t_astar = time.perf_counter() - t0
    cost_nx = sum(G[u][v]["weight"] for u, v in itertools.pairwise(path))
    same = "" if abs(cost_nx - cost_gsv) < 1e-6 else f"COST DIFFERS ({cost_nx} vs {cost_gsv})"
    rows = [
        (f"gsv ImplicitGSV + A* search, {search.expanded} cells expanded, no edges", t_gsv, same),
        ("networkx: build the explicit grid (4 moves per cell)", t_build, ""),
        ("networkx astar_path on it", t_astar, ""),
        ("networkx total", t_build + t_astar, ""),
    ]
    table(f"{n}×{n} traversability route", rows, t_gsv)
    return {"rows": rows}


# ---------------------------------------------------------------------- the documentation's rows

# The goals: a constant query at most half tf2's time, a time-varying one at most 0.3x tf2's,
# and at 100 000 times 20x faster than a loop of tf2 lookups and at most half the numpy floor;
# with covariance at most tf2's value-only time and 3x gsv's own value-only query; an update
# of a ready value within 3 us (10 us with covariance); building a 1000-node tree 100x faster
# than astropy; queries in a tree the fastest of all; n best derivations and the implicit grid
# faster than networkx.


def _measured(cases: dict[str, Any], case: str, table: str, label: str) -> float | None:
    """A time of ``cases[case][table]`` (rows of (label, seconds, note)) by its label; None
    when the run skipped it (tf2 not installed, no compiled core)."""
    for name, t, _note in cases[case][table]:
        if name == label:
            return None if t is None else float(t)
    known = [r[0] for r in cases[case][table]]
    raise KeyError(f"{case}.{table}: no row {label!r}; rows: {known}")


def summary(cases: dict[str, Any]) -> list[record.Row]:
    """The documentation's rows from the measurements of :func:`main` (as saved in
    ``latest.json``'s ``cases``): gsv's times, the peers', the goals."""

    def m(case: str, table: str, label: str) -> float | None:
        return _measured(cases, case, table, label)

    const, tv, cov = "chain10_constant", "chain10_time_varying", "chain10_covariance"
    many = f"{N_TIMES:,}".replace(",", " ")
    tf2_one = m(tv, "single", "tf2 lookup_transform_core at a random time")
    tf2_loop = m(tv, "batch", "tf2, a Python loop of lookups")
    rows = [
        record.row(
            "10-edge constant chain, repeated query",
            [("cached", m(const, "rows",
                          "gsv relationship() (answer cached under the GSV version)"), "s"),
             ("`Derivation.evaluate`", m(const, "rows", "gsv Derivation.evaluate() (no search)"),
              "s")],
            [("tf2", m(const, "rows", "tf2 BufferCore.lookup_transform_core"), "s"),
             ("pytransform3d, checks off",
              m(const, "rows", "pytransform3d TransformManager (checks off)"), "s"),
             ("pytransform3d, default checks",
              m(const, "rows", "pytransform3d TransformManager (default checks)"), "s"),
             ("astropy (rotations only)", m(const, "rows", "astropy TransformGraph.get_transform"
                                              " (composite cached; rotations only)"), "s")],
            [record.fraction("tf2", 0.5)]),
        record.row(
            "10-edge time-varying chain, random time, `relationship(t)`",
            [("compiled core", m(tv, "single", "gsv relationship(t), compiled kernel"), "s"),
             ("kernel alone", m(tv, "single", "gsv kernel alone: TransformPath.evaluate(t)"),
              "s"),
             ("pure Python",
              m(tv, "single", "gsv relationship(t), pure Python (use_native(False))"), "s")],
            [("tf2", tf2_one, "s"),
             ("pytransform3d, ScLERP",
              m(tv, "single", "pytransform3d TemporalTransformManager (ScLERP)"), "s")],
            [record.fraction("tf2", 0.3)]),
        record.row(
            f"same chain, {many} times",
            [("compiled core", m(tv, "batch", "gsv relationship(times), compiled kernel"), "s"),
             ("kernel alone", m(tv, "batch", "gsv kernel alone: TransformPath.evaluate_many"),
              "s"),
             ("pure Python", m(tv, "batch", "gsv relationship(times), pure Python"), "s")],
            [("tf2 loop", tf2_loop, "s"),
             ("pytransform3d, ScLERP",
              m(tv, "batch", "pytransform3d TemporalTransformManager, one call"), "s"),
             ("numpy floor",
              m(tv, "batch", "numpy floor: compose ten precomputed (N, 4, 4) stacks"), "s")],
            [record.speedup("tf2 loop", 20), record.fraction("numpy floor", 0.5)]),
    ]
    for when, label, peer, tf2 in (
            ("one time", "one time", "tf2 (values only)", tf2_one),
            (f"{N_TIMES:,} times", f"{many} times", "tf2 loop (values only)", tf2_loop)):
        values = [
            ("with covariance",
             m(cov, "rows", f"compiled kernel: with covariance and 9 dependencies, {when}"), "s"),
            ("value only", m(cov, "rows", f"compiled kernel: value only, {when}"), "s"),
            ("pure Python",
             m(cov, "rows", f"pure Python: with covariance and 9 dependencies, {when}"), "s"),
        ]
        if when == "one time":
            values.append(("kernel alone",
                           m(cov, "rows", "kernel alone: with covariance, one time"), "s"))
        rows.append(record.row(
            f"same, first-order covariance, 9 dependencies, {label}", values, [(peer, tf2, "s")],
            [record.fraction(peer, 1.0), record.fraction("value only", 3.0)]))
    rows += [
        record.row(
            "`StateVariable.update` of a ready value (best of 7 × 20 000)",
            [("without covariance",
              m("update", "rows", "StateVariable.update, without covariance"), "s"),
             ("with covariance", m("update", "rows", "StateVariable.update, with covariance"),
              "s")],
            goal=[record.at_most(3e-6, "without covariance"),
                  record.at_most(10e-6, "with covariance")]),
        record.row(
            "add 999 edges, then first query",
            [("", m("tree1000", "build", "gsv: 999 add_edge + first relationship()"), "s")],
            [("pytransform3d", m("tree1000", "build",
                                 "pytransform3d TransformManager (checks off)"), "s"),
             ("astropy", m("tree1000", "build",
                           "astropy TransformGraph (rotation-only matrices)"), "s"),
             ("tf2", m("tree1000", "build", "tf2 BufferCore (static)"), "s")],
            [record.speedup("astropy", 100)]),
        record.row(
            "random 1000-node tree, cold query",
            [("", m("tree1000", "cold", "gsv (path search per new pair, max_paths=1)"), "s")],
            [("pytransform3d", m("tree1000", "cold", "pytransform3d"), "s"),
             ("astropy", m("tree1000", "cold", "astropy"), "s"),
             ("tf2", m("tree1000", "cold", "tf2 (no cache: every query walks the tree)"), "s")],
            [record.fastest()]),
        record.row(
            "random 1000-node tree, warm query",
            [("", m("tree1000", "warm", "gsv (cached)"), "s")],
            [("pytransform3d", m("tree1000", "warm", "pytransform3d"), "s"),
             ("astropy", m("tree1000", "warm", "astropy (composite cached)"), "s"),
             ("tf2", m("tree1000", "warm", "tf2"), "s")],
            [record.fastest()]),
        record.row(
            "n = 3 best derivations, 1000 nodes, 3000 edges",
            [("", m("n_best", "rows", "gsv derivations(n=3, max_paths=3), caches off"), "s")],
            [("networkx", m("n_best", "rows", "networkx shortest_simple_paths (3) + composing"),
              "s")],
            [record.speedup("networkx", 1)],
            note="networkx: `shortest_simple_paths` and composing the 3 paths"),
    ]
    grid = cases["traversability"]["rows"]
    ours = next(r[0] for r in grid if r[0].startswith("gsv ImplicitGSV + A* search"))
    rows.append(record.row(
        "1000×1000 traversability route",
        [("`ImplicitGSV` + A*, no explicit edges", m("traversability", "rows", ours), "s")],
        [("networkx build + A*", m("traversability", "rows", "networkx total"), "s")],
        [record.speedup("networkx build + A*", 1)]))
    return rows


def main() -> None:
    started = record.now()
    cases = {
        "chain10_constant": case_constant_chain(),
        "chain10_time_varying": case_time_varying(),
        "chain10_covariance": case_covariance(),
        "update": case_update(),
        "tree1000": case_tree(),
        "n_best": case_n_best(),
        "traversability": case_traversability(),
    }
    rows = summary(cases)
    content = record.results(
        "latest", rows, started=started, finished=record.now(),
        machine=record.machine("pytransform3d", "astropy", "networkx"), cases=cases,
        setup=[f"medians of {REPEATS} repeats unless a case says otherwise"])
    out = record.write(json.loads(json.dumps(content, default=str)))
    print(f"\nratio > 1: gsv faster. Saved {out.relative_to(HERE.parent)}")


if __name__ == "__main__":
    main()
