"""Commands that run or watch a networked fleet: up, experiment, status."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from pydantic import ValidationError

from dfcoa_net.cli.app import (
    AgentsOpt,
    FleetOpt,
    InsecureOpt,
    Law,
    ModeOpt,
    SecretsOpt,
    SeedOpt,
    Shape,
    SpeedOpt,
    VfhProfile,
    ZenohConfigOpt,
    app,
    console,
    fail,
    fleet_overrides,
    load,
    log_config,
    security_of,
)
from dfcoa_net.config import ConfigError, Mode, NetworkConfig
from dfcoa_net.loader import format_validation_error
from dfcoa_net.logs import setup_logging
from dfcoa_net.maps import MapError


@app.command()
def up(
    ctx: typer.Context,
    scenario_arg: Annotated[str | None, typer.Argument(
        metavar="SCENARIO", help="Bundled scenario name or TOML file (default: scenario1).",
        show_default=False)] = None,
    agents: AgentsOpt = None,
    scenario: Annotated[str | None, typer.Option(
        "--scenario", help="The same as SCENARIO (kept for scripts that use it).")] = None,
    shape: Annotated[Shape | None, typer.Option(help="Formation shape override.")] = None,
    vfh_profile: Annotated[VfhProfile | None, typer.Option(help="VFH* parameter profile.")] = None,
    law: Annotated[Law | None, typer.Option(
        help="Formation law: corrected (default), or paper: as the paper prints it.")] = None,
    mode: ModeOpt = Mode.lockstep,
    speed: SpeedOpt = 1.0,
    seed: SeedOpt = None,
    out: Annotated[Path | None, typer.Option(
        metavar="DIR", help="Run directory (default runs/<utc>-<scenario>).")] = None,
    fleet: FleetOpt = "default",
    connect: Annotated[str | None, typer.Option(
        metavar="ENDPOINT",
        help="Use this router (e.g. another host's) instead of starting one.")] = None,
    only: Annotated[str | None, typer.Option(
        metavar="ROLES",
        help="Start only these: world, leader, recorder, agents[:3,4 or 1-4].")] = None,
    fault: Annotated[list[str] | None, typer.Option(
        metavar="FAULT",
        help="A fault, in simulated seconds (repeatable; added to the scenario file's faults): "
        "kill:agent2@30s, kill:leader@30s, freeze:agent1@20s+5s, restart:agent3@40s+3s, "
        "delay:agent1=200ms~50ms@10s-60s (each direction of its link), "
        "partition:leader@25s+3s (black hole), reset:agent2@30s, "
        "disturb:agent1[=V,W]@0s-18s. +D is a duration, -T an end time.")] = None,
    standby: Annotated[bool, typer.Option(
        help="Also run a hot-standby leader that takes over when the primary dies.")] = False,
    force: Annotated[bool, typer.Option(
        help="Start even where this machine's memory looks too small for the fleet.")] = False,
    secrets: SecretsOpt = None,
    tls: Annotated[bool, typer.Option(
        help="Every link of this host over mutual TLS (certificates made for the run).")] = False,
    insecure: InsecureOpt = False,
    zenoh_config: ZenohConfigOpt = None,
    view: Annotated[bool, typer.Option(
        help="Also start the live view: a Foxglove WebSocket server on --view-port.")] = False,
    view_port: Annotated[int, typer.Option(min=1, max=65535, metavar="PORT",
                                           help="The live view's port.")] = 8765,
) -> None:
    """Start router, world, recorder, leader and N agents as separate OS processes, run the
    mission (with its fault schedule), stop them all cleanly and print the Table 5 report."""
    from dfcoa_net.fleet import StartPoseError
    from dfcoa_net.leader.core import PlanningError
    from dfcoa_net.ops.faults import FaultSpecError, parse_fault, with_faults
    from dfcoa_net.ops.progress import UpProgress
    from dfcoa_net.ops.request import resolve_request
    from dfcoa_net.ops.supervisor import run_fleet
    from dfcoa_net.rundir.files import default_run_dir
    from dfcoa_net.rundir.outputs import recorded_notes
    from dfcoa_net.rundir.report import console_table

    setup_logging(log_config(ctx), "supervisor", 0)
    if scenario_arg is not None and scenario is not None and scenario_arg != scenario:
        raise fail(f"two scenarios: {scenario_arg} and --scenario {scenario}; give one")
    sc, grid = load(scenario_arg or scenario or "scenario1",
                    fleet_overrides(agents, seed, shape, vfh_profile, law))
    try:
        sc = with_faults(sc, [parse_fault(f) for f in fault or ()])
    except FaultSpecError as exc:
        raise fail(str(exc)) from exc
    except ValidationError as exc:
        raise fail(format_validation_error("--fault", exc, top=None)) from exc
    run_dir = out or default_run_dir(sc.name)
    try:
        req = resolve_request(sc, grid, run_dir, mode=mode, speed=speed, fleet=fleet,
                              connect=connect, only=only, standby=standby, log=log_config(ctx),
                              force=force, view_port=view_port if view else None,
                              security=security_of(secrets, insecure, zenoh_config, tls))
    except (StartPoseError, PlanningError, ValueError) as exc:
        raise fail(str(exc)) from exc
    with UpProgress(sc.n_ticks, sc.dt_s, console) as progress:
        res = run_fleet(req, echo=lambda m: console.print(m, highlight=False, markup=False),
                        on_poll=progress)
    metrics_file = run_dir / "metrics.json"
    if metrics_file.exists():
        console.print(console_table(json.loads(metrics_file.read_text()),
                                    recorded_notes(run_dir)))
    if run_dir.exists():
        console.print(f"run directory: {run_dir}", highlight=False)
    raise typer.Exit(res.rc)


@app.command()
def experiment(
    ctx: typer.Context,
    file: Annotated[str, typer.Argument(help="Experiment TOML, or a bundled one's name "
                                        "(see configs/experiments/).")],
    out: Annotated[Path | None, typer.Option(
        help="Output directory (default runs/<utc>-<experiment>).")] = None,
    workers: Annotated[int, typer.Option(
        min=1, metavar="N", help="Runs at once, each in a worker process of its own (a fleet "
        "with its own router and name; a map sweep's simulation); the tables are the same "
        "for any N.")] = 1,
) -> None:
    """Run a fault-injection sweep: every condition x seed on a fresh fleet; writes
    results.csv, results.md and results.png."""
    from dfcoa_net.loader import bundled_experiments, load_experiment
    from dfcoa_net.ops.experiment import run_experiment, summary_tables
    from dfcoa_net.ops.faults import FaultSpecError
    from dfcoa_net.ops.workers import SweepInterrupted, SweepOptions
    from dfcoa_net.rundir.files import default_run_dir

    setup_logging(log_config(ctx), "supervisor", 0)
    path = Path(file)
    if not path.exists() and file in bundled_experiments():
        path = bundled_experiments()[file]
    elif not path.exists():
        raise fail(f"{file}: no such experiment file, and not a bundled experiment (bundled: "
                   f"{', '.join(bundled_experiments())})")
    try:
        exp = load_experiment(path)
    except ConfigError as exc:
        raise fail(str(exc)) from exc
    out_dir = out or default_run_dir(exp.name)
    opts = SweepOptions(workers=workers)
    interrupted = False
    if exp.maps is not None:  # a sweep over maps: simulations, in this process or workers
        from dfcoa_net.ops.mapsweep import run_map_sweep, sweep_tables

        try:
            rows = run_map_sweep(exp, path.parent, out_dir, progress=lambda k, n, r: console.print(
                f"[{k}/{n}] {r['map']}, {r['agents']} agents: "
                + ("ok" if r["success"] else f"FAIL ({r['reason']})"), highlight=False,
                markup=False, soft_wrap=True), opts=opts)
        except (ConfigError, MapError, ValueError) as exc:
            raise fail(str(exc)) from exc
        except SweepInterrupted as exc:
            rows, interrupted = exc.rows, True
        _sweep_end(sweep_tables(rows, terminal=True) if rows else [], interrupted, out_dir,
                   "results.md, results.csv", failed=not all(r["success"] for r in rows))
    try:
        rows = run_experiment(exp, path.parent, out_dir, console=console, log=log_config(ctx),
                              opts=opts)
    except (ConfigError, FaultSpecError, MapError, ValueError) as exc:
        raise fail(str(exc)) from exc
    except SweepInterrupted as exc:
        rows, interrupted = exc.rows, True
    _sweep_end(summary_tables(exp, rows) if rows else [], interrupted, out_dir,
               "results.md, results.csv, results.png", failed=any(r["rc"] != 0 for r in rows))


def _sweep_end(tables: list, interrupted: bool, out_dir: Path, files: str,
               failed: bool) -> NoReturn:
    """A sweep's tables, where its files are, and its exit code (130: Ctrl-C)."""
    if tables:
        console.print(*(t.rich() for t in tables))
    console.print("interrupted: no run finished" if interrupted and not tables else (
        "interrupted: the finished runs in " if interrupted else "results: ")
        + f"{out_dir} ({files})", highlight=False)
    raise typer.Exit(130 if interrupted else 1 if failed else 0)


