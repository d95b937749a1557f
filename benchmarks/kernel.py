"""The compiled kernel alone (gsv._core.TransformPath), without gsv's query layer.

A 10-edge sampled chain (1000 samples per edge, linear/slerp, every other hop inverted):

- one random time: the median per call (timeit) of ``evaluate``, and of the same through
  nanobind's own array return (``_evaluate_nb``) to compare the two ways of making the output;
- 100 000 random times: ``evaluate_many`` on one thread, two threads and the automatic choice,
  next to the numpy floor (composing ten (N, 4, 4) stacks with np.matmul) in the same run;
- first-order covariance (every sample with a 6x6 covariance, 9 dependencies between
  neighbouring edges): one time and 100 000 times, next to the value-only numbers;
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


def chain(
    rng: np.random.Generator, cov: bool = False
) -> tuple[_core.TransformPath, list[tuple[np.ndarray, ...]]]:
    path = _core.TransformPath(N_EDGES)
    arrays = []
    for k in range(N_EDGES):
        times = np.sort(rng.uniform(0.0, 100.0, N_SAMPLES))
        times[0], times[-1] = 0.0, 100.0
        params = np.zeros((N_SAMPLES, 4, 4))
        params[:, :3, :3] = Rotation.random(N_SAMPLES, random_state=rng).as_matrix()
        params[:, :3, 3] = rng.normal(size=(N_SAMPLES, 3))
        params[:, 3, 3] = 1.0
        covs = None
        if cov:
            a = rng.normal(size=(N_SAMPLES, 6, 6)) * 0.01
            covs = a @ np.swapaxes(a, -1, -2) + 1e-4 * np.eye(6)
        path.set_sampled(k, times, params, 0, N_SAMPLES, _core.LINEAR, k % 2 == 1, None, covs)
        arrays.append((times, params) if covs is None else (times, params, covs))
    if cov:
        index = np.array([(k, k + 1) for k in range(N_EDGES - 1)], dtype=np.int64)
        path.set_dependencies(index, np.full((N_EDGES - 1, 6, 6), 1e-6))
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

    # first-order covariance with 9 dependencies
    cpath, _carrays = chain(np.random.default_rng(1), cov=True)
    evc = cpath.evaluate_cov
    it = iter(ts * 1000)
    one_cov = median_per_call(lambda: evc(next(it)), 20_000)
    cov1 = median_per_call(lambda: cpath.evaluate_many_cov(tt, threads=1), 1, 5)
    cov2 = median_per_call(lambda: cpath.evaluate_many_cov(tt, threads=2), 1, 5)
    print("first-order covariance, 9 dependencies")
    print(f"  evaluate_cov, one random time             {fmt(one_cov)}   "
          f"{one_cov / one_np:5.2f}x value only")
    print(f"  evaluate_many_cov, increasing, 1 thread   {fmt(cov1)}   "
          f"{cov1 / one:5.2f}x value only")
    print(f"  evaluate_many_cov, increasing, 2 threads  {fmt(cov2)}   "
          f"{cov2 / two:5.2f}x value only\n")

    # where two threads start to pay (the fastest of the repeats: the least disturbed by other
    # processes, which a shared machine has)
    print(f"two threads vs one, fastest of {REPEATS} (THREAD_WORK = {_core.THREAD_WORK} hop "
          f"evaluations, {_core.THREAD_WORK // N_EDGES} times on this chain)")
    for m in (100, 200, 400, 800, 1600, 3200, 6400):
        x = shuffled[:m]
        a = min(timeit.repeat(lambda x=x: path.evaluate_many(x, threads=1), number=20,
                              repeat=REPEATS)) / 20
        b = min(timeit.repeat(lambda x=x: path.evaluate_many(x, threads=2), number=20,
                              repeat=REPEATS)) / 20
        print(f"  M={m:5d}: 1 thread {fmt(a)}, 2 threads {fmt(b)}  ({a / b:4.2f}x)")


if __name__ == "__main__":
    main()
