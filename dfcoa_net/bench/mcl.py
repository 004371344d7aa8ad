"""MCL update-time benchmark (paper Algorithm 3 at NumBeams = 120; docs/design.md section 6 "MCL").

Owns ``run_mcl_bench`` (times full ``Mcl.step`` updates and the scan likelihood alone at forced
particle counts) and ``format_mcl_bench`` (a Markdown table); ``dfcoa-net bench mcl`` runs it.

Every timed step is a real update: the robot drives a straight line through a scenario-sized
map (35 m x 35 m at 0.1 m) so each tick's odometry exceeds the update thresholds, and the scan is
ray-cast from the true pose; the range limit is raised past the map's diagonal so every one of
the 120 beams is a valid return. The particle count is forced (particle_min = particle_max), so the
resampling still runs but cannot change the work. The baseline in the same run is the obvious
implementation: a Python loop over particles, each scoring its beams with numpy through
``OccupancyGrid.distance_at`` and the Gaussian formula; it runs on a handful of updates only and
is reported as a speed-up ratio against the vectorised likelihood.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.localization import LikelihoodField, LikelihoodWorkspace, Mcl
from dfcoa_net.maps import OccupancyGrid


def bench_map() -> OccupancyGrid:
    """A 35 x 35 m map in the spirit of the paper's Scenario 1: border walls and boxes."""
    rects = [(5, 8, 9, 10), (12, 3, 13, 12), (17, 15, 22, 17), (25, 5, 27, 13), (8, 20, 10, 30),
             (14, 24, 20, 25), (27, 22, 31, 24)]
    circles = [(20, 8, 1.0), (4, 15, 0.8), (24, 29, 1.2), (30, 17, 0.6)]
    return OccupancyGrid.from_shapes(35.0, 35.0, 0.1, rects=rects, circles=circles,
                                     border_m=0.2, source="bench")


def raycast(grid: OccupancyGrid, pose: np.ndarray, lidar: LidarConfig) -> np.ndarray:
    """Ranges (float32, +inf no return) by marching each beam in half-cell steps."""
    a = pose[2] - lidar.fov_rad / 2 + lidar.fov_rad / lidar.num_beams * np.arange(lidar.num_beams)
    step = grid.resolution_m / 2
    t = np.arange(step, lidar.range_max_m + step / 2, step)
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    hit = grid.is_blocked_world(pose[:2] + t[None, :, None] * u[:, None, :])
    r = np.where(hit.any(axis=1), t[np.argmax(hit, axis=1)], np.inf)
    return r.astype(np.float32)


def naive_log_likelihood(grid: OccupancyGrid, cfg: MclConfig, range_max_m: float,
                         poses: np.ndarray, beam_xy_m: np.ndarray) -> np.ndarray:
    """Baseline: per-particle Python loop, distance lookup and Gaussian evaluated every time."""
    out = np.empty(len(poses))
    sigma = cfg.measurement_noise_m
    norm = 1.0 / (sigma * math.sqrt(2 * math.pi))
    for i, (x, y, th) in enumerate(poses):
        c, s = math.cos(th), math.sin(th)
        pts = np.stack([x + c * beam_xy_m[:, 0] - s * beam_xy_m[:, 1],
                        y + s * beam_xy_m[:, 0] + c * beam_xy_m[:, 1]], axis=1)
        cr = grid.world_to_cell(pts)
        d = np.where(grid.in_bounds(cr), grid.distance_at(pts), cfg.max_likelihood_distance_m)
        d = np.minimum(d, cfg.max_likelihood_distance_m)
        p = cfg.z_hit * norm * np.exp(-0.5 * (d / sigma) ** 2) + cfg.z_rand / range_max_m
        out[i] = np.log(p).sum()
    return out


def _stats_ms(samples_s: list[float]) -> tuple[float, float]:
    a = np.asarray(samples_s) * 1e3
    return float(a.mean()), float(np.percentile(a, 90))


