"""``dfcoa-net experiment FILE``: a fault-injection sweep across fresh fleets (docs/design.md
section 8).

Every condition of the ``ExperimentConfig`` runs once per seed as a whole ``up`` run (its own
router on a free port, its own fleet name, processes and run directory
``OUT/<condition>/seed<k>/``): one after the other in this process, or with
``SweepOptions.workers`` > 1 that many at once, each in a worker process of its own
(``ops.workers``; a run starts once the one started before it has started its world). The key
figures of each run (its metrics.json and fault table) go into one row of ``results.csv``;
``results.md`` holds the per-condition summary (worst case over the seeds where a bar is a worst
case: collisions, stability, detection, rejoin) and ``results.png`` plots it. A run that fails
is a row with its exit code, not the end of the sweep; the tables are rewritten after every
run, in the sweep's order whichever finished first, so an interrupted sweep keeps what it
finished. ``summary_tables`` is the same summary for a terminal (two narrower tables, in the
style of every command's).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import sys
import time
from functools import partial
from pathlib import Path

from dfcoa_net.config import ExperimentConfig, LogConfig
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config
from dfcoa_net.ops.faults import parse_fault, with_faults
from dfcoa_net.ops.workers import (
    Done,
    Lost,
    SweepInterrupted,
    SweepOptions,
    WorkerPool,
    in_order,
    sweep,
)
from dfcoa_net.rundir.files import write_atomic
from dfcoa_net.rundir.report import fmt_value
from dfcoa_net.tables import TextTable, align_figures

COLUMNS = ("condition", "seed", "rc", "goal_reached", "collisions", "fce_rms_m", "fse_rms_m",
           "stability_pct", "min_inter_vehicle_m", "latency_p99_ms", "deadline_misses",
           "detected_s", "rejoin_s", "restart_error_m", "no_leader_s", "takeover_s", "run_dir")
# how a condition's runs are summed up: worst over seeds, or the mean
_WORST_MAX = ("collisions", "detected_s", "rejoin_s", "restart_error_m", "no_leader_s",
              "takeover_s", "fce_rms_m", "fse_rms_m", "latency_p99_ms", "deadline_misses")
_WORST_MIN = ("stability_pct", "min_inter_vehicle_m")
# what two runs of one seed may differ in: the wall-clock figures (a lockstep answer's deadline
# is wall time too) and where the run went; everything else of a lockstep run without process
# or link faults follows from the seed (docs/design.md section 9), whatever --workers
NOT_FROM_SEED = ("latency_p99_ms", "deadline_misses", "detected_s", "takeover_s", "run_dir")
SUMMARY = ("runs", "failed", "goal_all", *COLUMNS[4:-1])  # the summary's columns after condition
# the terminal's tables of the summary, narrow enough for 80 columns: (title, ((column,
# header), ...))
_TERMINAL = (
    ("outcome", (("runs", "runs"), ("failed", "failed"), ("goal_all", "goal in all"),
                 ("collisions", "collisions"), ("stability_pct", "stability %"),
                 ("min_inter_vehicle_m", "min distance m"))),
    ("errors and network", (("fce_rms_m", "FCE RMS m"), ("fse_rms_m", "FSE RMS m"),
                            ("latency_p99_ms", "latency p99 ms"),
                            ("deadline_misses", "deadline misses"))),
    ("faults", (("detected_s", "detected s"), ("rejoin_s", "rejoin s"),
                ("restart_error_m", "restart error m"), ("no_leader_s", "no leader s"),
                ("takeover_s", "takeover s"))),
)


def _worst(values, key: str):
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return None
    return max(vals) if key in _WORST_MAX else min(vals)


def row_of(condition: str, seed: int, rc: int, run_dir: Path) -> dict:
    """One results row from a finished run directory (missing figures stay empty)."""
    row: dict = {k: None for k in COLUMNS}
    row.update(condition=condition, seed=seed, rc=rc, run_dir=str(run_dir))
    try:
        m = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return row
    for k in ("goal_reached", "collisions", "fce_rms_m", "fse_rms_m", "stability_pct",
              "min_inter_vehicle_m", "deadline_misses"):
        row[k] = m.get(k)
    row["latency_p99_ms"] = (m.get("latency_ms") or {}).get("p99")
    for f in m.get("faults") or ():
        for k in ("detected_s", "rejoin_s", "restart_error_m", "takeover_s"):
            if f.get(k) is not None:
                row[k] = _worst([row[k], f[k]], k)
        nl = [x for x in f.get("no_leader_s") or () if x is not None]
        if nl and f["kind"] != "kill":
            row["no_leader_s"] = _worst([row["no_leader_s"], max(nl)], "no_leader_s")
    return row


def summarise(rows: list[dict]) -> list[dict]:
    """Per condition (in first-seen order): runs, goal in all, and the worst case of each."""
    out = []
    for cond in dict.fromkeys(r["condition"] for r in rows):
        rs = [r for r in rows if r["condition"] == cond]
        s = {"condition": cond, "runs": len(rs), "failed": sum(r["rc"] != 0 for r in rs),
             "goal_all": all(bool(r["goal_reached"]) for r in rs)}
        for k in COLUMNS[4:-1]:
            s[k] = _worst([r[k] for r in rs], k)
        out.append(s)
    return out


def _setting(exp: ExperimentConfig) -> str:
    return (f"scenario {exp.scenario}, {exp.agents} agents, {exp.mode} x{exp.speed:g}, seeds "
            f"{', '.join(map(str, exp.seeds))}. Worst case over the seeds (max of errors, "
            "delays and collisions; min of stability and distance).")


def summary_table(rows: list[dict]) -> TextTable:
    """The per-condition summary (``summarise``) as results.md holds it: every column."""
    return TextTable(("condition", *SUMMARY), [
        (s["condition"], *(fmt_value(s[k]) for k in SUMMARY)) for s in summarise(rows)],
        align=align_figures(1 + len(SUMMARY)))


def summary_tables(exp: ExperimentConfig, rows: list[dict]) -> list[TextTable]:
    """The summary for a terminal: outcome, errors and network, faults; each with the
    condition and readable headers, the figures of results.md. A column no condition has a
    figure in is left out (no fault: no detection time), and so is a table left with none."""
    summary = summarise(rows)
    out = []
    for title, cols in _TERMINAL:
        cols = [(k, h) for k, h in cols if any(s[k] is not None for s in summary)]
        if cols:
            out.append(TextTable(("condition", *(h for _, h in cols)), [
                (s["condition"], *(fmt_value(s[k]) for k, _ in cols)) for s in summary],
                title=f"experiment {exp.name}: {title}", align=align_figures(1 + len(cols))))
    out[-1] = dataclasses.replace(out[-1], caption=_setting(exp))  # "outcome" is never empty
    return out


def write_tables(exp: ExperimentConfig, rows: list[dict], out: Path) -> None:
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / "results.csv", buf.getvalue())
    lines = [f"# Experiment {exp.name}", "", exp.description.strip(), "", _setting(exp), "",
             summary_table(rows).markdown()]
    write_atomic(out / "results.md", "\n".join(lines) + "\n")


def plot(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarise(rows)
    names = [s["condition"] for s in summary]
    panels = (("fce_rms_m", "FCE RMS (m)"), ("stability_pct", "stability (%)"),
              ("min_inter_vehicle_m", "min distance (m)"), ("collisions", "collisions"))
    fig, axes = plt.subplots(len(panels), 1, figsize=(max(6, 0.9 * len(names)), 9), sharex=True)
    for ax, (key, label) in zip(axes, panels, strict=True):
        vals = [s[key] if s[key] is not None else math.nan for s in summary]
        ax.bar(range(len(names)), vals, color="tab:blue")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(range(len(names)), names, rotation=30, ha="right")
    fig.suptitle("worst case over seeds, per condition")
    fig.tight_layout()
    fig.savefig(out / "results.png", dpi=100)
    plt.close(fig)


def run_experiment(exp: ExperimentConfig, base_dir: Path, out: Path, console=None,
                   log: LogConfig | None = None,
                   opts: SweepOptions | None = None) -> list[dict]:
    """Run the sweep; returns the rows (also written to ``out``), in the sweep's order
    whatever ``opts.workers``. Ctrl-C stops every running fleet and raises
    ``SweepInterrupted`` with the rows of the runs that finished (the tables hold them)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from dfcoa_net.ops.request import resolve_request

    opts = opts or SweepOptions()
    # a bundled name, or a file beside the experiment's
    scen_path = resolve_scenario(base_dir / exp.scenario if exp.scenario.endswith(".toml")
                                 else exp.scenario)
    base, scen_dir = load_scenario(scen_path)
    grid = grid_from_config(base.map, scen_dir)  # a bad map fails now, not in the first run
    overrides = {"formation.n_agents": exp.agents}
    if exp.duration_s is not None:
        overrides["duration_s"] = exp.duration_s
    base = base.with_overrides(**overrides)
    plans = list(enumerate((c, seed) for c in exp.conditions for seed in exp.seeds))
    for c in exp.conditions:  # a bad fault anywhere fails now, not an hour in
        for f in c.faults:
            parse_fault(f)
    make_out_dir(out)
    done: dict[int, dict] = {}
    running: dict[int, tuple[str, float]] = {}  # what runs now: its name, when it started
    pool = WorkerPool(partial(fleet_job, own_output=True), opts.workers) if (
        opts.workers > 1) else None

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/"
                  "{task.total}"), TimeElapsedColumn(), console=console) as progress:
        task = progress.add_task(exp.name, total=len(plans))

        def show() -> None:
            names = " | ".join(n for n, _ in running.values())
            progress.update(task, description=f"{exp.name}: {names}" if names else exp.name)

        def start(plan):
            k, (cond, seed) = plan
            sc = with_faults(base.with_overrides(seed=seed), [parse_fault(f) for f in cond.faults])
            run_dir = out / _slug(cond.name) / f"seed{seed}"
            # the fleet's name is the run's place in the sweep: no two runs share one
            req = resolve_request(sc, grid, run_dir, mode=exp.mode, speed=exp.speed,
                                  fleet=f"{_slug(exp.name)[:40]}-{k}", standby=cond.standby,
                                  log=log)
            running[k] = (f"{cond.name}, seed {seed}", time.monotonic())
            show()
            if pool is None:
                return Done(fleet_job(req))
            return pool.submit(req, settled=lambda: _world_started(run_dir))

        def finished(plan, rc) -> None:
            k, (cond, seed) = plan
            rc = rc.exitcode if isinstance(rc, Lost) else rc  # its worker died
            done[k] = row_of(cond.name, seed, rc, out / _slug(cond.name) / f"seed{seed}")
            write_tables(exp, in_order(done), out)
            name, t0 = running.pop(k)
            progress.console.print(f"{name}: {'ok' if rc == 0 else f'exit {rc}'} "
                                   f"({time.monotonic() - t0:.0f} s)", highlight=False,
                                   markup=False)
            progress.advance(task)
            show()

        try:
            rows = sweep(plans, start, finished, opts, done, pool)
        except SweepInterrupted as exc:
            if exc.rows:
                plot(exc.rows, out)
            raise
    plot(rows, out)
    return rows


