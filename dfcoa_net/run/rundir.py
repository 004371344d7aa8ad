"""Run directories: ``runs/<utc-time>-<scenario>/`` with metrics, report, scenario and plots.

Layout (DESIGN.md section 9): ``metrics.json`` (every figure; wall-clock timings go to
``timing.json`` so that the same seed gives a byte-identical ``metrics.json``), ``report.md``,
``scenario.toml`` (the resolved scenario), ``arrays.npz`` (the recording of an in-process run),
``plots/*.png``. Files are written atomically (temp file, then rename), so an interrupted run
never leaves a half-written file.
"""

from __future__ import annotations

import json
import time
from datetime import UTC, datetime
from pathlib import Path

import tomli_w

from dfcoa_net.config import Scenario, load_scenario
from dfcoa_net.maps import OccupancyGrid, grid_from_config
from dfcoa_net.run.analysis import run_metrics
from dfcoa_net.run.recording import Recording
from dfcoa_net.run.report import render_markdown


def default_run_dir(scenario_name: str, root: str | Path = "runs") -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path(root) / f"{stamp}-{scenario_name}"


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _drop_none(x):
    if isinstance(x, dict):
        return {k: _drop_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, list | tuple):
        return [_drop_none(v) for v in x]
    return x


def scenario_toml(scenario: Scenario) -> str:
    return tomli_w.dumps(_drop_none(scenario.model_dump(mode="json")))


def write_outputs(rec: Recording, grid: OccupancyGrid, scenario: Scenario, run_dir: Path,
                  plots: bool = True, invalid_messages: int = 0) -> dict:
    """metrics.json, report.md and plots/ from a recording; returns the metrics."""
    metrics, series = run_metrics(rec, grid, scenario, invalid_messages=invalid_messages)
    write_atomic(run_dir / "metrics.json", json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    from dfcoa_net.run.fault_analysis import fault_markdown

    write_atomic(run_dir / "report.md", render_markdown(
        metrics, [fault_markdown(metrics["faults"])] if metrics.get("faults") else None))
    if plots:
        from dfcoa_net.run.plots import write_plots

        write_plots(rec, grid, series, run_dir / "plots")
    return metrics


def simulate_to_dir(scenario: Scenario, grid: OccupancyGrid, run_dir: Path,
                    seed: int | None = None, plots: bool = True, console=None) -> dict:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from dfcoa_net.run.engine import build_fleet, run_simulation

    if seed is not None:
        scenario = scenario.with_overrides(seed=seed)
    # plan and place the fleet first: a bad start or goal fails before any file is written
    fleet = build_fleet(scenario, grid, scenario.formation.n_agents, scenario.seed)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(run_dir / "scenario.toml", scenario_toml(scenario))
    t0 = time.perf_counter()
    with Progress(TextColumn("[bold]simulate[/bold] {task.description}"), BarColumn(),
                  TextColumn("{task.completed:.1f}/{task.total:.0f} s sim"), TimeElapsedColumn(),
                  console=console, transient=False) as bar:
        task = bar.add_task(scenario.name, total=scenario.duration_s)
        rec = run_simulation(scenario, grid, fleet=fleet,
                             progress=lambda t, total: bar.update(task, completed=t))
        end_s = rec.ticks * scenario.dt_s  # goal + settle_s, or the duration cap
        bar.update(task, total=end_s, completed=end_s)
    wall_s = time.perf_counter() - t0
    if rec.ticks == 0:
        raise KeyboardInterrupt  # stopped before the first tick: nothing to report
    rec.save(run_dir / "arrays.npz")
    metrics = write_outputs(rec, grid, scenario, run_dir, plots=plots)
    timing = {"wall_s": wall_s, "sim_s": rec.ticks * scenario.dt_s, "ticks": rec.ticks,
              "plan_s": rec.plan_stats.get("seconds"),
              "realtime_factor": rec.ticks * scenario.dt_s / wall_s if wall_s > 0 else None}
    write_atomic(run_dir / "timing.json", json.dumps(timing, indent=2) + "\n")
    return metrics


def rebuild_report(run_dir: Path) -> dict:
    """Recompute metrics, report and plots from the run's own files: ``scenario.toml`` and the
    MCAP recording of a networked run (``run.mcap``, used alone), else ``arrays.npz``."""
    from dfcoa_net.run.recorder import recording_from_mcap

    run_dir = Path(run_dir)
    scenario_path = run_dir / "scenario.toml"
    if not scenario_path.exists():
        raise FileNotFoundError("missing scenario.toml")
    scenario, base = load_scenario(scenario_path)
    grid = grid_from_config(scenario.map, base)
    if (run_dir / "run.mcap").exists():
        rec, bad = recording_from_mcap(run_dir / "run.mcap", scenario, grid)
        if rec.ticks == 0:
            raise FileNotFoundError("run.mcap holds no complete tick")
        return write_outputs(rec, grid, scenario, run_dir, invalid_messages=bad)
    if not (run_dir / "arrays.npz").exists():
        raise FileNotFoundError("missing run.mcap and arrays.npz")
    return write_outputs(Recording.load(run_dir / "arrays.npz"), grid, scenario, run_dir)