def run_mcl_bench(
    particle_counts: tuple[int, ...] = (500, 5000),
    updates: int = 300,
    warmup: int = 20,
    baseline_updates: int = 3,
    seed: int = 0,
    adaptive: bool = True,
    upsample: int = 1,
) -> list[dict]:
    """One row per forced particle count: full-update and likelihood-only mean/p90 (ms),
    baseline (ms) and the speed-up of the vectorised likelihood over the baseline. With
    ``adaptive`` a last row runs the paper's limits [50, 5000] with KLD-sampling free (its
    ``n_particles`` is the mean count over the timed updates). ``upsample`` is passed to the
    ``LikelihoodField``."""
    grid = bench_map()
    # a range limit beyond the map's diagonal, so all 120 subsampled beams are valid returns
    lidar = LidarConfig(num_beams=360, range_max_m=60.0)
    base_cfg = MclConfig(sensor_range_max_m=60.0)
    field = LikelihoodField(grid, base_cfg, upsample=upsample)  # shared, as agents would
    inc = lidar.fov_rad / lidar.num_beams
    n_ticks = warmup + updates
    # the straight drive along y = 2.5 m, 3 cm per tick (0.3 m/s at 10 Hz)
    truths = [np.array([2.0 + 0.03 * (k % 900), 2.5, 0.0]) for k in range(n_ticks + 1)]
    scans = [raycast(grid, p, lidar) for p in truths]
    rows = []
    limits = [(n, n, n) for n in particle_counts]
    if adaptive:
        limits.append((base_cfg.particle_min, base_cfg.particle_max, base_cfg.initial_particles))
    for n_min, n_max, n0 in limits:
        cfg = base_cfg.model_copy(update=dict(particle_min=n_min, particle_max=n_max,
                                              initial_particles=n0))
        mcl = Mcl(field, cfg, lidar, truths[0], np.random.default_rng(seed))
        mcl.step(truths[0], scans[0], -lidar.fov_rad / 2, inc)
        step_s, like_s, counts = [], [], []
        workspace = LikelihoodWorkspace()
        for k in range(1, n_ticks + 1):
            t0 = time.perf_counter()
            est = mcl.step(truths[k], scans[k], -lidar.fov_rad / 2, inc)
            t1 = time.perf_counter()
            beams = mcl.beam_endpoints(scans[k], -lidar.fov_rad / 2, inc)
            t2 = time.perf_counter()
            field.log_likelihood(mcl.particles, beams, workspace)
            t3 = time.perf_counter()
            if not est.updated or not n_min <= est.n_particles <= n_max:
                raise RuntimeError("benchmark step did not run a full update")
            if k > warmup:
                step_s.append(t1 - t0)
                like_s.append(t3 - t2)
                counts.append(est.n_particles)
        beams = mcl.beam_endpoints(scans[-1], -lidar.fov_rad / 2, inc)
        base_s = []
        for _ in range(baseline_updates):
            t0 = time.perf_counter()
            naive_log_likelihood(grid, cfg, field.range_max_m, mcl.particles, beams)
            base_s.append(time.perf_counter() - t0)
        step_mean, step_p90 = _stats_ms(step_s)
        like_mean, like_p90 = _stats_ms(like_s)
        base_mean, _ = _stats_ms(base_s)
        rows.append(dict(mode="forced" if n_min == n_max else f"KLD [{n_min}, {n_max}]",
                         n_particles=int(round(float(np.mean(counts)))),
                         n_beams=int(len(beams)), updates=updates,
                         step_mean_ms=step_mean, step_p90_ms=step_p90,
                         likelihood_mean_ms=like_mean, likelihood_p90_ms=like_p90,
                         baseline_likelihood_ms=base_mean,
                         speedup_x=base_mean / like_mean if like_mean > 0 else math.inf))
    return rows


_COLUMNS = (  # (header, row key, format)
    ("particles", "n_particles", "{}"), ("count", "mode", "{}"), ("beams", "n_beams", "{}"),
    ("updates", "updates", "{}"), ("update mean (ms)", "step_mean_ms", "{:.3f}"),
    ("update p90 (ms)", "step_p90_ms", "{:.3f}"),
    ("likelihood mean (ms)", "likelihood_mean_ms", "{:.3f}"),
    ("likelihood p90 (ms)", "likelihood_p90_ms", "{:.3f}"),
    ("naive loop likelihood (ms)", "baseline_likelihood_ms", "{:.1f}"),
    ("speed-up", "speedup_x", "{:.0f}x"),
)


def mcl_table(rows: list[dict]):
    from dfcoa_net.tables import TextTable

    return TextTable(tuple(h for h, _, _ in _COLUMNS),
                     [tuple(f.format(r[k]) for _, k, f in _COLUMNS) for r in rows],
                     align="llrrrrrrrr")


def mcl_tables(rows: list[dict]) -> list:
    """The figures of ``mcl_table`` as two tables narrow enough for a terminal: the whole
    update, and the likelihood against its baseline."""
    from dfcoa_net.tables import TextTable

    fmt = {k: f for _, k, f in _COLUMNS}

    def cells(keys):
        return [tuple(fmt[k].format(r[k]) for k in keys) for r in rows]

    return [
        TextTable(("particles", "count", "beams", "updates", "mean", "p90"), cells(
            ("n_particles", "mode", "n_beams", "updates", "step_mean_ms", "step_p90_ms")),
            title="MCL update, ms", align="llrrrr"),
        TextTable(("particles", "mean", "p90", "naive loop", "speed-up"), cells(
            ("n_particles", "likelihood_mean_ms", "likelihood_p90_ms",
             "baseline_likelihood_ms", "speedup_x")),
            title="likelihood of every particle, ms (baseline: a per-particle Python loop)",
            align="lrrrr"),
    ]


def format_mcl_bench(rows: list[dict]) -> str:
    return mcl_table(rows).markdown()
