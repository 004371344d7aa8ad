"""World-frame planning for the virtual leader (docs/design.md section 5; paper Eq. 12-13).

Owns the step from an ``OccupancyGrid`` in metres to a cell plan and back: inflate the map by
the leader's ``plan_inflation_m``, optionally coarsen it to the planning resolution (a coarse
cell is blocked when any fine cell in it is), snap start and goal into free space, plan with
``GridPlanner`` and return the waypoints in map coordinates (x right, y up, row 0 at the bottom,
as in ``maps.py``). ``WorldPlanner`` keeps the prepared grid so a leader that replans on the same
map pays for inflation, coarsening and the o(n) field once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import PlannerConfig
from ..maps import OccupancyGrid
from .astar import Cell, GridPlanner, PlanResult, sample_polyline


@dataclass(frozen=True)
class WorldPlan:
    """``waypoints`` (K, 2) in metres, from the exact start to the exact goal; empty (0, 2) when
    no path exists. ``stats`` is in planning-grid cells; ``min_clearance_m`` is measured against
    the original (not inflated) map."""

    waypoints: np.ndarray
    stats: PlanResult
    resolution_m: float
    start_cell: Cell
    goal_cell: Cell
    length_m: float
    min_clearance_m: float

    @property
    def found(self) -> bool:
        return self.stats.found


def coarsen(grid: OccupancyGrid, resolution_m: float | None) -> OccupancyGrid:
    """Resample to cells of ``resolution_m`` (None, or not coarser than the map: unchanged).

    A coarse cell is blocked when any fine cell overlapping it is blocked; a coarse cell that
    reaches past the map edge counts the missing part as blocked (outside is not drivable). The
    factor need not be an integer (0.25 m cells on a 0.1 m map overlap fine cells partly).
    """
    if resolution_m is None or resolution_m <= grid.resolution_m * (1 + 1e-9):
        return grid
    ratio = resolution_m / grid.resolution_m
    rows = int(math.ceil(grid.rows / ratio - 1e-9))
    cols = int(math.ceil(grid.cols / ratio - 1e-9))
    blocked = grid.blocked
    for axis, n_out, n_in in ((0, rows, grid.rows), (1, cols, grid.cols)):
        edges = np.arange(n_out + 1) * ratio
        lo = np.floor(edges[:-1] + 1e-9).astype(np.int64)  # first fine index overlapped
        hi = np.ceil(edges[1:] - 1e-9).astype(np.int64)  # one past the last
        outside = hi > n_in
        hi = np.minimum(hi, n_in)
        # any() over overlapping index ranges via a cumulative count along the axis
        cs = np.concatenate([np.zeros_like(np.take(blocked, [0], axis=axis), dtype=np.int64),
                             np.cumsum(blocked, axis=axis, dtype=np.int64)], axis=axis)
        blocked = (np.take(cs, hi, axis=axis) - np.take(cs, lo, axis=axis)) > 0
        if outside.any():
            idx = [slice(None)] * 2
            idx[axis] = outside
            blocked[tuple(idx)] = True
    return OccupancyGrid(blocked, resolution_m, grid.origin_xy,
                         source=f"{grid.source}+coarsen({resolution_m:g} m)")


def snap_to_free(grid: OccupancyGrid, xy, radius_m: float, what: str) -> tuple[Cell, bool]:
    """The free cell of ``grid`` containing ``xy``, else the free cell whose centre is nearest to
    ``xy`` within ``radius_m``. Returns ((col, row), snapped). ``ValueError`` when there is none.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"{what} must be a finite (x, y) pair in metres, got {xy.tolist()!r}")
    c, r = (int(v) for v in grid.world_to_cell(xy))
    if not grid.in_bounds(np.array([c, r])):
        raise ValueError(f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) m lies outside the map "
                         f"({grid.width_m:.2f} x {grid.height_m:.2f} m from origin "
                         f"{grid.origin_xy})")
    if not grid.blocked[r, c]:
        return (c, r), False
    n = int(math.ceil(radius_m / grid.resolution_m))
    r0, r1 = max(r - n, 0), min(r + n + 1, grid.rows)
    c0, c1 = max(c - n, 0), min(c + n + 1, grid.cols)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    centres = grid.cell_to_world(np.stack([cc, rr], axis=-1))
    d = np.hypot(*(centres - xy).transpose(2, 0, 1))
    d[grid.blocked[r0:r1, c0:c1] | (d > radius_m)] = np.inf
    if not np.isfinite(d).any():
        raise ValueError(f"{what} ({xy[0]:.3f}, {xy[1]:.3f}) m is blocked on the planning grid "
                         f"({grid.source}) and no free cell lies within {radius_m:.2f} m")
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return (int(cc[i, j]), int(rr[i, j])), True


