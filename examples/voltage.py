"""The voltage example of Bennett & Rasmussen (2002), section 3, with the dependency of section 5.

An instrument's high-voltage sensor grid is measured relative to the instrument chassis; the
chassis is offset from spacecraft ground. ``V_A_B = value(B) - value(A)``, so the grid relative to
ground is the sum of the two offsets. A second measurement, the heater return relative to ground,
is digitized by the same A-to-D converter as the chassis offset, so the two are correlated; the
heater return relative to the chassis is ``B - A`` with variance ``σA² + σB² - 2 cov(A, B)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gsv

#: ground→chassis, chassis→grid, ground→heater return: (volts, sigma in volts)
CHASSIS = (2.5, 0.05)
GRID = (1200.0, 2.0)
HEATER = (28.0, 0.08)
#: covariance of the chassis and heater-return readings (shared A-to-D converter bias), V²
COV_CHASSIS_HEATER = 0.003


@dataclass
class Power:
    gsv: gsv.BasisGSV
    chassis: gsv.Edge
    grid: gsv.Edge
    heater: gsv.Edge


def build() -> Power:
    g = gsv.BasisGSV("voltages", gsv.Offset)
    chassis = g.add_edge(
        "spacecraft ground", "chassis", gsv.Offset(CHASSIS[0], std=CHASSIS[1]), name="chassis"
    )
    grid = g.add_edge("chassis", "grid", gsv.Offset(GRID[0], std=GRID[1]), name="HV grid")
    heater = g.add_edge(
        "spacecraft ground", "heater return", gsv.Offset(HEATER[0], std=HEATER[1]),
        name="heater return",
    )
    g.set_dependency(chassis, heater, COV_CHASSIS_HEATER)
    return Power(g, chassis, grid, heater)


def main() -> None:
    p = build()
    for frm, to in (("spacecraft ground", "grid"), ("grid", "spacecraft ground"),
                    ("chassis", "heater return")):
        d = p.gsv.derivation(frm, to)
        v = d.value
        assert isinstance(v, gsv.Offset)
        print(f"{to} relative to {frm}: {float(v.value):+.3f} V ± {float(v.std):.4f} V  via {d}")


if __name__ == "__main__":
    main()
