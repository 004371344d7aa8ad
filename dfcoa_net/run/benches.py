"""The ``dfcoa-net bench ...`` commands: run one benchmark module and return its Markdown table."""

from __future__ import annotations

from dfcoa_net.config import Scenario, load_scenario, resolve_scenario
from dfcoa_net.maps import OccupancyGrid, grid_from_config


def bench_mcl() -> str:
    from dfcoa_net.bench.mcl import format_mcl_bench, run_mcl_bench

    return format_mcl_bench(run_mcl_bench())


def bench_lidar() -> str:
    from dfcoa_net.bench.lidar import format_lidar_bench, run_lidar_bench

    return format_lidar_bench(run_lidar_bench())


def bench_tick(scenario: Scenario, grid: OccupancyGrid, sim_s: float) -> str:
    from dfcoa_net.bench.tick import format_tick_bench, run_tick_bench

    return format_tick_bench(run_tick_bench(scenario, grid, sim_s))


def scenario_plan_cases() -> list[tuple[str, OccupancyGrid, tuple, tuple, float, float]]:
    """(name, grid, start, goal, inflation_m, resolution_m) for each bundled scenario."""
    cases = []
    for name in ("scenario1", "scenario2"):
        sc, base = load_scenario(resolve_scenario(name))
        grid = grid_from_config(sc.map, base)
        cases.append((name, grid, tuple(sc.start), tuple(sc.goal), sc.leader.plan_inflation_m,
                      sc.leader.plan_resolution_m))
    return cases