class WorldPlanner:
    """One map prepared for planning: inflated by ``inflation_m`` (at the map's resolution),
    then coarsened to ``resolution_m`` (None, or finer than the map: the map's resolution).
    Reuse it for replans on the same map."""

    def __init__(self, grid: OccupancyGrid, inflation_m: float, resolution_m: float | None):
        if inflation_m < 0 or not math.isfinite(inflation_m):
            raise ValueError("inflation_m must be a finite value >= 0")
        if resolution_m is not None and not (resolution_m > 0 and math.isfinite(resolution_m)):
            raise ValueError("resolution_m must be > 0 (or None for the map's resolution)")
        self.grid = grid
        self.inflation_m = float(inflation_m)
        self.planning_grid = coarsen(grid.inflate(inflation_m), resolution_m)
        self.resolution_m = self.planning_grid.resolution_m
        self.cells = GridPlanner(self.planning_grid.blocked, self.resolution_m)

    def plan(self, start_xy, goal_xy, cfg: PlannerConfig,
             snap_radius_m: float | None = None) -> WorldPlan:
        """Plan from ``start_xy`` to ``goal_xy`` (metres). A start or goal inside an obstacle of
        the original map, outside it, or farther than ``snap_radius_m`` (default: inflation plus
        two planning cells) from planning free space raises ``ValueError``."""
        radius = (self.inflation_m + 2 * self.resolution_m if snap_radius_m is None
                  else float(snap_radius_m))
        ends = []
        for what, xy in (("start", start_xy), ("goal", goal_xy)):
            p = np.asarray(xy, dtype=float)
            if (p.shape == (2,) and np.all(np.isfinite(p))
                    and self.grid.in_bounds(self.grid.world_to_cell(p))
                    and self.grid.is_blocked_world(p)):
                raise ValueError(f"{what} ({p[0]:.3f}, {p[1]:.3f}) m lies inside an obstacle "
                                 f"of the map ({self.grid.source or 'grid'})")
            cell, snapped = snap_to_free(self.planning_grid, p, radius, what)
            ends.append((p, cell, snapped))
        (s_xy, s_cell, s_snap), (g_xy, g_cell, g_snap) = ends

        if cfg.method == "classic":
            params = {"shorten": cfg.shorten}
        else:
            params = {
                "alpha": cfg.alpha, "weight_from": cfg.weight_from, "c2": cfg.c2,
                "beta": cfg.beta, "c1": cfg.c1,
                "influence_radius_m": cfg.influence_radius_m, "eps_m": cfg.eps_m,
                "penalty_in_g": cfg.penalty_in_g, "los_early_exit": cfg.los_early_exit,
                "shorten": cfg.shorten,
            }
        stats = self.cells.plan(s_cell, g_cell, cfg.method, **params)
        if not stats.found:
            return WorldPlan(np.empty((0, 2)), stats, self.resolution_m, s_cell, g_cell,
                             math.nan, math.nan)
        pts = self.planning_grid.cell_to_world(np.asarray(stats.path, dtype=float))
        # The exact end points replace their cells' centres (same cell: a sub-cell shift), or
        # are added in front of / behind a snapped cell.
        pts = np.vstack([s_xy, pts[1:]]) if not s_snap else np.vstack([s_xy, pts])
        pts = np.vstack([pts[:-1], g_xy]) if not g_snap else np.vstack([pts, g_xy])
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.hypot(*(pts[1:] - pts[:-1]).T) > 1e-9  # drop repeated points
        pts = pts[keep]
        length = float(np.hypot(*(pts[1:] - pts[:-1]).T).sum()) if len(pts) > 1 else 0.0
        samples = sample_polyline(pts, 0.25 * self.grid.resolution_m)
        clearance = float(self.grid.distance_at(samples).min())
        return WorldPlan(pts, stats, self.resolution_m, s_cell, g_cell, length, clearance)


def plan_world(grid: OccupancyGrid, start_xy, goal_xy, cfg: PlannerConfig, inflation_m: float,
               resolution_m: float | None = None, snap_radius_m: float | None = None) -> WorldPlan:
    """One plan in metres: ``WorldPlanner(grid, inflation_m, resolution_m).plan(...)``."""
    return WorldPlanner(grid, inflation_m, resolution_m).plan(start_xy, goal_xy, cfg,
                                                              snap_radius_m)
