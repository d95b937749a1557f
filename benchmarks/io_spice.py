"""SPICE kernels: gsv.io.read_spk on JPL's de421.bsp against jplephem, measured in one run.

- EARTH -> MARS BARYCENTER at 100 000 random times (positions and velocities, m and m/s)
  through ``g.relationship`` (the path EARTH -> EARTH BARYCENTER -> SSB -> MARS BARYCENTER);
- the same composed by hand with jplephem's vectorized ``compute_and_differentiate`` on the
  three segments (its fastest use);
- jplephem called per time (a loop over 1000 times, scaled to 100 000): what a hand-written
  loader does;
- gsv one query at one time, and opening the kernel (gsv maps the file; jplephem too).

Best of several repeats (timeit); prints a Markdown table and writes
benchmarks/results/io_spice.json (layout in record.py). Goals: at 100 000 times at least 20x
faster than jplephem called per time, and at most 1.5x jplephem's vectorized composition.
Run: ``.venv/bin/python benchmarks/io_spice.py``.
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

import numpy as np
import skyfield_data
from jplephem.spk import SPK

import gsv
from gsv.io import read_spk

sys.path.insert(0, str(Path(__file__).resolve().parent))
import record  # benchmarks/record.py, beside this script

DE421 = Path(skyfield_data.__file__).parent / "data" / "de421.bsp"
N = 100_000
LOOP = 1000
REPEATS = 5
SETUP = ["de421.bsp from skyfield-data", f"{N:,} random times".replace(",", " "),
         f"best of {REPEATS} repeats"]


def best(fn, number: int = 1) -> float:
    return min(timeit.repeat(fn, number=number, repeat=REPEATS)) / number


def results(*, compiled: float, numpy: float, vectorized: float, per_time: float,
            one_gsv: float, one_jplephem: float, open_gsv: float, open_jplephem: float,
            difference: float, started: str | None, **fields: object) -> dict[str, object]:
    """The content of io_spice.json from the measured times (seconds) and the largest
    difference from jplephem (m)."""
    rows = [
        record.row("de421 EARTH → MARS BARYCENTER, 100 000 times",
                   [("compiled core", compiled, "s"), ("numpy", numpy, "s")],
                   [("jplephem per time", per_time, "s"),
                    ("jplephem vectorized", vectorized, "s")],
                   [record.speedup("jplephem per time", 20),
                    record.fraction("jplephem vectorized", 1.5)],
                   note=f"jplephem per time: {LOOP} times, scaled; vectorized: the 3 segments "
                        "composed by hand"),
        record.row("de421, one time", [("", one_gsv, "s")], [("jplephem", one_jplephem, "s")]),
        record.row("open de421.bsp (segments checked, graph built)", [("", open_gsv, "s")],
                   [("jplephem `SPK.open`", open_jplephem, "s")]),
    ]
    check = record.check("jplephem", difference, "m", "jplephem takes times as float days, "
                         "ET / 86400, rounding them by up to 4e-7 s")
    return record.results("io_spice", rows, started=started, checks=[check], **fields)


def main() -> None:
    started = record.now()
    g = read_spk(DE421)
    k = SPK.open(str(DE421))
    rng = np.random.default_rng(421)
    et = rng.uniform(-3.0e9, 1.6e9, N)
    days = et / 86400.0
    mars, emb, earth = k[0, 4], k[0, 3], k[3, 399]

    def gsv_batch() -> None:
        t = g.relationship("EARTH", "MARS BARYCENTER", t=et)
        t.translation, t.velocity  # noqa: B018 (what a user reads)

    def jpl_vectorized() -> None:
        pm, vm = mars.compute_and_differentiate(2451545.0, days)
        pb, vb = emb.compute_and_differentiate(2451545.0, days)
        pe, ve = earth.compute_and_differentiate(2451545.0, days)
        (pm - pb - pe) * 1000.0, (vm - vb - ve) * (1000.0 / 86400.0)

    def jpl_loop() -> None:
        for d in days[:LOOP]:
            pm, vm = mars.compute_and_differentiate(2451545.0, d)
            pb, vb = emb.compute_and_differentiate(2451545.0, d)
            pe, ve = earth.compute_and_differentiate(2451545.0, d)
            (pm - pb - pe) * 1000.0, (vm - vb - ve) * (1000.0 / 86400.0)

    t0 = float(et[0])

    def gsv_one() -> None:
        g.relationship("EARTH", "MARS BARYCENTER", t=t0)

    def jpl_one() -> None:
        mars.compute_and_differentiate(2451545.0, days[0])
        emb.compute_and_differentiate(2451545.0, days[0])
        earth.compute_and_differentiate(2451545.0, days[0])

    # agreement first (m): the two compose the same segments
    got = g.relationship("EARTH", "MARS BARYCENTER", t=et)
    pm, pb, pe = (s.compute(2451545.0, days) for s in (mars, emb, earth))
    err = float(np.max(np.abs(got.translation - (pm - pb - pe).T * 1000.0)))

    rows = []
    for native in (True, False):
        gsv.use_native(native)
        gsv_batch()
        rows.append((f"gsv relationship, 100 000 times ({'compiled core' if native else 'numpy'})",
                     best(gsv_batch)))
    gsv.use_native(True)
    vec = best(jpl_vectorized)
    loop = best(jpl_loop) * (N / LOOP)
    one_g = best(gsv_one, 2000)
    one_j = best(jpl_one, 2000)
    open_g = best(lambda: read_spk(DE421), 5)
    open_j = best(lambda: SPK.open(str(DE421)).close(), 5)
    k.close()

    print(f"### de421 EARTH -> MARS BARYCENTER (max difference gsv - jplephem: {err:.1e} m, "
          "jplephem's times as float days, ET / 86400, rounding by up to 4e-7 s)\n")
    print("| case | time | jplephem vectorized / this | jplephem per time / this |")
    print("|---|---:|---:|---:|")
    for name, t in rows:
        print(f"| {name} | {t * 1e3:.1f} ms | {vec / t:.2f}x | {loop / t:.1f}x |")
    print(f"| jplephem vectorized, 3 segments composed | {vec * 1e3:.1f} ms | 1.00x | "
          f"{loop / vec:.1f}x |")
    print(f"| jplephem per time (1000, scaled to 100 000) | {loop * 1e3:.0f} ms | "
          f"{vec / loop:.3f}x | 1.0x |")
    print(f"| gsv one time | {one_g * 1e6:.1f} µs | | {one_j / one_g:.1f}x (jplephem "
          f"{one_j * 1e6:.1f} µs) |")
    print(f"| open de421.bsp: gsv read_spk | {open_g * 1e3:.2f} ms | | jplephem SPK.open "
          f"{open_j * 1e3:.2f} ms |")
    record.write(results(
        compiled=rows[0][1], numpy=rows[1][1], vectorized=vec, per_time=loop, one_gsv=one_g,
        one_jplephem=one_j, open_gsv=open_g, open_jplephem=open_j, difference=err,
        started=started, finished=record.now(), machine=record.machine("jplephem"),
        setup=SETUP))


if __name__ == "__main__":
    main()
