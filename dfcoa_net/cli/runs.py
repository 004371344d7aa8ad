"""Commands that work in this process: scenarios, validate, simulate, report, plan."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from dfcoa_net.cli.app import (
    AgentsOpt,
    Law,
    SeedOpt,
    Shape,
    VfhProfile,
    app,
    console,
    err_console,
    fail,
    fleet_overrides,
    load,
)
from dfcoa_net.config import ConfigError
from dfcoa_net.maps import MapError


@app.command()
def scenarios() -> None:
    """List the bundled scenarios."""
    from dfcoa_net.loader import bundled_scenarios, load_scenario
    from dfcoa_net.tables import rich_table

    rows = []
    for name, path in bundled_scenarios().items():
        sc, _ = load_scenario(path)
        m = sc.map
        where = (f"{m.width_m:g} x {m.height_m:g} m" if m.source == "shapes" else
                 f"{m.source}: {Path(m.path or '').name}")
        rows.append((name, str(sc.formation.n_agents), where,
                     f"({sc.start[0]:g}, {sc.start[1]:g}) -> ({sc.goal[0]:g}, {sc.goal[1]:g})",
                     sc.description))
    console.print(rich_table("bundled scenarios (dfcoa-net simulate NAME, dfcoa-net up NAME)",
                             ("name", "UGVs", "map", "start -> goal", "description"), rows))


@app.command()
def validate(
    file: Annotated[Path, typer.Argument(help="A scenario TOML file.")],
    draw: Annotated[Path | None, typer.Option(
        help="Also draw the map, the inflated planning map, the plan, the start slots and the "
        "narrowest passage to this PNG (also when planning fails).")] = None,
) -> None:
    """Check a scenario file: parse and validate every field, build its map, plan its path,
    place the start slots, and measure the narrowest passage against the formation."""
    from dfcoa_net.checks import check_scenario

    scenario, grid = load(str(file), {})
    check = check_scenario(scenario, grid)
    if draw is not None:
        from dfcoa_net.rundir.plots import plot_check

        plot_check(grid, check, draw)
    for f in check.findings:
        if f.level != "error":
            console.print(f"{file}: {f.level}: {f.what}: {f.message}", highlight=False,
                          soft_wrap=True)
    errors = [f for f in check.findings if f.level == "error"]
    for f in errors:
        err_console.print(f"[red]error:[/red] {file}: {f.what}: {f.message}", highlight=False,
                          soft_wrap=True)
    if errors:
        raise typer.Exit(2)
    plan = check.plan
    console.print(f"{file}: ok ({scenario.name}: map {grid.cols}x{grid.rows} cells at "
                  f"{grid.resolution_m} m, {grid.components[1]} obstacle components, plan "
                  f"{plan.length_m:.1f} m in {len(plan.waypoints)} waypoints, "
                  f"{scenario.formation.n_agents} start slots free)", highlight=False,
                  soft_wrap=True)


@app.command()
def simulate(
    scenario: Annotated[str, typer.Argument(help="Bundled scenario name or TOML file.")] = (
        "scenario1"),
    agents: AgentsOpt = None,
    seed: SeedOpt = None,
    out: Annotated[Path | None,
                   typer.Option(help="Run directory (default runs/<utc>-<scenario>).")] = None,
    shape: Annotated[Shape | None, typer.Option(help="Formation shape override.")] = None,
    vfh_profile: Annotated[VfhProfile | None, typer.Option(help="VFH* parameter profile.")] = None,
    law: Annotated[Law | None, typer.Option(
        help="Formation law: corrected (default), or paper: as the paper prints it, each robot "
        "d behind its slot (docs/design.md section 6).")] = None,
    plots: Annotated[bool, typer.Option(help="Write plots/*.png.")] = True,
    gif: Annotated[Path | None, typer.Option(
        help="Also write an animation of the run to this GIF: the map, the VL's plan and pose, "
        "the formation's slots, each UGV's body, heading and trail.")] = None,
    gif_fps: Annotated[float, typer.Option(
        help="GIF frames per simulated second (at most one per tick).")] = 5.0,
    gif_speed: Annotated[float, typer.Option(
        help="GIF playback speed over simulated time (4: a 90 s run plays in 22.5 s).")] = 4.0,
    gif_width: Annotated[int, typer.Option(help="GIF width in pixels.")] = 600,
) -> None:
    """Run a scenario in one process (the reference engine) and write a run directory."""
    from dfcoa_net.fleet import StartPoseError
    from dfcoa_net.leader.core import PlanningError
    from dfcoa_net.rundir.animate import GifOptions
    from dfcoa_net.rundir.files import default_run_dir
    from dfcoa_net.rundir.outputs import simulate_to_dir
    from dfcoa_net.rundir.report import console_table

    try:  # bad GIF options fail before the run, as any bad input does
        gif_options = GifOptions(fps=gif_fps, speed=gif_speed, width_px=gif_width)
    except ValueError as exc:
        raise fail(f"--gif: {exc}") from exc
    if gif is not None and (gif.is_dir() or not gif.parent.is_dir()):
        raise fail(f"--gif: {gif}: " + ("is a directory" if gif.is_dir() else
                                        f"no such directory {gif.parent}"))
    sc, grid = load(scenario, fleet_overrides(agents, seed, shape, vfh_profile, law))
    if sc.faults:
        err_console.print(f"note: {len(sc.faults)} [[faults]] in {scenario} are not executed: "
                          "simulate runs in one process; faults need the networked run",
                          highlight=False, soft_wrap=True)
    run_dir = out or default_run_dir(sc.name)
    try:
        done = simulate_to_dir(sc, grid, run_dir, plots=plots, console=console)
    except (StartPoseError, PlanningError) as exc:
        raise fail(str(exc)) from exc
    metrics = done.metrics
    info = None if gif is None else _write_gif(done.rec, sc, grid, gif, gif_options)
    console.print(console_table(metrics, done.notes))
    console.print(f"run directory: {run_dir}", highlight=False)
    if info is not None:
        console.print(f"gif: {info.path} ({info.frames} frames, {info.width_px}x"
                      f"{info.height_px} px, {info.bytes / 1e6:.1f} MB, plays "
                      f"{info.duration_s:.1f} s)", highlight=False, soft_wrap=True)
    if metrics.get("interrupted"):
        err_console.print(f"interrupted at t = {metrics['ticks'] * sc.dt_s:.1f} s; the figures "
                          "cover the part that ran")
        raise typer.Exit(130)
    if not metrics["verdict"]["ok"]:  # the mission did not complete as planned: say so
        raise typer.Exit(1)


def _write_gif(rec, sc, grid, path: Path, options):
    """The run's animation into ``path``, with a progress bar; its ``GifInfo``."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from dfcoa_net.rundir.animate import render_gif

    with Progress(TextColumn("[bold]gif[/bold] frames"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=console) as bar:
        task = bar.add_task("gif", total=None)
        return render_gif(rec, grid, path, sc.robot.body_radius_m, options,
                          progress=lambda done, total: bar.update(task, completed=done,
                                                                  total=total))


@app.command()
def report(run_dir: Annotated[Path, typer.Argument(help="A run directory.")]) -> None:
    """Rebuild metrics.json, report.md and plots/ of a run directory from its recording."""
    from dfcoa_net.rundir.outputs import rebuild_report
    from dfcoa_net.rundir.report import console_table

    try:
        done = rebuild_report(run_dir)
    except FileNotFoundError as exc:
        raise fail(f"{run_dir}: {exc}") from exc
    console.print(console_table(done.metrics, done.notes))


def _xy(text: str, what: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise fail(f"--{what}: expected X,Y, got {text!r}") from exc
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
    from dfcoa_net.cli.plan import plan_command

    if method not in ("classic", "improved"):
        raise fail(f"--method: expected classic or improved, got {method!r}")
    try:
        result = plan_command(map_, _xy(start, "start"), _xy(goal, "goal"), method, inflation)
    except (ConfigError, MapError, ValueError) as exc:
        raise fail(str(exc)) from exc
    if as_json:
        console.print_json(json.dumps(result))
    else:
        for k, v in result.items():
            if k != "path":
                console.print(f"{k}: {v}", highlight=False)
        console.print(f"path: {len(result['path'])} waypoints", highlight=False)


@app.command()
def localize(
    log: Annotated[Path, typer.Argument(help="A CARMEN laser log (.log or .log.gz) with "
                                        "corrected poses, e.g. Radish's *-corrected.log.gz.")],
    map_file: Annotated[Path | None, typer.Option(
        "--map", help="A ROS map (YAML) in the log's frame (default: built from the log's "
        "returns at its corrected poses).")] = None,
    seeds: Annotated[int, typer.Option(min=1, max=100, help="Runs, seeds 0..N-1.")] = 5,
    particles: Annotated[int, typer.Option(min=10, max=100_000, help="Particle floor (and "
                                           "initial count).")] = 1000,
    start_offset_m: Annotated[float, typer.Option(
        min=0.0, max=1000.0, help="Start the filter this far off the first corrected pose (a "
        "robot that starts lost: lose and recover).")] = 0.0,
    out: Annotated[Path | None, typer.Option(
        help="Output directory (default runs/<utc>-localize-<log>).")] = None,
) -> None:
    """One agent's MCL on a recorded real laser log: position and heading error against the
    log's corrected poses, lost track, time per update; writes localize.json and .png."""
    import gzip

    from dfcoa_net.config import MclConfig
    from dfcoa_net.localization.carmen import LogError, map_from_log, parse_carmen
    from dfcoa_net.maps import load_ros_map
    from dfcoa_net.ops.localize import localize as run_localize
    from dfcoa_net.ops.localize import write_localize
    from dfcoa_net.rundir.files import default_run_dir

    name = log.name.removesuffix(".gz").removesuffix(".log")
    try:
        opener = gzip.open if log.suffix == ".gz" else open
        with opener(log, "rt", errors="replace") as fh:
            parsed = parse_carmen(fh, str(log))
        grid = load_ros_map(map_file) if map_file is not None else map_from_log(parsed)
    except (LogError, MapError) as exc:
        raise fail(str(exc)) from exc
    except (OSError, EOFError) as exc:
        raise fail(f"{log}: {getattr(exc, 'strerror', None) or exc}") from exc
    console.print(f"{log}: {len(parsed.t_s)} scans of {parsed.n_beams} beams, no return at "
                  f"{parsed.max_range_m:g} m; map {grid.cols}x{grid.rows} cells at "
                  f"{grid.resolution_m} m", highlight=False, soft_wrap=True)
    summary, runs = run_localize(
        parsed, grid, MclConfig(), list(range(seeds)), particles, start_offset_m=start_offset_m,
        progress=lambda r: console.print(
            f"seed {r['seed']}: position RMS {r['position_rms_m']:.3f} m (max "
            f"{r['position_max_m']:.2f}), heading RMS {r['heading_rms_deg']:.2f} deg, lost "
            f"{100 * r['lost_fraction']:.1f} % of scans, on track from scan "
            f"{r['on_track_from_scan']}, update {r['update_ms_p50']:.2f} ms "
            f"p50 / {r['update_ms_p99']:.2f} ms p99", highlight=False, soft_wrap=True))
    out_dir = out or default_run_dir(f"localize-{name}")
    write_localize(out_dir, name, parsed, grid, summary, runs)
    console.print(f"worst position RMS {summary['position_rms_m_worst']:.3f} m; "
                  f"{summary['lost_seeds']} of {seeds} seeds lost track; {out_dir}",
                  highlight=False, soft_wrap=True)
