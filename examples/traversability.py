"""Traversability on an elevation map (paper section 5, "Derived Relationships").

"The traversability for any particular move may be computed from an N×N elevation map state ...
It would make no sense to pre-compute the traversability relationship of each possible move."
Here the elevation map is a state; a provider computes the traversability of the moves out of a
cell only when the search reaches it; moves steeper than a limit are impassable. The best route
between two cells is found by an A*-style search: a domain-specific search algorithm (the
paper's "search algorithm" adaptation point) whose prioritization is cost so far plus an
admissible heuristic (straight-line distance times the cheapest cost per metre). No grid edge is
materialized except those the search touches.

Run: ``python examples/traversability.py [N]``.
"""

from __future__ import annotations

import heapq
import itertools
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

import gsv
from gsv import Hop

CELL = 1.0  # metres per cell
MAX_SLOPE = 0.35  # impassable above this rise per run
SLOPE_PENALTY = 25.0
MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))


class ElevationMap:
    """The derived state: heights of an N×N grid (m); ``version`` bumps on every change."""

    def __init__(self, heights: np.ndarray) -> None:
        self.heights = np.asarray(heights, dtype=float)
        self.version = 0

    def update(self, heights: np.ndarray) -> None:
        self.heights = np.asarray(heights, dtype=float)
        self.version += 1


def move_cost(dh: float) -> float | None:
    """Cost of one move with height change ``dh``; None when impassable. Uphill costs more."""
    slope = dh / CELL
    if abs(slope) > MAX_SLOPE:
        return None
    up = max(slope, 0.0)
    return CELL * (1.0 + SLOPE_PENALTY * up * up + 2.0 * slope * slope)


class TraversabilityProvider:
    """Edge provider: the passable moves out of a cell and their traversability."""

    def __init__(self, emap: ElevationMap) -> None:
        self.emap = emap

    @property
    def version(self) -> int:
        return self.emap.version

    def has_node(self, node: Any) -> bool:
        n = self.emap.heights.shape[0]
        return isinstance(node, tuple) and len(node) == 2 and 0 <= node[0] < n and 0 <= node[1] < n

    def edges_from(
        self, node: tuple[int, int]
    ) -> Iterator[tuple[tuple[int, int], gsv.Relationship]]:
        h = self.emap.heights
        n = h.shape[0]
        i, j = node
        for di, dj in MOVES:
            a, b = i + di, j + dj
            if 0 <= a < n and 0 <= b < n:
                c = move_cost(float(h[a, b] - h[i, j]))
                if c is not None:
                    yield (a, b), gsv.Traversability(c)


class GridAStar:
    """A domain-specific search: A* over cells with scalar costs, yielding the best route as
    hops of the implicit GSV. Counts what it explores."""

    def __init__(self) -> None:
        self.expanded = 0

    def paths(self, g: gsv.ImplicitGSV, frm: Any, to: Any, t: Any = None, screen: Any = None,
              priority: Any = None) -> Iterator[tuple[Hop, ...]]:
        h = g.provider.emap.heights
        n = h.shape[0]
        goal = to
        best = np.full((n, n), np.inf)
        parent: dict[tuple[int, int], tuple[int, int]] = {}
        best[frm] = 0.0

        def heuristic(c: tuple[int, int]) -> float:  # admissible: flat ground costs CELL per m
            return CELL * (abs(c[0] - goal[0]) + abs(c[1] - goal[1]))

        heap = [(heuristic(frm), 0.0, frm)]
        done = np.zeros((n, n), dtype=bool)
        while heap:
            _, cost, cell = heapq.heappop(heap)
            if done[cell]:
                continue
            done[cell] = True
            self.expanded += 1
            if cell == goal:
                break
            i, j = cell
            hij = h[i, j]
            for di, dj in MOVES:
                a, b = i + di, j + dj
                if 0 <= a < n and 0 <= b < n and not done[a, b]:
                    c = move_cost(float(h[a, b] - hij))
                    if c is None:
                        continue
                    nc = cost + c
                    if nc < best[a, b]:
                        best[a, b] = nc
                        parent[(a, b)] = cell
                        heapq.heappush(heap, (nc + heuristic((a, b)), nc, (a, b)))
        if not done[goal]:
            return
        cells = [goal]
        while cells[-1] != frm:
            cells.append(parent[cells[-1]])
        cells.reverse()
        hops = []
        for u, v in itertools.pairwise(cells):
            # the GSV's own edge of the move (what the provider gave for it, cached)
            edge = next(e for e in g.edges_of(u) if e.to == v)
            hops.append(Hop(edge, True))
        yield tuple(hops)


def terrain(n: int, seed: int = 4) -> np.ndarray:
    """Rolling hills with a steep ridge that has one pass."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    hills = np.zeros((n, n))
    for _ in range(6):
        cx, cy, r, a = rng.uniform(0, 1), rng.uniform(0, 1), rng.uniform(0.05, 0.2), rng.uniform(
            -1, 1)
        hills += a * n * 0.02 * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / r**2)
    ridge = np.where((np.abs(x - 0.5) < 0.02) & (np.abs(y - 0.8) > 0.05), n * 0.5, 0.0)
    return hills + ridge


def build(n: int) -> tuple[gsv.ImplicitGSV, ElevationMap]:
    emap = ElevationMap(terrain(n))
    return gsv.ImplicitGSV("traversability", gsv.Traversability, TraversabilityProvider(emap)), emap


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    g, _ = build(n)
    search = GridAStar()
    d = g.derivation((0, 0), (n - 1, n - 1), search=search)
    v = d.value
    assert isinstance(v, gsv.Traversability)
    print(f"{n}×{n} map: best route {len(d)} moves, cost {float(v.cost):.1f}; "
          f"{search.expanded} cells expanded, no grid edges materialized beyond them")


if __name__ == "__main__":
    main()
