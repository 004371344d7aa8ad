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


def random_field(size_m: float, density: float, rng: np.random.Generator,
                 resolution_m: float = 0.1, corner_m: float = 4.0,
                 max_obstacle_m: float = 2.0) -> MapConfig:
    """A ``size_m`` square with obstacles (half rectangles, half discs, 0.3-``max_obstacle_m``
    across) covering ``density`` of its area, none within ``corner_m`` of the start corner
    (lower left) or the goal corner (upper right)."""
    if not 0.0 <= density < 0.6:
        raise ValueError(f"density {density}: use 0 to 0.6")
    rects, circles = [], []
    area, target = 0.0, density * size_m * size_m
    corners = np.array([[0.0, 0.0], [size_m, size_m]])
    tries = 0
    while area < target and tries < 100_000:
        tries += 1
        cx, cy = rng.uniform(0.0, size_m, 2)
        a = rng.uniform(0.3, max_obstacle_m)
        if np.min(np.hypot(*(corners - [cx, cy]).T)) < corner_m + a:
            continue
        if rng.random() < 0.5:
            b = rng.uniform(0.3, max_obstacle_m)
            rects.append((round(cx - a / 2, 3), round(cy - b / 2, 3), round(cx + a / 2, 3),
                          round(cy + b / 2, 3)))
            area += a * b
        else:
            circles.append((round(cx, 3), round(cy, 3), round(a / 2, 3)))
            area += np.pi * (a / 2) ** 2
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
