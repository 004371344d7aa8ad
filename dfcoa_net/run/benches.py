"""The ``dfcoa-net bench ...`` commands: run one benchmark module and return its Markdown table."""

from __future__ import annotations

from dfcoa_net.config import Scenario, load_scenario, resolve_scenario
from dfcoa_net.maps import OccupancyGrid


def bench_mcl() -> str:
    from dfcoa_net.bench.mcl import format_mcl_bench, run_mcl_bench

    return format_mcl_bench(run_mcl_bench())


def bench_lidar() -> str:
    from dfcoa_net.bench.lidar import format_lidar_bench, run_lidar_bench

    return format_lidar_bench(run_lidar_bench())


def bench_tick(scenario: Scenario, grid: OccupancyGrid, sim_s: float) -> str:
    from dfcoa_net.bench.tick import format_tick_bench, run_tick_bench

    return format_tick_bench(run_tick_bench(scenario, grid, sim_s))


def bench_plan(rows_per_map: int, data_dir: str | None = None, repeats: int = 3,
               use_pyastar: bool = True, **planner_overrides) -> str:
    """Classic vs improved A* (and pyastar2d when installed) on the bundled scenarios' maps and
    the MovingAI maps; improved A* as the leader's config has it unless overridden."""
    from dfcoa_net.bench.plan import format_plan_bench, run_plan_bench, scenario_case

    sc, _ = load_scenario(resolve_scenario("scenario1"))
    cfg = sc.leader.planner.model_copy(update={k: v for k, v in planner_overrides.items()
                                               if v is not None})
    cfg = type(cfg).model_validate(cfg.model_dump())  # validate the overrides
    rows = run_plan_bench(rows_per_map=rows_per_map, planner=cfg, repeats=repeats,
                          scenarios=[scenario_case(n) for n in ("scenario1", "scenario2")],
                          use_pyastar=use_pyastar, data_dir=data_dir)
    return f"improved A*: {cfg.model_dump()}\n" + format_plan_bench(rows)
