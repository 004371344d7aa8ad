"""``dfcoa-net experiment FILE``: a fault-injection sweep across fresh fleets (docs/design.md
section 8).

Every condition of the ``ExperimentConfig`` runs once per seed as a whole ``up`` run (its own
router, processes and run directory ``OUT/<condition>/seed<k>/``), one after the other. The key
figures of each run (its metrics.json and fault table) go into one row of ``results.csv``;
``results.md`` holds the per-condition summary (worst case over the seeds where a bar is a worst
case: collisions, stability, detection, rejoin) and ``results.png`` plots it. A run that fails
is a row with its exit code, not the end of the sweep; the tables are rewritten after every
run, so an interrupted sweep keeps what it finished.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from dfcoa_net.config import ExperimentConfig, LogConfig
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config
from dfcoa_net.ops.faults import parse_fault, with_faults
from dfcoa_net.rundir.files import write_atomic
from dfcoa_net.rundir.report import fmt_value

COLUMNS = ("condition", "seed", "rc", "goal_reached", "collisions", "fce_rms_m", "fse_rms_m",
           "stability_pct", "min_inter_vehicle_m", "latency_p99_ms", "deadline_misses",
           "detected_s", "rejoin_s", "restart_error_m", "no_leader_s", "takeover_s", "run_dir")
# how a condition's runs are summed up: worst over seeds, or the mean
_WORST_MAX = ("collisions", "detected_s", "rejoin_s", "restart_error_m", "no_leader_s",
              "takeover_s", "fce_rms_m", "fse_rms_m", "latency_p99_ms", "deadline_misses")
_WORST_MIN = ("stability_pct", "min_inter_vehicle_m")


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


def write_tables(exp: ExperimentConfig, rows: list[dict], out: Path) -> None:
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / "results.csv", buf.getvalue())
    summary = summarise(rows)
    keys = [k for k in ("runs", "failed", "goal_all", *COLUMNS[4:-1])]
    lines = [f"# Experiment {exp.name}", "", exp.description.strip(), "",
             f"scenario {exp.scenario}, {exp.agents} agents, {exp.mode} x{exp.speed:g}, seeds "
             f"{', '.join(map(str, exp.seeds))}. Worst case over the seeds (max of errors, "
             "delays and collisions; min of stability and distance).", "",
             "| condition | " + " | ".join(keys) + " |",
             "|---|" + "---:|" * len(keys)]
    for s in summary:
        lines.append(f"| {s['condition']} | " + " | ".join(fmt_value(s[k]) for k in keys) + " |")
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
                   log: LogConfig | None = None) -> list[dict]:
    """Run the sweep; returns the rows (also written to ``out``)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from dfcoa_net.ops.request import resolve_request
    from dfcoa_net.ops.supervisor import run_fleet

    # a bundled name, or a file beside the experiment's
    scen_path = resolve_scenario(base_dir / exp.scenario if exp.scenario.endswith(".toml")
                                 else exp.scenario)
    base, scen_dir = load_scenario(scen_path)
    grid = grid_from_config(base.map, scen_dir)  # a bad map fails now, not in the first run
    overrides = {"formation.n_agents": exp.agents}
    if exp.duration_s is not None:
        overrides["duration_s"] = exp.duration_s
    base = base.with_overrides(**overrides)
    plans = [(c, seed) for c in exp.conditions for seed in exp.seeds]
    for c in exp.conditions:  # a bad fault anywhere fails now, not an hour in
        for f in c.faults:
            parse_fault(f)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/"
                  "{task.total}"), TimeElapsedColumn(), console=console) as progress:
        task = progress.add_task(exp.name, total=len(plans))
        for cond, seed in plans:
            progress.update(task, description=f"{exp.name}: {cond.name}, seed {seed}")
            sc = with_faults(base.with_overrides(seed=seed), [parse_fault(f) for f in cond.faults])
            run_dir = out / _slug(cond.name) / f"seed{seed}"
            req = resolve_request(sc, grid, run_dir, mode=exp.mode, speed=exp.speed,
                                  fleet=f"{_slug(exp.name)[:40]}-{len(rows)}",
                                  standby=cond.standby, log=log)
            with open(run_dir / "supervisor.log", "w") as fh:
                res = run_fleet(req, echo=lambda m, fh=fh: print(m, file=fh, flush=True))
            rows.append(row_of(cond.name, seed, res.rc, run_dir))
            write_tables(exp, rows, out)
            progress.advance(task)
    plot(rows, out)
    return rows


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text).strip("-")[:64]
