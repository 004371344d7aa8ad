"""Benchmark: one whole in-process tick (leader + world + N agents) and a full run's wall time.

The tick is broken into its parts (VL step, world sense, agent steps, world step) so a slow part
is visible. The baseline side by side is real time itself (dt per tick) and the project's goal of
a 90 s scenario-1 run of 4 UGVs in under 15 s of wall time.
"""

from __future__ import annotations

import time

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.maps import OccupancyGrid


def run_tick_bench(scenario: Scenario, grid: OccupancyGrid, sim_s: float = 90.0) -> dict:
    from dfcoa_net.engine import build_fleet, step_tick

    n = scenario.formation.n_agents
    t_build = time.perf_counter()
    fleet = build_fleet(scenario, grid)
    build_s = time.perf_counter() - t_build
    names = ("leader", "sense", "agents", "world_step")
    parts: dict[str, list[float]] = {name: [] for name in (*names, "tick")}
    ticks = int(round(sim_s / scenario.dt_s))
    t_run = time.perf_counter()
    for k in range(ticks):
        marks: list[float] = []
        step_tick(fleet, k, marks)
        for name, a, b in zip(names, marks[:-1], marks[1:], strict=True):
            parts[name].append((b - a) * 1e3)
        parts["tick"].append((marks[-1] - marks[0]) * 1e3)
    run_s = time.perf_counter() - t_run
    return {"agents": n, "ticks": ticks, "sim_s": ticks * scenario.dt_s, "build_s": build_s,
            "run_s": run_s, "parts_ms": {k: (float(np.mean(v)), float(np.percentile(v, 90)))
                                         for k, v in parts.items()},
            "dt_ms": scenario.dt_s * 1e3}


def tick_table(r: dict):
    from dfcoa_net.tables import TextTable

    rt = r["sim_s"] / r["run_s"]
    return TextTable(
        ("part", "mean ms", "p90 ms"),
        [(k, f"{mean:.3f}", f"{p90:.3f}") for k, (mean, p90) in r["parts_ms"].items()],
        title=f"In-process tick, {r['agents']} UGVs, {r['ticks']} ticks "
              f"({r['sim_s']:.0f} s of sim); set-up {r['build_s']:.2f} s",
        caption=f"whole run: {r['run_s']:.2f} s wall for {r['sim_s']:.0f} s sim = "
                f"{rt:.1f}x real time (baseline: real time, dt = {r['dt_ms']:.0f} ms per "
                f"tick); goal 90 s in <= 15 s (6x): {'met' if rt >= 6 else 'NOT met'} "
                f"({r['run_s'] * 90 / r['sim_s']:.2f} s per 90 s)", align="lrr")


def format_tick_bench(r: dict) -> str:
    return tick_table(r).markdown()