@app.command()
def status(ctx: typer.Context,
           run_dir: Annotated[Path | None, typer.Argument(
               help="A running up's run directory: its fleet.json gives the endpoint, the "
               "fleet and its secrets.", show_default=False)] = None,
           connect: Annotated[list[str] | None, typer.Option(
               help="The fleet's router endpoint, e.g. tcp/127.0.0.1:7447 (repeatable; "
               "instead of RUN_DIR).")] = None,
           fleet: FleetOpt = "default",
           listen_s: Annotated[float, typer.Option(min=0.1, help="Seconds to listen.")] = 1.0,
           watch: Annotated[float | None, typer.Option(
               min=0.5, help="Ask again every this many seconds, until Ctrl-C.")] = None,
           secrets: SecretsOpt = None, insecure: InsecureOpt = False,
           zenoh_config: ZenohConfigOpt = None) -> None:
    """The live processes of a fleet (from their liveliness tokens) with their last tick."""
    import time

    from rich.table import Table

    from dfcoa_net.ops.status import fleet_status, read_fleet_file

    setup_logging(log_config(ctx), "supervisor", "status")
    try:
        if run_dir is not None:
            info = read_fleet_file(run_dir)
            connect, fleet = connect or [info["endpoint"]], info["fleet"]
            if secrets is None and not insecure:
                secrets = None if info["secrets"] is None else Path(info["secrets"])
                insecure = secrets is None
        if not connect:
            raise fail("status: give a run directory of up, or --connect ENDPOINT")
        if secrets is None and not insecure:
            raise fail("status: give the fleet's --secrets DIR (its supervisor's identity "
                       "reads the tokens), or --insecure")
        net = NetworkConfig(connect=connect, fleet=fleet, secrets=secrets,
                            identity=None if insecure else "supervisor",
                            zenoh_config=zenoh_config)
        while True:
            rows = fleet_status(net, listen_s)
            t = Table(title=f"fleet '{fleet}' via {', '.join(connect)}: {len(rows)} live "
                      f"processes" + (f" ({time.strftime('%H:%M:%S')})" if watch else ""))
            for col in ("role", "id", "last tick"):
                t.add_column(col)
            for r in rows:
                t.add_row(r["role"], r["id"],
                          "-" if r["last_tick"] is None else str(r["last_tick"]))
            console.print(t)
            if watch is None:
                break
            time.sleep(watch)
    except ValidationError as exc:
        raise fail(format_validation_error("command line", exc)) from exc
    except (ValueError, RuntimeError) as exc:  # unreadable secrets; a refused session
        raise fail(f"status: {str(exc).split(' at /')[0]}") from exc