def fleet_job(req, own_output: bool = False) -> int | Lost:
    """One run of a sweep: ``run_fleet`` with its output in ``RUN_DIR/supervisor.log``; an
    interrupted run (Ctrl-C: exit 130) is ``Lost()``. ``own_output``: in a worker, this
    process's standard output and error and its log lines go there too."""
    from dfcoa_net.ops.supervisor import run_fleet

    log = req.run_dir / "supervisor.log"
    with open(log, "w") as fh, (_output_to(fh, req.log) if own_output
                                else contextlib.nullcontext()):
        rc = run_fleet(req, echo=lambda m: print(m, file=fh, flush=True)).rc
    return Lost() if rc == 130 else rc


@contextlib.contextmanager
def _output_to(fh, log: LogConfig):
    from dfcoa_net.logs import setup_logging

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    os.dup2(fh.fileno(), 1)
    os.dup2(fh.fileno(), 2)
    setup_logging(log, "supervisor", 0)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, old in zip((1, 2), saved, strict=True):
            os.dup2(old, fd)
            os.close(old)


def _world_started(run_dir: Path) -> bool:
    """The run's supervisor has started its world (``fleet.json``): its router listens, so
    the next run's router cannot pick the same free port, and its start-up is over."""
    try:
        return "world" in json.loads((run_dir / "fleet.json").read_text())["processes"]
    except (OSError, ValueError, KeyError, TypeError):
        return False


def make_out_dir(out: Path) -> None:
    """The sweep's output directory; ``ValueError`` (one line) when it cannot be made."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{out}: cannot make the output directory "
                         f"({exc.strerror or exc})") from exc


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text).strip("-")[:64]
