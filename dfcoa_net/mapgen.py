"""Maps for sweeps (docs/design.md section 8, "Map sweeps"): seeded random obstacle fields, and a
start and goal on any map. Pure: randomness only from the generator passed in.

``random_field`` scatters rectangles and discs over a square room until the obstacles cover
the asked density, leaving the two corners where the fleet starts and ends free; the result is
a ``MapConfig`` of shapes, so a run's ``scenario.toml`` rebuilds the same map.
``start_and_goal`` picks, on any grid, two points far apart in one free region with at least
``clearance_m`` to every obstacle (where a formation fits).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from dfcoa_net.config import MapConfig
from dfcoa_net.maps import OccupancyGrid

# a random field's start and goal lie this far in from two walls: room for an 8-UGV rectangle
# (its farthest slot 3.2 m from the VL) in any heading
FIELD_INSET_M = 4.0


def field_start_goal(size_m: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Where a random field's fleet starts (lower left) and ends (upper right)."""
    return (FIELD_INSET_M, FIELD_INSET_M), (size_m - FIELD_INSET_M, size_m - FIELD_INSET_M)


def random_field(size_m: float, density: float, rng: np.random.Generator,
                 resolution_m: float = 0.1, keep_free_m: float = 4.0,
                 max_obstacle_m: float = 2.0) -> MapConfig:
    """A ``size_m`` square with obstacles (half rectangles, half discs, 0.3-``max_obstacle_m``
    across) covering ``density`` of its cells, none within ``keep_free_m`` of the start or the
    goal (``field_start_goal``)."""
    if not 0.0 <= density < 0.6:
        raise ValueError(f"density {density}: use 0 to 0.6")
    rects, circles = [], []
    # the covered share is measured on the map's own cells, so overlaps do not count twice
    n = int(round(size_m / resolution_m))
    xs = (np.arange(n) + 0.5) * resolution_m
    X, Y = np.meshgrid(xs, xs)
    covered = np.zeros((n, n), dtype=bool)
    ends = np.array(field_start_goal(size_m))
    tries = 0
    while covered.mean() < density and tries < 100_000:
        tries += 1
        cx, cy = rng.uniform(0.0, size_m, 2)
        a, b = rng.uniform(0.3, max_obstacle_m, 2)
        if np.min(np.hypot(*(ends - [cx, cy]).T)) < keep_free_m + max(a, b):
            continue
        if rng.random() < 0.5:
            r = (round(cx - a / 2, 3), round(cy - b / 2, 3), round(cx + a / 2, 3),
                 round(cy + b / 2, 3))
            rects.append(r)
            covered |= (X >= r[0]) & (X <= r[2]) & (Y >= r[1]) & (Y <= r[3])
        else:
            c = (round(cx, 3), round(cy, 3), round(a / 2, 3))
            circles.append(c)
            covered |= (X - c[0]) ** 2 + (Y - c[1]) ** 2 <= c[2] ** 2
    return MapConfig(source="shapes", width_m=size_m, height_m=size_m,
                     resolution_m=resolution_m, rects=rects, circles=circles)


def start_and_goal(grid: OccupancyGrid, clearance_m: float, rng: np.random.Generator,
                   candidates: int = 400) -> tuple[tuple[float, float], tuple[float, float]]:
    """Two points with ``clearance_m`` to every obstacle, in one connected free region, as far
    apart as ``candidates`` random pairs find; ``ValueError`` when no cell has that room."""
    room = grid.distance_m >= clearance_m
    labels, n = ndimage.label(room)
    if n == 0:
        raise ValueError(f"{grid.source or 'map'}: no free cell {clearance_m:.2f} m from every "
                         "obstacle")
    biggest = int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    rows, cols = np.nonzero(labels == biggest)
    idx = rng.integers(0, len(rows), size=(candidates, 2))
    a = np.column_stack([cols[idx[:, 0]], rows[idx[:, 0]]])
    b = np.column_stack([cols[idx[:, 1]], rows[idx[:, 1]]])
    best = int(np.argmax(np.hypot(*(a - b).T)))
    pa, pb = grid.cell_to_world(a[best]), grid.cell_to_world(b[best])
    return (round(float(pa[0]), 2), round(float(pa[1]), 2)), (round(float(pb[0]), 2),
                                                             round(float(pb[1]), 2))
