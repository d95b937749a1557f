"""A relationship type that gsv does not ship: a planar pose (x, y, heading).

It shows the whole of what a new relationship type needs: a core (a ``gsv.RelationshipCore``
subclass) with ``param_shape``, ``dof``, identity, compose and inverse, written as vectorized
functions of parameter arrays with leading batch axes, and a value class declaring it
(``core = Pose2DCore()``). Covariance propagation uses gsv's numeric Jacobians (central
differences in the default additive chart), so a ``Pose2D`` GSV propagates uncertainty and
dependencies like any built-in type.

The heading is not wrapped to (-pi, pi] inside the parameters, so the additive chart is exact;
read the wrapped angle from ``heading``. Between samples a history interpolates linearly in the
parameters (the base core's ``interpolate_params``), so give it continuous headings: samples
stated wrapped (3.04 then -3.04 rad) would turn the long way round; ``np.unwrap`` them first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import gsv


class Pose2DCore(gsv.RelationshipCore):
    """The algebra of planar poses on parameter arrays ``(..., 3)``: what gsv needs to know."""

    param_shape = (3,)
    dof = 3

    def identity_params(self) -> np.ndarray:
        return np.zeros(3)

    def compose_params(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
        x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
        y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
        th = a[..., 2] + b[..., 2]
        return np.stack(np.broadcast_arrays(x, y, th), axis=-1)

    def inverse_params(self, a: np.ndarray) -> np.ndarray:
        c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
        x = -(c * a[..., 0] + s * a[..., 1])
        y = -(-s * a[..., 0] + c * a[..., 1])
        return np.stack([x, y, -a[..., 2]], axis=-1)

    def uncertainty_terms(
        self, params: np.ndarray, covariance: np.ndarray
    ) -> list[tuple[str, float, str]]:
        """Budgets and ``explain()`` in the pose's own units (optional: the base core reports
        one unitless term per tangent coordinate)."""
        sd = np.sqrt(np.clip(np.diagonal(covariance), 0.0, None))
        units = (("x", "m"), ("y", "m"), ("heading", "rad"))
        return [(q, float(v), u) for (q, u), v in zip(units, sd, strict=True)]


class Pose2D(gsv.Relationship):
    """Planar pose of B in A: ``(x, y, theta)``; covariance over ``(x, y, theta)``."""

    core = Pose2DCore()
    __slots__ = ()

    @classmethod
    def from_xyt(cls, x: Any, y: Any, theta: Any, covariance: Any = None) -> Pose2D:
        return cls(np.stack(np.broadcast_arrays(*map(np.asarray, (x, y, theta))), -1), covariance)

    @property
    def heading(self) -> np.ndarray:
        return np.angle(np.exp(1j * self.params[..., 2]))


def main() -> None:
    g = gsv.BasisGSV("floor plan", Pose2D)
    g.add_edge("map", "robot", Pose2D.from_xyt(2.0, 1.0, np.pi / 2, np.diag([0.01, 0.01, 0.001])))
    g.add_edge("robot", "lidar", Pose2D.from_xyt(0.2, 0.0, 0.0))
    d = g.derivation("lidar", "map")
    print(d)
    print("map relative to lidar:", d.value.params, "\ncovariance:\n", d.value.covariance)


if __name__ == "__main__":
    main()
