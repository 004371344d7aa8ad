"""The ``dfcoa-net bench ...`` commands: each runs one benchmark of ``dfcoa_net.bench`` and
prints its tables (ratios against a baseline run side by side): rich tables in the style of
every command (``dfcoa_net.tables``), or with ``--markdown`` the Markdown of
docs/benchmarks.md."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError

from dfcoa_net.cli.app import (
    ModeOpt,
    SpeedOpt,
    bench_app,
    console,
    err_console,
    fail,
    fleet_overrides,
    load,
)
from dfcoa_net.config import Mode

MarkdownOpt = Annotated[bool, typer.Option(
    "--markdown", help="Print Markdown tables (as in docs/benchmarks.md) instead.")]


def show(tables, markdown: str | None = None) -> None:
    """Print ``TextTable``s as rich tables, or the Markdown text when given (--markdown)."""
    if markdown is not None:
        typer.echo(markdown)
        return
    for t in tables:
        console.print(t.rich())


def note(msg: str) -> None:
    err_console.print(f"note: {msg}", markup=False, highlight=False, soft_wrap=True)


def _planner_error(exc: ValidationError) -> str:
    """One line per bad option: ``--weight-from: Input should be 'goal' or 'start'``."""
    return "\n".join(f"--{'.'.join(map(str, e['loc'])).replace('_', '-')}: "
                     + str(e["msg"]).removeprefix("Value error, ") for e in exc.errors())


@bench_app.command("plan")
def bench_plan(
    rows: Annotated[int, typer.Option(min=1, help="Rows per MovingAI .scen file.")] = 200,
    repeats: Annotated[int, typer.Option(min=1, help="Timed runs per query and call, after "
                                         "one warm-up (the median is kept).")] = 7,
    data: Annotated[Path | None, typer.Option(
        "--data", "--data-dir", show_default=False,
        help="MovingAI maps: a folder, or one .map X.map whose scenarios are X.map.scen, "
        "X.scen or X-random-1.scen. Default: $DFCOA_DATA, else shared/data beside the "
        "repository.")] = None,
    pyastar: Annotated[bool, typer.Option(help="Also time pyastar2d (bench extra).")] = True,
    alpha: Annotated[float | None, typer.Option(help="Improved A*'s alpha.")] = None,
    beta: Annotated[float | None, typer.Option(help="Improved A*'s beta (o(n) term).")] = None,
    weight_from: Annotated[str | None, typer.Option(help="goal (the literal r of docs/design.md "
                                                    "section 5) or start (Pohl's ramp).")] = None,
    markdown: MarkdownOpt = False,
) -> None:
    """Improved vs classic A* (and pyastar2d when installed: whole call against whole call,
    kernel against kernel) on MovingAI maps, and apart on the scenario maps."""
    from dfcoa_net.bench.data import DataError, movingai_maps, resolve_data
    from dfcoa_net.bench.plan import (
        PYASTAR_NOTE,
        format_plan_bench,
        plan_tables,
        pyastar_module,
        run_plan_bench,
        scenario_case,
    )
    from dfcoa_net.loader import load_scenario, resolve_scenario
    from dfcoa_net.maps import MapError

    sc, _ = load_scenario(resolve_scenario("scenario1"))
    overrides = {k: v for k, v in (("alpha", alpha), ("beta", beta),
                                   ("weight_from", weight_from)) if v is not None}
    try:
        cfg = type(sc.leader.planner).model_validate({**sc.leader.planner.model_dump(),
                                                      **overrides})
    except ValidationError as exc:
        raise fail(_planner_error(exc)) from exc
    if pyastar and pyastar_module() is None:
        note("pyastar2d is not installed (pip install 'dfcoa-net[bench]'): its columns are "
             "left out")
    try:
        maps = movingai_maps(resolve_data(data), note=note)
        result = run_plan_bench(
            maps, rows_per_map=rows, planner=cfg, repeats=repeats,
            scenarios=[scenario_case(n) for n in ("scenario1", "scenario2")],
            use_pyastar=pyastar)
    except (DataError, MapError) as exc:
        raise fail(str(exc)) from exc
    if markdown:
        typer.echo(f"improved A*: {cfg.model_dump()}\n" + format_plan_bench(result))
        return
    console.print(f"improved A*: {cfg.model_dump()}", highlight=False, markup=False,
                  soft_wrap=True)
    show(plan_tables(result))
    if any("pyastar_us" in r for r in result):
        console.print(PYASTAR_NOTE, highlight=False, markup=False)


@bench_app.command("mcl")
def bench_mcl(markdown: MarkdownOpt = False) -> None:
    """MCL update time at 500 and 5000 particles x 120 beams."""
    from dfcoa_net.bench.mcl import format_mcl_bench, mcl_tables, run_mcl_bench

    rows = run_mcl_bench()
    show(mcl_tables(rows), format_mcl_bench(rows) if markdown else None)


@bench_app.command("lidar")
def bench_lidar(markdown: MarkdownOpt = False) -> None:
    """World LiDAR time for 4, 16 and 64 robots x 360 beams."""
    from dfcoa_net.bench.lidar import lidar_table, run_lidar_bench

    table = lidar_table(run_lidar_bench())
    show([table], table.markdown() if markdown else None)


@bench_app.command("tick")
def bench_tick(
    scenario: Annotated[str, typer.Argument(help="Scenario.")] = "scenario1",
    agents: Annotated[int, typer.Option(min=1)] = 4,
    sim_s: Annotated[float, typer.Option(min=1.0, help="Simulated seconds to run.")] = 90.0,
    markdown: MarkdownOpt = False,
) -> None:
    """One whole in-process tick (world + leader + N agents), and a full run's wall time."""
    from dfcoa_net.bench.tick import run_tick_bench, tick_table

    sc, grid = load(scenario, fleet_overrides(agents))
    table = tick_table(run_tick_bench(sc, grid, sim_s))
    show([table], table.markdown() if markdown else None)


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
    markdown: MarkdownOpt = False,
) -> None:
    """The networked fleet against the in-process run: start-up, speed, latency, memory; or
    (--security compare) what credentials, access control and TLS cost."""
    from dfcoa_net.bench.up import (
        SECURITY,
        run_security_bench,
        run_up_bench,
        security_table,
        up_table,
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
            table = security_table(runs)
        else:
            table = up_table(run_up_bench(sc, grid, sim_s, mode, speed, security))
    except (StartPoseError, PlanningError, RuntimeError) as exc:
        raise fail(str(exc)) from exc
    show([table], table.markdown() if markdown else None)


@bench_app.command("scale")
def bench_scale(
    scenario: Annotated[str, typer.Argument(help="Scenario.")] = "open60",
    agents: Annotated[int, typer.Option(min=1, max=256)] = 64,
    hosts: Annotated[int, typer.Option(min=1, max=16, help="Hosts: network namespaces on "
                                       "one bridge, a router each.")] = 4,
    mode: ModeOpt = Mode.realtime,
    speed: SpeedOpt = 1.0,
    sim_s: Annotated[float, typer.Option(min=1.0, help="Simulated seconds to run.")] = 30.0,
    json_out: Annotated[Path | None, typer.Option(
        "--json", metavar="FILE", help="Also write every figure (each process's) as JSON.")]
    = None,
    markdown: MarkdownOpt = False,
) -> None:
    """The fleet scaled out: HOSTS network-namespace hosts with a router each (linked over
    TLS), world, leader and recorder on the first, the agents spread evenly; start-up, speed,
    latency, misses, collisions, and CPU and memory per process. Needs root."""
    from dfcoa_net.bench.scale import run_scale_bench, save_scale_bench, scale_table
    from dfcoa_net.fleet import StartPoseError
    from dfcoa_net.leader.core import PlanningError
    from dfcoa_net.ops.netns import NetnsError

    sc, grid = load(scenario, fleet_overrides(agents))
    try:
        r = run_scale_bench(sc, grid, hosts, sim_s, mode, speed,
                            progress=lambda m: typer.echo(m, err=True))
    except NetnsError as exc:
        raise fail(f"bench scale: {exc}") from exc
    except (StartPoseError, PlanningError, RuntimeError, ValueError) as exc:
        raise fail(str(exc)) from exc
    if json_out is not None:
        save_scale_bench(r, json_out)
    table = scale_table(r)
    show([table], table.markdown() if markdown else None)


@bench_app.command("shm")
def bench_shm(
    rounds: Annotated[int, typer.Option(min=10, max=100_000, help="Round trips per size "
                                        "and transport.")] = 400,
    markdown: MarkdownOpt = False,
) -> None:
    """Zenoh's shared-memory transport against TCP: a ping-pong between two processes
    through one router on loopback, a scan-sized payload and larger ones."""
    from dfcoa_net.bench.shm import run_shm_bench, shm_table

    try:
        rows = run_shm_bench(rounds)
    except RuntimeError as exc:
        raise fail(f"bench shm: {exc}") from exc
    table = shm_table(rows, rounds)
    show([table], table.markdown() if markdown else None)


@bench_app.command("codec")
def bench_codec(
    scenario: Annotated[str, typer.Argument(help="Scenario (its beam count and fleet size).")]
    = "scenario1",
    agents: Annotated[int | None, typer.Option(min=1, max=256, show_default=False,
                                               help="Fleet size of the truth frame.")] = None,
    calls: Annotated[int, typer.Option(min=10, max=1_000_000, help="Calls per timed batch.")]
    = 2000,
    repeats: Annotated[int, typer.Option(min=1, max=100, help="Timed batches (the median is "
                                         "kept).")] = 7,
    markdown: MarkdownOpt = False,
) -> None:
    """The wire codec on every message of a tick: encode and strict decode against a bare
    msgpack unpack of the same payload."""
    from dfcoa_net.bench.codec import codec_table, run_codec_bench

    sc, _grid = load(scenario, fleet_overrides(agents))
    table = codec_table(run_codec_bench(sc, calls, repeats), calls, repeats)
    show([table], table.markdown() if markdown else None)
