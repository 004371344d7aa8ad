"""What a run leaves behind, computed from its recording: metrics.json, report.md, plots/.

``write_outputs`` is the one place that turns a ``Recording`` into the run directory's figures
(docs/design.md section 9); ``simulate_to_dir`` runs the in-process engine into a run directory;
``rebuild_report`` recomputes everything from a run directory's own files alone.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from dfcoa_net.config import Scenario
from dfcoa_net.loader import load_scenario
from dfcoa_net.maps import OccupancyGrid, grid_from_config
from dfcoa_net.metrics.faults import fault_markdown
from dfcoa_net.metrics.run import run_metrics
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.files import (
    load_recording,
    save_recording,
    scenario_toml,
    unpack_mission,
    write_atomic,
)
from dfcoa_net.rundir.report import RunNotes, render_markdown, run_notes

INSECURE_NOTE = ("## Security\n\nThis fleet ran with `--insecure`: no credentials and no "
                 "access control; any process that reached its router could read and write "
                 "every topic (docs/design.md section 13).\n")


@dataclass(frozen=True)
class RunOutputs:
    """What a run directory was written from: its figures, the footnotes' figures (for the
    console table) and the recording itself (for a GIF)."""

    metrics: dict
    notes: RunNotes
    rec: Recording


def write_outputs(rec: Recording, grid: OccupancyGrid, scenario: Scenario, run_dir: Path,
                  plots: bool = True, invalid_messages: int = 0,
                  insecure: bool = False) -> RunOutputs:
    """metrics.json, report.md and plots/ from a recording. ``insecure``: the report says
    that the fleet ran without credentials."""
    metrics, series = run_metrics(rec, grid, scenario, invalid_messages=invalid_messages)
    write_atomic(run_dir / "metrics.json", json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    extra = [fault_markdown(metrics["faults"])] if metrics.get("faults") else []
    notes = run_notes(scenario, series)
    write_atomic(run_dir / "report.md", render_markdown(
        metrics, extra + [INSECURE_NOTE] if insecure else extra or None, notes))
    if plots:
        from dfcoa_net.rundir.plots import write_plots  # matplotlib: only when drawing

        write_plots(rec, grid, series, run_dir / "plots", scenario)
    return RunOutputs(metrics, notes, rec)


def recorded_notes(run_dir: Path) -> RunNotes:
    """The footnotes' figures of a run directory another process wrote (``up``'s recorder),
    for the console table, from its ``scenario.toml`` and ``arrays.npz``; what is missing is
    left unknown."""
    from dfcoa_net.metrics.core import metric_series
    from dfcoa_net.metrics.run import run_arrays

    run_dir = Path(run_dir)
    if not (run_dir / "scenario.toml").exists():
        return RunNotes()
    scenario, base = load_scenario(run_dir / "scenario.toml")
    if not (run_dir / "arrays.npz").exists():
        return RunNotes(body_radius_m=scenario.robot.body_radius_m)
    rec = load_recording(run_dir / "arrays.npz")
    grid = grid_from_config(scenario.map, base)
    return run_notes(scenario, metric_series(run_arrays(rec), scenario.metrics, grid))


def simulate_to_dir(scenario: Scenario, grid: OccupancyGrid, run_dir: Path,
                    plots: bool = True, console=None, quiet: bool = False) -> RunOutputs:
    """``simulate``: the in-process engine on ``scenario`` (its fleet size and seed), into
    ``run_dir``. Nothing is written before the fleet is placed.
    ``quiet``: no progress bar (a sweep prints its own line per run)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from dfcoa_net.engine import build_fleet, run_simulation

    # plan and place the fleet first: a bad start or goal fails before any file is written
    fleet = build_fleet(scenario, grid)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(run_dir / "scenario.toml", scenario_toml(scenario))
    t0 = time.perf_counter()
    with Progress(TextColumn("[bold]simulate[/bold] {task.description}"), BarColumn(),
                  TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"), TimeElapsedColumn(),
                  console=console, transient=False, disable=quiet) as bar:
        task = bar.add_task(scenario.name, total=scenario.duration_s)
        rec = run_simulation(scenario, grid, fleet=fleet,
                             progress=lambda t, total: bar.update(task, completed=t))
        end_s = rec.ticks * scenario.dt_s  # goal + settle_s, or the duration cap
        bar.update(task, total=end_s, completed=end_s)
    wall_s = time.perf_counter() - t0
    if rec.ticks == 0:
        raise KeyboardInterrupt  # stopped before the first tick: nothing to report
    save_recording(rec, run_dir / "arrays.npz")
    out = write_outputs(rec, grid, scenario, run_dir, plots=plots)
    timing = {"wall_s": wall_s, "sim_s": rec.ticks * scenario.dt_s, "ticks": rec.ticks,
              "plan_s": rec.plan_stats.get("seconds"),
              "realtime_factor": rec.ticks * scenario.dt_s / wall_s if wall_s > 0 else None}
    write_atomic(run_dir / "timing.json", json.dumps(timing, indent=2) + "\n")
    return out


def rebuild_report(run_dir: Path) -> RunOutputs:
    """Recompute metrics, report and plots from the run's own files: ``scenario.toml`` and the
    MCAP recording of a networked run (``run.mcap``, used alone), else ``arrays.npz``. A
    directory holding only ``run.mcap`` gets its scenario.toml and map back from the
    recording's attachments first."""
    from dfcoa_net.rundir.collector import mcap_segments, recording_from_mcap
    from dfcoa_net.rundir.mcap_log import read_attachments, read_metadata

    run_dir = Path(run_dir)
    scenario_path = run_dir / "scenario.toml"
    if not run_dir.is_dir():
        raise FileNotFoundError("no such run directory")
    if not scenario_path.exists() and mcap_segments(run_dir):
        files = read_attachments(mcap_segments(run_dir)[0])
        if "scenario.toml" in files:
            unpack_mission(files, run_dir)
    if not scenario_path.exists():
        raise FileNotFoundError("no scenario.toml in it: not a run directory of dfcoa-net")
    scenario, base = load_scenario(scenario_path)
    grid = grid_from_config(scenario.map, base)
    if mcap_segments(run_dir):
        rec, bad = recording_from_mcap(mcap_segments(run_dir), scenario, grid)
        if rec.ticks == 0:
            raise FileNotFoundError("run.mcap holds no complete tick")
        run = read_metadata(mcap_segments(run_dir)[0]).get("dfcoa.run", {})
        return write_outputs(rec, grid, scenario, run_dir, invalid_messages=bad,
                             insecure=run.get("secured") == "False")
    if not (run_dir / "arrays.npz").exists():
        raise FileNotFoundError("missing run.mcap and arrays.npz")
    return write_outputs(load_recording(run_dir / "arrays.npz"), grid, scenario, run_dir)
