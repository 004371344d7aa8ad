"""The ``dfcoa-net bench ...`` commands: each runs one benchmark of ``dfcoa_net.bench`` and
prints its Markdown table (ratios against a baseline run side by side)."""

from __future__ import annotations

from typing import Annotated

import typer
from pydantic import ValidationError

from dfcoa_net.cli.app import ModeOpt, SpeedOpt, bench_app, fail, fleet_overrides, load
from dfcoa_net.config import Mode


@bench_app.command("plan")
def bench_plan(
    rows: Annotated[int, typer.Option(min=1, help="Rows per MovingAI .scen file.")] = 50,
    repeats: Annotated[int, typer.Option(min=1, help="Runs per query (fastest kept).")] = 3,
    data_dir: Annotated[str | None, typer.Option(help="MovingAI folder (default: "
                                                 "shared/data/movingai beside the repo).")] = None,
    pyastar: Annotated[bool, typer.Option(help="Also time pyastar2d (bench extra).")] = True,
    alpha: Annotated[float | None, typer.Option(help="Improved A*'s alpha.")] = None,
    beta: Annotated[float | None, typer.Option(help="Improved A*'s beta (o(n) term).")] = None,
    weight_from: Annotated[str | None, typer.Option(help="goal (the literal r of docs/design.md "
                                                    "section 5) or start (Pohl's ramp).")] = None,
) -> None:
    """Improved vs classic A* (and pyastar2d when installed) on scenario and MovingAI maps."""
    from dfcoa_net.bench.plan import format_plan_bench, run_plan_bench, scenario_case
    from dfcoa_net.loader import load_scenario, resolve_scenario

    sc, _ = load_scenario(resolve_scenario("scenario1"))
    overrides = {k: v for k, v in (("alpha", alpha), ("beta", beta),
                                   ("weight_from", weight_from)) if v is not None}
    try:
        cfg = type(sc.leader.planner).model_validate({**sc.leader.planner.model_dump(),
                                                      **overrides})
        table = format_plan_bench(run_plan_bench(
            rows_per_map=rows, planner=cfg, repeats=repeats,
            scenarios=[scenario_case(n) for n in ("scenario1", "scenario2")],
            use_pyastar=pyastar, data_dir=data_dir))
    except (ValidationError, FileNotFoundError) as exc:
        raise fail(str(exc)) from exc
    typer.echo(f"improved A*: {cfg.model_dump()}\n" + table)


@bench_app.command("mcl")
def bench_mcl() -> None:
    """MCL update time at 500 and 5000 particles x 120 beams."""
    from dfcoa_net.bench.mcl import format_mcl_bench, run_mcl_bench

    typer.echo(format_mcl_bench(run_mcl_bench()))


@bench_app.command("lidar")
def bench_lidar() -> None:
    """World LiDAR time for 4, 16 and 64 robots x 360 beams."""
    from dfcoa_net.bench.lidar import format_lidar_bench, run_lidar_bench

    typer.echo(format_lidar_bench(run_lidar_bench()))


@bench_app.command("tick")
def bench_tick(
    scenario: Annotated[str, typer.Argument(help="Scenario.")] = "scenario1",
    agents: Annotated[int, typer.Option(min=1)] = 4,
    sim_s: Annotated[float, typer.Option(help="Simulated seconds to run.")] = 90.0,
) -> None:
    """One whole in-process tick (world + leader + N agents), and a full run's wall time."""
    from dfcoa_net.bench.tick import format_tick_bench, run_tick_bench

    sc, grid = load(scenario, fleet_overrides(agents))
    typer.echo(format_tick_bench(run_tick_bench(sc, grid, sim_s)))


@bench_app.command("up")
def bench_up(
    scenario: Annotated[str, typer.Argument(help="Scenario.")] = "scenario1",
    agents: Annotated[int, typer.Option(min=1, max=256)] = 4,
    mode: ModeOpt = Mode.lockstep,
    speed: SpeedOpt = 1.0,
    sim_s: Annotated[float, typer.Option(min=1.0, help="Simulated seconds to run.")] = 90.0,
    security: Annotated[str, typer.Option(
        help="secured (the default of up), insecure, tls, or compare: all three side by "
        "side, --insecure the baseline.")] = "secured",
    repeat: Annotated[int, typer.Option(min=1, max=20, help="compare: interleaved runs of "
                                        "each setting (medians are printed).")] = 3,
) -> None:
    """The networked fleet against the in-process run: start-up, speed, latency, memory; or
    (--security compare) what credentials, access control and TLS cost."""
    from dfcoa_net.bench.up import (
        SECURITY,
        format_security_bench,
        format_up_bench,
        run_security_bench,
        run_up_bench,
    )
    from dfcoa_net.fleet import StartPoseError
    from dfcoa_net.leader.core import PlanningError

    if security not in (*SECURITY, "compare"):
        raise fail(f"--security {security!r}: one of {', '.join(SECURITY)}, compare")
    sc, grid = load(scenario, fleet_overrides(agents))
    try:
        if security == "compare":
            runs = run_security_bench(sc, grid, sim_s, mode, speed, repeat,
                                      progress=lambda m: typer.echo(m, err=True))
            typer.echo(format_security_bench(runs))
            return
        result = run_up_bench(sc, grid, sim_s, mode, speed, security)
    except (StartPoseError, PlanningError, RuntimeError) as exc:
        raise fail(str(exc)) from exc
    typer.echo(format_up_bench(result))
