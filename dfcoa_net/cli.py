"""The ``dfcoa-net`` command line: thin typer commands that delegate to the library.

Exit codes: 0 success, 1 a run failed (goal missed is not a failure; a crash is), 2 bad input
(a wrong file, field or value; the message names the file, the field and the reason).
"""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError
from rich.console import Console

from dfcoa_net.config import (
    ConfigError,
    bundled_scenarios,
    format_validation_error,
    load_scenario,
    resolve_scenario,
)
from dfcoa_net.maps import MapError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="DFCOA multi-UGV formation control and obstacle avoidance over Zenoh.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks; each prints ratios against a "
                        "baseline run side by side in the same process.")
app.add_typer(bench_app, name="bench")
console = Console(stderr=False)
err_console = Console(stderr=True)


class Shape(StrEnum):
    rectangle = "rectangle"
    line = "line"
    column = "column"
    wedge = "wedge"
    diamond = "diamond"
    circle = "circle"
    grid = "grid"


class VfhProfile(StrEnum):
    paper = "paper"
    tuned = "tuned"


def _fail(msg: str, code: int = 2) -> typer.Exit:
    # soft_wrap: a long path in the message must stay on one line for grep and for tests
    err_console.print(f"[red]error:[/red] {msg}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def _load(name_or_path: str, overrides: dict):
    from dfcoa_net.maps import grid_from_config

    try:
        path = resolve_scenario(name_or_path)
        scenario, base = load_scenario(path)
        if overrides:
            scenario = scenario.with_overrides(**overrides)
        grid = grid_from_config(scenario.map, base)
    except (ConfigError, MapError) as exc:
        raise _fail(str(exc)) from exc
    except ValidationError as exc:  # a command-line override that the scenario rejects
        raise _fail(format_validation_error(f"{name_or_path} (with command-line options)",
                                            exc)) from exc
    return scenario, grid


@app.command()
def scenarios() -> None:
    """List the bundled scenarios."""
    from dfcoa_net.config import load_scenario

    for name, path in bundled_scenarios().items():
        sc, _ = load_scenario(path)
        console.print(f"[bold]{name}[/bold]  {sc.description}  ({path})", highlight=False)


@app.command()
def validate(
    file: Annotated[Path, typer.Argument(help="A scenario TOML file.")],
    draw: Annotated[Path | None,
                    typer.Option(help="Also draw the map and plan to this PNG.")] = None,
) -> None:
    """Check a scenario file: parse, validate every field, build its map and plan its path."""
    from dfcoa_net.leader import PlanningError, make_plan

    scenario, grid = _load(str(file), {})
    try:
        plan = make_plan(scenario, grid)
    except PlanningError as exc:
        raise _fail(f"{file}: {exc}") from exc
    console.print(f"{file}: ok ({scenario.name}: map {grid.cols}x{grid.rows} cells at "
                  f"{grid.resolution_m} m, {grid.components[1]} obstacle components, plan "
                  f"{plan.length_m:.1f} m in {len(plan.waypoints)} waypoints)", highlight=False)
    if draw is not None:
        from dfcoa_net.run.plots import plot_scenario

        plot_scenario(grid, plan.waypoints, scenario.start, scenario.goal,
                      f"{scenario.name}: VL plan {plan.length_m:.1f} m", draw)


@app.command()
def simulate(
    scenario: Annotated[str, typer.Argument(help="Bundled scenario name or TOML file.")] = (
        "scenario1"),
    agents: Annotated[int | None, typer.Option(min=1, max=256, help="Number of UGVs.")] = None,
    seed: Annotated[int | None, typer.Option(min=0, help="Seed (default: the file's).")] = None,
    out: Annotated[Path | None,
                   typer.Option(help="Run directory (default runs/<utc>-<scenario>).")] = None,
    shape: Annotated[Shape | None, typer.Option(help="Formation shape override.")] = None,
    vfh_profile: Annotated[VfhProfile | None, typer.Option(help="VFH* parameter profile.")] = None,
    plots: Annotated[bool, typer.Option(help="Write plots/*.png.")] = True,
) -> None:
    """Run a scenario in one process (the reference engine) and write a run directory."""
    from dfcoa_net.run.rundir import default_run_dir, simulate_to_dir

    overrides: dict = {}
    if agents is not None:
        overrides["formation.n_agents"] = agents
    if shape is not None:
        overrides["formation.shape"] = shape.value
    if vfh_profile is not None:
        overrides["vfh.profile"] = vfh_profile.value
    from dfcoa_net.leader import PlanningError
    from dfcoa_net.run.engine import StartPoseError

    sc, grid = _load(scenario, overrides)
    if sc.faults:
        err_console.print(f"note: {len(sc.faults)} [[faults]] in {scenario} are not executed: "
                          "simulate runs in one process; faults need the networked run",
                          highlight=False, soft_wrap=True)
    run_dir = out or default_run_dir(sc.name)
    try:
        metrics = simulate_to_dir(sc, grid, run_dir, seed=seed, plots=plots, console=console)
    except (StartPoseError, PlanningError) as exc:
        raise _fail(str(exc)) from exc
    from dfcoa_net.run.report import console_table

    console.print(console_table(metrics))
    console.print(f"run directory: {run_dir}", highlight=False)
    if metrics.get("interrupted"):
        err_console.print(f"interrupted at t = {metrics['ticks'] * sc.dt_s:.1f} s; the figures "
                          "cover the part that ran")
        raise typer.Exit(130)


@app.command()
def report(run_dir: Annotated[Path, typer.Argument(help="A run directory.")]) -> None:
    """Rebuild metrics.json, report.md and plots/ of a run directory from its recording."""
    from dfcoa_net.run.rundir import rebuild_report

    try:
        metrics = rebuild_report(run_dir)
    except FileNotFoundError as exc:
        raise _fail(f"{run_dir}: {exc}") from exc
    from dfcoa_net.run.report import console_table

    console.print(console_table(metrics))


def _xy(text: str, what: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise _fail(f"--{what}: expected X,Y, got {text!r}") from exc
    return x, y


@app.command()
def plan(
    map_: Annotated[str, typer.Argument(
        metavar="MAP", help="Scenario name/TOML, ROS map YAML or MovingAI .map.")],
    start: Annotated[str, typer.Option(
        help="X,Y: metres for scenarios/ROS maps, cells (col,row) for .map.")],
    goal: Annotated[str, typer.Option(help="X,Y like --start.")],
    method: Annotated[str, typer.Option(help="classic or improved.")] = "improved",
    inflation: Annotated[float | None, typer.Option(
        min=0, help="Obstacle inflation in metres (default: the scenario's leader setting; "
        "0 for ROS maps).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Plan one path with classic or improved A* and print its statistics."""
    from dfcoa_net.run.planning_cli import plan_command

    if method not in ("classic", "improved"):
        raise _fail(f"--method: expected classic or improved, got {method!r}")
    try:
        result = plan_command(map_, _xy(start, "start"), _xy(goal, "goal"), method, inflation)
    except (ConfigError, MapError, ValueError) as exc:
        raise _fail(str(exc)) from exc
    if as_json:
        console.print_json(json.dumps(result))
    else:
        for k, v in result.items():
            if k != "path":
                console.print(f"{k}: {v}", highlight=False)
        console.print(f"path: {len(result['path'])} waypoints", highlight=False)


class Mode(StrEnum):
    lockstep = "lockstep"
    realtime = "realtime"


ConnectOpt = Annotated[list[str], typer.Option(help="This host's router endpoint, e.g. "
                                               "tcp/127.0.0.1:7447 (repeatable).")]
FleetOpt = Annotated[str, typer.Option(help="Fleet name: several runs can share routers.")]
ScenarioOpt = Annotated[str, typer.Option(help="Bundled scenario name or TOML file.")]
AgentsOpt = Annotated[int | None, typer.Option(min=1, max=256, help="Number of UGVs.")]
ModeOpt = Annotated[Mode, typer.Option(help="lockstep (deterministic) or realtime.")]


def _fleet_overrides(agents: int | None, seed: int | None) -> dict:
    """The command-line options every fleet command shares, as scenario overrides."""
    out: dict = {}
    if agents is not None:
        out["formation.n_agents"] = agents
    if seed is not None:
        out["seed"] = seed
    return out


def _role_setup(scenario: str, agents: int | None, connect: list[str], fleet: str,
                seed: int | None = None):
    from dfcoa_net.config import NetworkConfig

    sc, grid = _load(scenario, _fleet_overrides(agents, seed))
    try:
        net = NetworkConfig(connect=connect, fleet=fleet)
    except ValidationError as exc:
        raise _fail(format_validation_error("command line", exc)) from exc
    return sc, grid, net


@app.command()
def world(connect: ConnectOpt, scenario: ScenarioOpt = "scenario1", agents: AgentsOpt = None,
          fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep,
          speed: Annotated[float, typer.Option(min=0.01, help="Realtime speed-up.")] = 1.0,
          seed: Annotated[int | None, typer.Option(min=0)] = None) -> None:
    """The world server: clock, kinematics, collisions, LiDAR and odometry of every UGV."""
    from dfcoa_net.world.process import run_world

    sc, grid, net = _role_setup(scenario, agents, connect, fleet, seed)
    raise typer.Exit(run_world(sc, grid, sc.formation.n_agents, net,
                               lockstep=mode == Mode.lockstep, speed=speed))


@app.command()
def leader(connect: ConnectOpt, scenario: ScenarioOpt = "scenario1", agents: AgentsOpt = None,
           fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep,
           seed: Annotated[int | None, typer.Option(min=0)] = None,
           standby: Annotated[bool, typer.Option(
               help="Hot standby: follow the primary's VL state and take over from it when "
               "its liveliness token goes away.")] = False) -> None:
    """The virtual leader: plans with improved A*, follows with pure pursuit, broadcasts VL."""
    from dfcoa_net.run.leader_proc import run_leader

    sc, grid, net = _role_setup(scenario, agents, connect, fleet, seed)
    raise typer.Exit(run_leader(sc, grid, sc.formation.n_agents, net,
                                lockstep=mode == Mode.lockstep, standby=standby))


@app.command()
def agent(connect: ConnectOpt,
          id: Annotated[int, typer.Option("--id", min=1, help="This UGV's id (1-based).")],
          scenario: ScenarioOpt = "scenario1", agents: AgentsOpt = None,
          fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep,
          seed: Annotated[int | None, typer.Option(min=0)] = None,
          checkpoint: Annotated[Path | None, typer.Option(
              help="Write the estimate here (atomically) every timeouts.checkpoint_every_ticks."
          )] = None,
          resume: Annotated[bool, typer.Option(
              help="Start from --checkpoint instead of the initial pose (after a restart).")
          ] = False) -> None:
    """One UGV: its own MCL, neighbour detection, formation law and VFH* safety layer."""
    from dfcoa_net.agents.process import run_agent

    sc, grid, net = _role_setup(scenario, agents, connect, fleet, seed)
    if id > sc.formation.n_agents:
        raise _fail(f"--id {id}: the fleet has {sc.formation.n_agents} agents")
    if resume and checkpoint is None:
        raise _fail("--resume needs --checkpoint FILE")
    raise typer.Exit(run_agent(id, sc, grid, sc.formation.n_agents, net,
                               lockstep=mode == Mode.lockstep, checkpoint=checkpoint,
                               resume=resume))


@app.command()
def record(connect: ConnectOpt,
           out: Annotated[Path, typer.Option(help="Run directory to write.")],
           scenario: ScenarioOpt = "scenario1", agents: AgentsOpt = None,
           fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep,
           seed: Annotated[int | None, typer.Option(min=0)] = None,
           plots: Annotated[bool, typer.Option(help="Write plots/*.png.")] = True) -> None:
    """The recorder: keeps what the fleet publishes and writes the run directory at the end."""
    from dfcoa_net.run.recorder import run_recorder

    sc, grid, net = _role_setup(scenario, agents, connect, fleet, seed)
    raise typer.Exit(run_recorder(sc, grid, sc.formation.n_agents, net, out,
                                  run_mode=mode.value, plots=plots))


@app.command()
def up(
    agents: AgentsOpt = None,
    scenario: ScenarioOpt = "scenario1",
    mode: ModeOpt = Mode.lockstep,
    speed: Annotated[float, typer.Option(min=0.01, help="Realtime speed-up.")] = 1.0,
    seed: Annotated[int | None, typer.Option(min=0, help="Seed (default: the file's).")] = None,
    out: Annotated[Path | None,
                   typer.Option(help="Run directory (default runs/<utc>-<scenario>).")] = None,
    fleet: FleetOpt = "default",
    connect: Annotated[str | None, typer.Option(
        help="Use this router (e.g. another host's) instead of starting one.")] = None,
    only: Annotated[str | None, typer.Option(
        help="Start only these: world, leader, recorder, agents[:3,4 or 1-4].")] = None,
    fault: Annotated[list[str] | None, typer.Option(
        help="A fault, in simulated seconds (repeatable; added to the scenario file's faults): "
        "kill:agent2@30s, kill:leader@30s, freeze:agent1@20s+5s, restart:agent3@40s+3s, "
        "delay:agent1=200ms~50ms@10s-60s (each direction of its link), "
        "partition:leader@25s+3s (black hole), reset:agent2@30s, "
        "disturb:agent1[=V,W]@0s-18s. +D is a duration, -T an end time.")] = None,
    standby: Annotated[bool, typer.Option(
        help="Also run a hot-standby leader that takes over when the primary dies.")] = False,
) -> None:
    """Start router, world, recorder, leader and N agents as separate OS processes, run the
    mission (with its fault schedule), stop them all cleanly and print the Table 5 report."""
    from dfcoa_net.leader import PlanningError
    from dfcoa_net.run.engine import StartPoseError, fleet_setup
    from dfcoa_net.run.faults import FaultSpecError, parse_fault, with_faults
    from dfcoa_net.run.report import console_table
    from dfcoa_net.run.rundir import default_run_dir, scenario_toml, write_atomic
    from dfcoa_net.run.supervisor import UpOptions, run_up

    sc, grid = _load(scenario, _fleet_overrides(agents, seed))
    try:
        sc = with_faults(sc, [parse_fault(f) for f in fault or ()])
    except FaultSpecError as exc:
        raise _fail(str(exc)) from exc
    except ValidationError as exc:
        raise _fail(format_validation_error("--fault", exc)) from exc
    try:
        fleet_setup(sc, grid, sc.formation.n_agents, sc.seed)  # refuse a bad start now
    except (StartPoseError, PlanningError) as exc:
        raise _fail(str(exc)) from exc
    run_dir = out or default_run_dir(sc.name)
    run_dir.mkdir(parents=True, exist_ok=True)
    scen_file = run_dir / "scenario.toml"
    write_atomic(scen_file, scenario_toml(sc))
    from dfcoa_net.run.supervisor import parse_only

    try:
        parse_only(only, sc.formation.n_agents)
    except ValueError as exc:
        raise _fail(str(exc)) from exc
    rc, _procs = run_up(scen_file, sc.formation.n_agents, run_dir, mode == Mode.lockstep,
                        speed, fleet, echo=lambda m: console.print(m, highlight=False,
                                                                     markup=False),
                        connect=connect, only=only,
                        options=UpOptions(list(sc.faults), sc.supervisor, standby, sc.dt_s,
                                          sc.seed))
    metrics_file = run_dir / "metrics.json"
    if metrics_file.exists():
        console.print(console_table(json.loads(metrics_file.read_text())))
    console.print(f"run directory: {run_dir}", highlight=False)
    raise typer.Exit(rc)


@app.command()
def experiment(
    file: Annotated[str, typer.Argument(help="Experiment TOML, or a bundled one's name "
                                        "(see configs/experiments/).")],
    out: Annotated[Path | None, typer.Option(
        help="Output directory (default runs/<utc>-<experiment>).")] = None,
) -> None:
    """Run a fault-injection sweep: every condition x seed on a fresh fleet; writes
    results.csv, results.md and results.png."""
    from dfcoa_net.config import bundled_experiments, load_experiment
    from dfcoa_net.run.experiment import run_experiment
    from dfcoa_net.run.faults import FaultSpecError
    from dfcoa_net.run.rundir import default_run_dir

    path = Path(file)
    if not path.exists() and file in bundled_experiments():
        path = bundled_experiments()[file]
    try:
        exp = load_experiment(path)
    except ConfigError as exc:
        raise _fail(str(exc)) from exc
    out_dir = out or default_run_dir(exp.name)
    try:
        rows = run_experiment(exp, path.parent, out_dir, console=console)
    except (ConfigError, FaultSpecError, MapError) as exc:
        raise _fail(str(exc)) from exc
    console.print((out_dir / "results.md").read_text(), markup=False, highlight=False)
    console.print(f"results: {out_dir}", highlight=False)
    raise typer.Exit(1 if any(r["rc"] != 0 for r in rows) else 0)


@app.command()
def status(connect: ConnectOpt, fleet: FleetOpt = "default",
           listen_s: Annotated[float, typer.Option(min=0.1, help="Seconds to listen.")] = 1.0,
           ) -> None:
    """The live processes of a fleet (from their liveliness tokens) with their last tick."""
    from rich.table import Table

    from dfcoa_net.config import NetworkConfig
    from dfcoa_net.run.status import fleet_status

    try:
        rows = fleet_status(NetworkConfig(connect=connect, fleet=fleet), listen_s)
    except ValidationError as exc:
        raise _fail(format_validation_error("command line", exc)) from exc
    t = Table(title=f"fleet '{fleet}' via {', '.join(connect)}: {len(rows)} live processes")
    for col in ("role", "id", "last tick"):
        t.add_column(col)
    for r in rows:
        t.add_row(r["role"], r["id"], "-" if r["last_tick"] is None else str(r["last_tick"]))
    console.print(t)


@app.command()
def router(
    listen: Annotated[list[str], typer.Option(help="Endpoint to listen on, e.g. "
                                              "tcp/127.0.0.1:7447 (repeatable).")],
    connect: Annotated[list[str] | None, typer.Option(
        help="Another host's router to link to (repeatable).")] = None,
    lease_s: Annotated[float, typer.Option(min=0.2, help="Zenoh lease in seconds.")] = 1.0,
) -> None:
    """Run this host's Zenoh router (router mode of the Python library) until Ctrl-C."""
    from dfcoa_net.config import NetworkConfig
    from dfcoa_net.net.router import run_router

    try:
        net = NetworkConfig(listen=listen, connect=connect or [], lease_s=lease_s)
        raise typer.Exit(run_router(net))
    except (ValidationError, ValueError) as exc:
        raise _fail(str(exc)) from exc


@bench_app.command("plan")
def bench_plan(
    rows: Annotated[int, typer.Option(min=1, help="Rows per MovingAI .scen file.")] = 50,
    repeats: Annotated[int, typer.Option(min=1, help="Runs per query (fastest kept).")] = 3,
    data_dir: Annotated[str | None, typer.Option(help="MovingAI folder (default: "
                                                 "shared/data/movingai beside the repo).")] = None,
    pyastar: Annotated[bool, typer.Option(help="Also time pyastar2d (bench extra).")] = True,
    alpha: Annotated[float | None, typer.Option(help="Improved A*'s alpha.")] = None,
    beta: Annotated[float | None, typer.Option(help="Improved A*'s beta (o(n) term).")] = None,
    weight_from: Annotated[str | None, typer.Option(help="goal (DESIGN.md's literal r) or "
                                                    "start (Pohl's ramp).")] = None,
) -> None:
    """Improved vs classic A* (and pyastar2d when installed) on scenario and MovingAI maps."""
    from dfcoa_net.run.benches import bench_plan as run

    try:
        text = run(rows, data_dir, repeats, pyastar, alpha=alpha, beta=beta,
                   weight_from=weight_from)
    except (ValidationError, FileNotFoundError) as exc:
        raise _fail(str(exc)) from exc
    typer.echo(text)


@bench_app.command("mcl")
def bench_mcl() -> None:
    """MCL update time at 500 and 5000 particles x 120 beams."""
    from dfcoa_net.run.benches import bench_mcl as run

    typer.echo(run())


@bench_app.command("lidar")
def bench_lidar() -> None:
    """World LiDAR time for 4, 16 and 64 robots x 360 beams."""
    from dfcoa_net.run.benches import bench_lidar as run

    typer.echo(run())


@bench_app.command("tick")
def bench_tick(
    scenario: Annotated[str, typer.Argument(help="Scenario.")] = "scenario1",
    agents: Annotated[int, typer.Option(min=1)] = 4,
    sim_s: Annotated[float, typer.Option(help="Simulated seconds to run.")] = 90.0,
) -> None:
    """One whole in-process tick (world + leader + N agents), and a full run's wall time."""
    from dfcoa_net.run.benches import bench_tick as run

    sc, grid = _load(scenario, {"formation.n_agents": agents})
    typer.echo(run(sc, grid, sim_s))


@bench_app.command("up")
def bench_up(
    scenario: Annotated[str, typer.Argument(help="Scenario.")] = "scenario1",
    agents: Annotated[int, typer.Option(min=1, max=256)] = 4,
    mode: ModeOpt = Mode.lockstep,
    speed: Annotated[float, typer.Option(min=0.01, help="Realtime speed-up.")] = 1.0,
    sim_s: Annotated[float, typer.Option(min=1.0, help="Simulated seconds to run.")] = 90.0,
) -> None:
    """The networked fleet against the in-process run: start-up, speed, latency, memory."""
    from dfcoa_net.bench.up import format_up_bench, run_up_bench
    from dfcoa_net.leader import PlanningError
    from dfcoa_net.run.engine import StartPoseError

    sc, grid = _load(scenario, {"formation.n_agents": agents})
    try:
        result = run_up_bench(sc, grid, sim_s, mode == Mode.lockstep, speed)
    except (StartPoseError, PlanningError, RuntimeError) as exc:
        raise _fail(str(exc)) from exc
    typer.echo(format_up_bench(result))


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)


if __name__ == "__main__":
    main()
