"""World LiDAR and world-tick benchmark (docs/design.md section 4: one compiled pass over all
beams).

Owns ``run_lidar_bench`` (times ``LidarModel.scan`` for several fleet sizes, a fixed-step ray
march baseline in the same run, and one whole ``WorldSim.sense`` + ``step``), ``format_lidar_bench``
(a Markdown table); ``dfcoa-net bench lidar`` runs it.

The map is scenario sized: 35 m x 35 m at 0.1 m with border walls and twelve boxes. Robots are
placed at random free poses (clear of obstacles and of each other), with a fresh pose set for
every timed scan from a pool drawn before timing. The scan is the full sensor (map, other
robots' bodies, noise). The baseline is the obvious vectorised implementation of the map part
alone: every beam sampled at half-cell steps until it hits (``march_map_ranges``), run on a few
scans and reported as a ratio. The LiDAR kernels are compiled (or loaded from numba's cache)
before anything is timed, and the first scans of every case are untimed warm-up. Targets:
4 robots x 360 beams <= 0.3 ms, 64 robots <= 40 ms.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dfcoa_net.config import LidarConfig, OdometryConfig, RobotConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.world.lidar import LidarModel, march_map_ranges
from dfcoa_net.world.lidar import warmup as lidar_warmup
from dfcoa_net.world.sim import WorldSim


def bench_map() -> OccupancyGrid:
    """35 x 35 m, 0.1 m cells, border walls and twelve boxes of assorted sizes."""
    rects = [(4, 6, 7, 9), (10, 2, 11, 10), (15, 12, 20, 14), (24, 4, 26, 11), (7, 18, 9, 27),
             (13, 22, 19, 23), (25, 20, 29, 22), (29, 27, 31, 33), (2, 29, 6, 31),
             (19, 29, 22, 32), (30, 12, 33, 14), (17, 5, 18.5, 6.5)]
    return OccupancyGrid.from_shapes(35.0, 35.0, 0.1, rects=rects, border_m=0.2, source="bench")


def free_poses(grid: OccupancyGrid, n: int, radius_m: float, rng: np.random.Generator
               ) -> np.ndarray:
    """n random poses with the body clear of the map (plus a margin) and of each other."""
    out: list[np.ndarray] = []
    while len(out) < n:
        xy = rng.uniform([0.5, 0.5], [grid.width_m - 0.5, grid.height_m - 0.5])
        if grid.distance_at(xy) <= radius_m + 0.2:
            continue
        if any(math.hypot(*(xy - p[:2])) < 2 * radius_m + 0.1 for p in out):
            continue
        out.append(np.r_[xy, rng.uniform(-math.pi, math.pi)])
    return np.array(out)


def _stats_ms(samples_s: list[float]) -> tuple[float, float]:
    a = np.asarray(samples_s) * 1e3
    return float(a.mean()), float(np.percentile(a, 90))


def run_lidar_bench(
    robot_counts: tuple[int, ...] = (4, 16, 64),
    num_beams: int = 360,
    scans: int = 100,
    warmup: int = 10,
    baseline_scans: int = 3,
    world_ticks: int = 200,
    seed: int = 0,
) -> list[dict]:
    """One row per fleet size (scan mean/p90 ms, baseline mean ms, speed-up) and one row for a
    4-robot ``WorldSim.sense`` + ``step`` tick (baseline fields are None there)."""
    lidar_warmup()
    grid = bench_map()
    robot = RobotConfig()
    lidar = LidarConfig(num_beams=num_beams)
    model = LidarModel(grid, lidar, robot.body_radius_m)
    rng = np.random.default_rng(seed)
    rows = []
    for n in robot_counts:
        pool = [free_poses(grid, n, robot.body_radius_m, rng) for _ in range(10)]
        samples = []
        for k in range(warmup + scans):
            poses = pool[k % len(pool)]
            t0 = time.perf_counter()
            model.scan(poses, None, rng)
            if k >= warmup:
                samples.append(time.perf_counter() - t0)
        base = []
        for k in range(baseline_scans):
            poses = pool[k % len(pool)]
            origins = np.repeat(poses[:, :2], num_beams, axis=0)
            angles = (poses[:, 2:3] + model.beam_angles()).ravel()
            t0 = time.perf_counter()
            march_map_ranges(grid, origins, angles, lidar.range_max_m, grid.resolution_m / 2)
            base.append(time.perf_counter() - t0)
        mean, p90 = _stats_ms(samples)
        base_mean, _ = _stats_ms(base)
        rows.append(dict(case="lidar scan", robots=n, beams=num_beams, samples=scans,
                         mean_ms=mean, p90_ms=p90, baseline_ms=base_mean,
                         speedup_x=base_mean / mean if mean > 0 else math.inf))
    rows.append(_world_tick_row(grid, robot, lidar, world_ticks, warmup, seed))
    return rows


def _world_tick_row(grid: OccupancyGrid, robot: RobotConfig, lidar: LidarConfig, ticks: int,
                    warmup: int, seed: int) -> dict:
    n = 4
    rng = np.random.default_rng(seed + 1)
    sim = WorldSim(grid, robot, lidar, OdometryConfig(), [],
                   free_poses(grid, n, robot.body_radius_m, rng), 0.1, rng)
    cmds = np.tile([0.3, 0.0], (n, 1))
    samples = []
    for k in range(warmup + ticks):
        cmds[:, 1] = 0.5 * math.sin(0.05 * k)  # gentle weaving, so poses keep changing
        t0 = time.perf_counter()
        sim.sense()
        sim.step(cmds)
        if k >= warmup:
            samples.append(time.perf_counter() - t0)
    mean, p90 = _stats_ms(samples)
    return dict(case="world sense+step", robots=n, beams=lidar.num_beams, samples=ticks,
                mean_ms=mean, p90_ms=p90, baseline_ms=None, speedup_x=None)


def lidar_table(rows: list[dict]):
    from dfcoa_net.tables import TextTable, align_figures

    cells = []
    for r in rows:
        base = "-" if r["baseline_ms"] is None else f"{r['baseline_ms']:.1f}"
        ratio = "-" if r["speedup_x"] is None else f"{r['speedup_x']:.0f}x"
        cells.append((r["case"], str(r["robots"]), str(r["beams"]), str(r["samples"]),
                      f"{r['mean_ms']:.2f}", f"{r['p90_ms']:.2f}", base, ratio))
    return TextTable(("case", "robots", "beams", "samples", "mean (ms)", "p90 (ms)",
                      "baseline (ms)", "speed-up"), cells,
                     align=align_figures(8))


def format_lidar_bench(rows: list[dict]) -> str:
    return lidar_table(rows).markdown()
