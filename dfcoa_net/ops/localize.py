"""``dfcoa-net localize``: one agent's MCL (``dfcoa_net.localization.mcl``) on a recorded real
laser log, scored against the log's corrected poses (docs/design.md section 6 "MCL").

The log (CARMEN, ``localization.carmen``) gives every scan, the raw wheel odometry between
scans and the SLAM-corrected pose of each. The map is built from the log's own returns seen
from the corrected poses, or given (a ROS map in the log's frame). The filter starts at the
first corrected pose with its usual initial covariance, steps once per scan with the raw
odometry, and is scored per scan: position and heading error, lost track (position error
above ``lost_m``), and the wall time of each update.

The sensor model takes the sensor's range from the log (its no-return reading), every beam of
the scan, lose-and-recover with AMCL's suggested averages (0.001, 0.1), and ``particles`` as
its floor: measured on the three Radish logs of the project's
data, the fleet's paper values (10 m, 120 beams, [50, 5000] particles) lose track on most
seeds, and 1000 particles hold every seed (docs/results.md "MCL on real laser logs").
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.geometry import wrap_angle
from dfcoa_net.localization.carmen import LaserLog
from dfcoa_net.localization.mcl import Mcl
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.rundir.files import write_atomic


@dataclass
class SeedRun:
    seed: int
    estimates: np.ndarray  # (K, 3)
    update_ms: np.ndarray  # (K,) wall time of each step

    def figures(self, log: LaserLog, lost_m: float) -> dict:
        pos = np.hypot(*(self.estimates[:, :2] - log.truth[:, :2]).T)
        head = np.abs(wrap_angle(self.estimates[:, 2] - log.truth[:, 2]))
        held = np.flatnonzero(pos <= lost_m)
        # from the first scan on which it is on track (a robot that starts lost), and from then
        # on whether it ever lost it again
        on = int(held[0]) if len(held) else None
        return {"seed": self.seed, "on_track_from_scan": on,
                "lost_after_on_track": bool(on is not None and np.any(pos[on:] > lost_m)),
                "position_rms_m": float(np.sqrt(np.mean(pos ** 2))),
                "position_max_m": float(pos.max()),
                "heading_rms_deg": float(np.degrees(np.sqrt(np.mean(head ** 2)))),
                "lost_fraction": float(np.mean(pos > lost_m)),
                "update_ms_p50": float(np.percentile(self.update_ms, 50)),
                "update_ms_p99": float(np.percentile(self.update_ms, 99))}


def localize_config(log: LaserLog, base: MclConfig, particles: int) -> tuple[MclConfig,
                                                                           LidarConfig]:
    """The MCL and LiDAR settings for this log: its sensor's range and beams, the particle
    floor ``particles`` (also the initial count)."""
    lidar = LidarConfig(num_beams=log.n_beams, fov_rad=math.pi, range_min_m=0.05,
                        range_max_m=log.max_range_m)
    cfg = base.model_copy(update={
        "sensor_range_max_m": log.max_range_m, "num_beams": log.n_beams,
        "particle_min": particles, "initial_particles": particles,
        "particle_max": max(base.particle_max, particles),
        # lose and recover with AMCL's suggested averages (a real robot can be kidnapped)
        "recovery_alpha_slow": base.recovery_alpha_slow or 0.001,
        "recovery_alpha_fast": base.recovery_alpha_fast or 0.1})
    return MclConfig.model_validate(cfg.model_dump()), lidar


def run_seed(log: LaserLog, grid: OccupancyGrid, cfg: MclConfig, lidar: LidarConfig,
             seed: int, start_offset_m: float = 0.0) -> SeedRun:
    """One run; ``start_offset_m``: the filter starts this far off (+x) the first corrected
    pose, with its usual tight covariance: a robot that starts lost must recover."""
    start = log.truth[0] + np.array([start_offset_m, 0.0, 0.0])
    mcl = Mcl(grid, cfg, lidar, start, np.random.default_rng(seed))
    est = np.empty_like(log.truth)
    ms = np.empty(len(log.t_s))
    for k in range(len(log.t_s)):
        t0 = time.perf_counter()
        e = mcl.step(log.odometry[k], log.ranges_m[k], log.angle_min_rad,
                     log.angle_increment_rad)
        ms[k] = (time.perf_counter() - t0) * 1000.0
        est[k] = e.pose
    return SeedRun(seed, est, ms)


def localize(log: LaserLog, grid: OccupancyGrid, base: MclConfig, seeds: list[int],
             particles: int = 1000, lost_m: float = 1.0, progress=None,
             start_offset_m: float = 0.0) -> tuple[dict, list]:
    cfg, lidar = localize_config(log, base, particles)
    runs = []
    for s in seeds:
        runs.append(run_seed(log, grid, cfg, lidar, s, start_offset_m))
        if progress is not None:
            progress(runs[-1].figures(log, lost_m))
    rows = [r.figures(log, lost_m) for r in runs]
    odo = np.hypot(*(log.odometry[:, :2] - log.truth[:, :2]).T)
    summary = {
        "scans": len(log.t_s), "beams": log.n_beams, "max_range_m": log.max_range_m,
        "particles": particles, "lost_m": lost_m, "start_offset_m": start_offset_m,
        "map_cells": [grid.cols, grid.rows],
        "map_resolution_m": grid.resolution_m,
        "raw_odometry_error_m": {"rms": float(np.sqrt(np.mean(odo ** 2))),
                                 "max": float(odo.max())},
        "seeds": rows,
        "position_rms_m_worst": max(r["position_rms_m"] for r in rows),
        "lost_seeds": sum(r["lost_fraction"] > 0 for r in rows)}
    return summary, runs


def write_localize(out: Path, name: str, log: LaserLog, grid: OccupancyGrid, summary: dict,
                   runs: list[SeedRun]) -> None:
    """``localize.json`` and ``localize.png`` (the map, the corrected path, the raw odometry,
    every seed's estimate; the position error per scan)."""
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "localize.json", json.dumps({"log": name, **summary}, indent=1) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.5),
                                  gridspec_kw={"width_ratios": [1.3, 1]})
    ox, oy = grid.origin_xy
    ax.imshow(grid.blocked, origin="lower", cmap="Greys", alpha=0.8,
              extent=(ox, ox + grid.width_m, oy, oy + grid.height_m))
    ax.plot(log.truth[:, 0], log.truth[:, 1], "k-", lw=1.2, label="corrected (reference)")
    ax.plot(log.odometry[:, 0], log.odometry[:, 1], ":", color="tab:gray", lw=1,
            label="raw odometry")
    for r in runs:
        ax.plot(r.estimates[:, 0], r.estimates[:, 1], lw=0.8, label=f"MCL seed {r.seed}")
        err = np.hypot(*(r.estimates[:, :2] - log.truth[:, :2]).T)
        ax2.plot(err, lw=0.8, label=f"seed {r.seed}")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{name}: {summary['scans']} scans, {summary['particles']} particles")
    ax2.axhline(summary["lost_m"], color="r", ls="--", lw=0.8, label="lost")
    ax2.set_xlabel("scan")
    ax2.set_ylabel("position error [m]")
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "localize.png", dpi=100)
    plt.close(fig)
