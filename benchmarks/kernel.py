"""The compiled kernel alone (gsv._core.TransformPath), without gsv's query layer.

A 10-edge sampled chain (1000 samples per edge, linear/slerp, every other hop inverted):

- one random time: the median per call (timeit) of ``evaluate``, and of the same through
  nanobind's own array return (``_evaluate_nb``) to compare the two ways of making the output;
- 100 000 random times: ``evaluate_many`` on one thread, two threads and the automatic choice,
  next to the numpy floor (composing ten (N, 4, 4) stacks with np.matmul) in the same run;
- the batch size from which two threads pay (the kernel's THREAD_WORK threshold).

Run: ``PYTHONPATH=src python benchmarks/kernel.py`` (after building the module; see the header
of CMakeLists.txt).
"""

from __future__ import annotations

import os
import platform
import timeit

import numpy as np
from scipy.spatial.transform import Rotation

from gsv import _core

REPEATS = 7
N_EDGES = 10
N_SAMPLES = 1000
N_TIMES = 100_000


def median_per_call(fn, number: int, repeats: int = REPEATS) -> float:
    times = timeit.repeat(fn, number=number, repeat=repeats)
    return sorted(times)[len(times) // 2] / number


def chain(rng: np.random.Generator) -> tuple[_core.TransformPath, list[tuple[np.ndarray, ...]]]:
    path = _core.TransformPath(N_EDGES)
    arrays = []
    for k in range(N_EDGES):
        times = np.sort(rng.uniform(0.0, 100.0, N_SAMPLES))
        times[0], times[-1] = 0.0, 100.0
        params = np.zeros((N_SAMPLES, 4, 4))
        params[:, :3, :3] = Rotation.random(N_SAMPLES, random_state=rng).as_matrix()
        params[:, :3, 3] = rng.normal(size=(N_SAMPLES, 3))
        params[:, 3, 3] = 1.0
        path.set_sampled(k, times, params, 0, N_SAMPLES, _core.LINEAR, k % 2 == 1)
        arrays.append((times, params))
    return path, arrays


def fmt(t: float) -> str:
    return f"{t * 1e6:9.2f} µs" if t < 1e-2 else f"{t * 1e3:9.2f} ms"


def main() -> None:
    rng = np.random.default_rng(0)
    path, arrays = chain(rng)
    print(f"machine: {platform.platform()}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, numpy {np.__version__}")
    print(f"chain: {N_EDGES} sampled edges x {N_SAMPLES} samples (linear/slerp, 5 inverted)\n")

    # one random time (a new one each call, from a precomputed cycle)
    ts = rng.uniform(0.0, 100.0, 4096).tolist()
    it = iter(ts * 1000)
    ev, ev_nb = path.evaluate, path._evaluate_nb
    one_np = median_per_call(lambda: ev(next(it)), 20_000)
    it = iter(ts * 1000)
    one_nb = median_per_call(lambda: ev_nb(next(it)), 20_000)
    it = iter(ts * 1000)
    loop = median_per_call(lambda: next(it), 20_000)
    print("one random time (median per call)")
    print(f"  evaluate, output via numpy's C API        {fmt(one_np)}")
    print(f"  the same via nanobind's ndarray return    {fmt(one_nb)}")
    print(f"  (the benchmark loop's own cost            {fmt(loop)})\n")

    # 100 000 times, increasing (as benchmarks/run.py) and in random order
    tt = np.sort(rng.uniform(0.0, 100.0, N_TIMES))
    shuffled = rng.permutation(tt)
    one = median_per_call(lambda: path.evaluate_many(tt, threads=1), 1, 5)
    two = median_per_call(lambda: path.evaluate_many(tt, threads=2), 1, 5)
    auto = median_per_call(lambda: path.evaluate_many(tt), 1, 5)
    rand1 = median_per_call(lambda: path.evaluate_many(shuffled, threads=1), 1, 5)
    rand2 = median_per_call(lambda: path.evaluate_many(shuffled, threads=2), 1, 5)
    stacks = [np.ascontiguousarray(np.broadcast_to(a[1][:1], (N_TIMES, 4, 4))) for a in arrays]

    def floor() -> np.ndarray:
        out = stacks[0]
        for s in stacks[1:]:
            out = np.matmul(out, s)
        return out

    fl = median_per_call(floor, 1, 5)
    print(f"{N_TIMES} random times (median per batch)")
    print(f"  evaluate_many, increasing, 1 thread       {fmt(one)}   {one / fl:5.2f}x floor")
    print(f"  evaluate_many, increasing, 2 threads      {fmt(two)}   {two / fl:5.2f}x floor")
    print(f"  evaluate_many, increasing, automatic      {fmt(auto)}   {auto / fl:5.2f}x floor")
    print(f"  evaluate_many, random order, 1 thread     {fmt(rand1)}   {rand1 / fl:5.2f}x floor")
    print(f"  evaluate_many, random order, 2 threads    {fmt(rand2)}   {rand2 / fl:5.2f}x floor")
    print(f"  numpy floor: 9 matmuls of (N, 4, 4)       {fmt(fl)}\n")

    # where two threads start to pay
    print(f"two threads vs one (THREAD_WORK = {_core.THREAD_WORK} hop evaluations, "
          f"{_core.THREAD_WORK // N_EDGES} times on this chain)")
    for m in (50, 100, 200, 400, 800, 1600, 3200):
        x = shuffled[:m]
        a = median_per_call(lambda x=x: path.evaluate_many(x, threads=1), 50)
        b = median_per_call(lambda x=x: path.evaluate_many(x, threads=2), 50)
        print(f"  M={m:5d}: 1 thread {fmt(a)}, 2 threads {fmt(b)}  ({a / b:4.2f}x)")


if __name__ == "__main__":
    main()
