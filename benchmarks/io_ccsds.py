"""CCSDS OEM: gsv.io.read_oem and its interpolation next to the `oem` package (PyPI), measured
in the same run.

- read: a 100 000-state OEM (UTC epochs, LAGRANGE degree 7; ~12 MB) written by gsv.io.write_oem
  from a Kepler orbit: ``gsv.io.read_oem`` vs ``oem.OrbitEphemerisMessage.open`` (best of
  ``REPEATS``);
- interpolate: 100 000 random times in one batch query vs oem's one-epoch ``ephemeris(epoch)``
  (oem has no batch call; it is timed on ``N_PEER`` epochs and scaled to 100 000, said so in the
  table), after oem's one-time setup of its window table (its own row).

Prints a Markdown table and writes benchmarks/results/io_ccsds.json (layout in record.py).
Run: ``.venv/bin/python benchmarks/io_ccsds.py``.
"""

from __future__ import annotations

import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

import gsv
from gsv.timelines import KeplerConic

sys.path.insert(0, str(Path(__file__).resolve().parent))
import record  # benchmarks/record.py, beside this script

REPEATS = 3
N_STATES = 100_000
N_TIMES = 100_000
N_PEER = 100
ET0 = 7.6e8
SETUP = ["LAGRANGE degree 7, UTC epochs, written by gsv.io.write_oem from a Kepler orbit",
         f"best of {REPEATS} repeats (oem's one-epoch calls: best of 2)"]


def best(fn, repeats: int = REPEATS) -> float:
    return min(timeit.repeat(fn, number=1, repeat=repeats))


def _spaced(n: int) -> str:
    """100000 as 100 000."""
    return f"{n:,}".replace(",", " ")


def results(*, states: int, megabytes: float, read_gsv: float, read_oem: float,
            interpolate_gsv: float, interpolate_oem: float, oem_setup: float, times: int,
            peer_epochs: int, difference: float, started: str | None,
            **fields: object) -> dict[str, object]:
    """The content of io_ccsds.json from the measured times (seconds) and the largest
    position difference from oem (m)."""
    n = _spaced(times)
    rows = [
        record.row(f"OEM, {_spaced(states)} states ({megabytes:.1f} MB): read",
                   [("", read_gsv, "s")], [("`oem`", read_oem, "s")]),
        record.row(f"OEM: interpolate at {n} times", [("one batch", interpolate_gsv, "s")],
                   [(f"`oem`, one epoch per call ({peer_epochs} timed, scaled)",
                     interpolate_oem, "s")]),
        record.row("OEM: `oem`'s first interpolation (it builds its window table)", [],
                   [("`oem`", oem_setup, "s")]),
    ]
    check = record.check("oem", difference, "m", "different interpolation windows; gsv uses "
                         "SPICE's")
    return record.results("io_ccsds", rows, started=started, checks=[check], **fields)


def main() -> None:
    started = record.now()
    import oem
    from astropy.time import Time, TimeDelta

    folder = Path(tempfile.mkdtemp())
    path = folder / "big.oem"
    orbit = gsv.BasisGSV("orbit", gsv.Transform)
    orbit.add_edge("EARTH", "SAT", KeplerConic([7.0e6, 1e5, 0.0], [0.0, 7546.0, 900.0], ET0,
                                               3.986004418e14))
    times = ET0 + 60.0 * np.arange(N_STATES)
    gsv.io.write_oem(path, orbit, "EARTH", "SAT", times, time_system="UTC", degree=7,
                     digits=6)
    size = path.stat().st_size

    t_gsv = best(lambda: gsv.io.read_oem(path))
    t_oem = best(lambda: oem.OrbitEphemerisMessage.open(str(path)))
    g = gsv.io.read_oem(path)
    ref = oem.OrbitEphemerisMessage.open(str(path))

    rng = np.random.default_rng(0)
    lo, hi = g.segments[0].useable
    q = rng.uniform(lo, hi, N_TIMES)
    t_q = best(lambda: g.relationship("EARTH", "SAT", t=q))
    start = Time(ref.segments[0].useable_start_time)
    offsets = rng.uniform(0.0, (hi - lo) * 0.999, N_PEER)
    epochs = [start + TimeDelta(float(x), format="sec") for x in offsets]

    def peer() -> None:
        for e in epochs:
            ref(e)

    t_setup = best(lambda: ref(epochs[0]), repeats=1)  # oem builds its window table once
    t_peer = best(peer, repeats=2) * (N_TIMES / N_PEER)
    # agreement on the peer's epochs (their windows differ: interpolation-error level)
    ets = np.array([((e.tdb.jd1 - 2451545.0) + e.tdb.jd2) * 86400.0 for e in epochs[:50]])
    ours = g.relationship("EARTH", "SAT", t=ets).translation
    theirs = np.array([ref(e).position for e in epochs[:50]]) * 1000.0
    agree = float(np.max(np.abs(ours - theirs)))

    print(f"OEM of {N_STATES} states ({size / 1e6:.1f} MB), LAGRANGE degree 7, UTC epochs\n")
    print("| operation | gsv | oem (PyPI) | oem / gsv |")
    print("| --- | --- | --- | --- |")
    print(f"| read the file | {t_gsv:.3f} s | {t_oem:.3f} s | {t_oem / t_gsv:.1f}x |")
    print(f"| interpolate at {N_TIMES} times | {t_q:.3f} s (one batch) | {t_peer:.1f} s "
          f"(one epoch per call; {N_PEER} timed, scaled) | {t_peer / t_q:.0f}x |")
    print(f"| first interpolation (oem's setup) | - | {t_setup:.1f} s | - |")
    print(f"\nmax |gsv - oem| position on 50 epochs: {agree:.2e} m (different windows)")
    record.write(results(
        states=N_STATES, megabytes=size / 1e6, read_gsv=t_gsv, read_oem=t_oem,
        interpolate_gsv=t_q, interpolate_oem=t_peer, oem_setup=t_setup, times=N_TIMES,
        peer_epochs=N_PEER, difference=agree, started=started, finished=record.now(),
        machine=record.machine("oem"),
        setup=SETUP))


if __name__ == "__main__":
    main()
