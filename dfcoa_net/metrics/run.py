"""From a Recording to ``metrics.json``: the glue between the engine's arrays and ``metrics``.

Adds what only a run knows: collisions per tick, the goal check on the formation (the VL must
reach the goal *and* the live UGVs' centroid must end within ``goal_radius_m + tau_c_m`` of it),
the time to goal of the formation (its centroid within that radius for good) and of the VL,
the VFH profile used, and the planner's statistics.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.metrics.core import RunArrays, compute_metrics, latency_stats, metric_series
from dfcoa_net.metrics.faults import fault_table
from dfcoa_net.metrics.latency import decode, percentiles_ms
from dfcoa_net.metrics.progress import stuck_spells
from dfcoa_net.metrics.verdict import verdict
from dfcoa_net.recording import Recording


def run_arrays(rec: Recording) -> RunArrays:
    return RunArrays(rec.t_s, rec.poses, rec.twists, rec.alive, rec.vl_pose, rec.vl_twist,
                     rec.slots(), rec.est_pose)


def collisions_per_tick(rec: Recording) -> np.ndarray:
    per_tick = np.zeros(rec.ticks, dtype=int)
    for tick, _i, _kind in rec.collisions:
        per_tick[tick] += 1
    return per_tick


def formation_time_to_goal(rec: Recording, radius_m: float) -> float | None:
    """When the live UGVs' centroid came within ``radius_m`` of the goal for good (it stays
    within until the end of the run); None when it never did. The VL's own time to goal is
    ``time_to_goal_vl_s``."""
    live = rec.alive & np.isfinite(rec.poses[..., 0])
    n = live.sum(axis=1)
    xy = np.where(live[..., None], rec.poses[..., :2], 0.0).sum(axis=1) / np.maximum(n, 1)[:, None]
    inside = (n > 0) & (np.hypot(*(xy - np.asarray(rec.goal)).T) <= radius_m)
    if len(inside) == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    first = 0 if len(outside) == 0 else int(outside[-1]) + 1
    return float(rec.t_s[first])


def command_steps(rec: Recording) -> tuple[float | None, float | None]:
    """The largest change of any robot's commanded v (m/s) and omega (rad/s) from one tick to
    the next while it was alive in both: how smooth the commands are (a chattering agent jumps
    0 <-> 0.6 m/s); None for a run under two ticks."""
    cmd, alive = np.asarray(rec.cmd, dtype=float), np.asarray(rec.alive, dtype=bool)
    if len(cmd) < 2:
        return None, None
    both = alive[1:] & alive[:-1]
    step = np.abs(np.diff(cmd, axis=0))  # (T - 1, N, 2)
    step[~both | ~np.isfinite(step).all(axis=-1)] = 0.0
    return float(step[..., 0].max()), float(step[..., 1].max())


def run_metrics(rec: Recording, grid: OccupancyGrid, scenario: Scenario,
                window: tuple[float, float] | None = None,
                series: dict | None = None, invalid_messages: int = 0) -> tuple[dict, dict]:
    run = run_arrays(rec)
    series = series if series is not None else metric_series(run, scenario.metrics, grid)
    networked = rec.run_mode != "simulate"  # wall-clock figures only where there is a network
    lat = np.asarray(rec.latency_ms, dtype=float)
    finite = np.isfinite(lat)
    m = compute_metrics(run, scenario.metrics, grid, window=window, series=series,
                        collisions=collisions_per_tick(rec), goal_xy=tuple(scenario.goal),
                        invalid_messages=invalid_messages,
                        deadline_misses=np.asarray(rec.deadline_misses, dtype=int),
                        latency_ms=lat[finite] if networked else None,
                        latency_t_s=(np.broadcast_to(np.asarray(rec.t_s)[:, None], lat.shape)
                                     [finite] if networked else None),
                        goal_radius_m=scenario.leader.goal_radius_m, scenario=rec.scenario_name,
                        seed=rec.seed, mode=rec.run_mode)
    live = rec.alive[-1] & np.isfinite(rec.poses[-1, :, 0])
    centroid = rec.poses[-1, live, :2].mean(axis=0) if live.any() else np.full(2, np.nan)
    final_err = float(np.hypot(*(centroid - rec.goal)))
    m["vl_goal_reached"] = m["goal_reached"]
    m["time_to_goal_vl_s"] = m["time_to_goal_s"]
    m["time_to_goal_formation_s"] = formation_time_to_goal(
        rec, scenario.leader.goal_radius_m + scenario.metrics.tau_c_m)
    m["final_centroid_goal_distance_m"] = final_err if np.isfinite(final_err) else None
    m["command_step_max_mps"], m["command_step_max_radps"] = command_steps(rec)
    m["stuck"] = stuck_spells(rec.t_s, rec.poses, rec.alive, rec.vl_pose, rec.slots(),
                              scenario.metrics)
    m["goal_reached"] = bool(m["goal_reached"]) and bool(
        final_err <= scenario.leader.goal_radius_m + scenario.metrics.tau_c_m)
    if not m["goal_reached"]:
        m["time_to_goal_s"] = None  # one meaning of "goal": the formation, not only the VL
    m["interrupted"] = rec.interrupted
    if rec.latency_hdr:  # the control loop as the world's HdrHistograms recorded it (design 12)
        p = percentiles_ms(decode(rec.latency_hdr), (50.0, 90.0, 99.0))
        m["latency_ms"] = {k: p[k] for k in ("p50", "p90", "p99", "max")}
    comp = np.asarray(rec.compute_ms, dtype=float)
    m["agent_compute_ms"] = (latency_stats(comp[np.isfinite(comp)]) if networked else None)
    m["vfh_profile"] = scenario.vfh.profile
    m["control_law"] = scenario.controller.law
    m["formation_shape"] = scenario.formation.shape
    # wall-clock figures stay out of metrics.json (same seed => same bytes); see timing.json
    m["planner"] = {"method": scenario.leader.planner.method,
                    **{k: v for k, v in rec.plan_stats.items() if k != "seconds"}}
    m["ticks_missing"] = len(rec.missing_ticks)
    if window is None:
        m["verdict"] = verdict(rec, m)
    if window is None and any(e["source"] == "supervisor" for e in rec.events):
        # wall-clock delays (detection, takeover) make a faulted run's metrics.json vary
        m["faults"] = fault_table(rec, run, scenario, grid, series, collisions_per_tick(rec))
    return m, series
