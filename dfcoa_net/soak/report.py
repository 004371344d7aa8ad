"""A soak directory's ``summary.json``, ``report.md`` and ``plots/`` (docs/design.md section 12).

``write_report(dir, cfg)`` builds the summary from the directory's files (``soak.summary``) and
writes it with the report and four plots: latency percentiles per interval over time, the
HdrHistogram percentile distribution (log scale, like HdrHistogram's own plotter), RSS per
process over time with its slope, and the lap figures over time; fault windows are shaded.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dfcoa_net.config import SoakConfig
from dfcoa_net.metrics.windows import fault_windows
from dfcoa_net.rundir.files import write_atomic
from dfcoa_net.soak.summary import SoakData, build_summary, latency_series, merged


def write_report(run_dir: Path, cfg: SoakConfig, plots: bool = True) -> dict:
    data = SoakData.load(run_dir)  # every file read once, for the summary and the plots
    summary = build_summary(run_dir, cfg, data)
    write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    if plots:
        _plots(data, cfg, summary)
    write_atomic(run_dir / "report.md", report_md(summary, plots))
    return summary


def verdict_line(summary: dict) -> str:
    v = summary["verdict"]
    if v["ok"]:
        extra = f" ({', '.join(v['unjudged'])} not judged)" if v["unjudged"] else ""
        return f"Soak verdict: PASS{extra}"
    return f"Soak verdict: FAIL ({', '.join(v['failed'])})"


def report_md(s: dict, plots: bool = True) -> str:
    lines = [f"# Soak report: {verdict_line(s).removeprefix('Soak verdict: ')}", "",
             f"{s['duration_s'] / 60:.1f} min, {s['laps']['closed']} laps closed "
             f"(mean lap {s['laps']['lap_time_s_mean']} s), {s['collisions']} collisions, "
             f"{s['faults']['injected']} faults injected, {s['faults']['recovered']} recovered.",
             "", "## Verdict", "", "| criterion | result | value | limit | detail |",
             "|---|---|---|---|---|"]
    for c in s["verdict"]["criteria"]:
        res = {True: "pass", False: "FAIL", None: "not judged"}[c["ok"]]
        lines.append(f"| {c['name']} | {res} | {c['value']} | {c['limit']} | {c['text']} |")
    lines += ["", "## Latency (ms)", "",
              "| metric | samples | p50 | p99 | p99.9 | max | p99 first 10 min | "
              "p99 last 10 min | drift p99 |", "|---|---|---|---|---|---|---|---|---|"]
    for m, d in s["latency_ms"].items():
        a, f, la = d["all"], d["first_10min"], d["last_10min"]
        lines.append(f"| {m} | {a.get('count')} | {_f(a.get('p50'))} | {_f(a.get('p99'))} | "
                     f"{_f(a.get('p99.9'))} | {_f(a.get('max'))} | {_f(f.get('p99'))} | "
                     f"{_f(la.get('p99'))} | {_f(d['drift_p99_ms'])} |")
    lines += ["", "Per hour (control loop): " + ", ".join(
        f"h{i + 1} p50 {_f(h.get('p50'))} / p99 {_f(h.get('p99'))} / max {_f(h.get('max'))}"
        for i, h in enumerate(s["latency_ms"].get("control_loop", {}).get("per_hour", []))),
        "", "## Memory (RSS, MB)", "", "| process | at 5 min | at 60 min | at end | "
        "slope after warm-up (MB/h) |", "|---|---|---|---|---|"]
    r = s["rss_mb"]
    for name in sorted(r["at_end"] | r["at_5min"]):
        lines.append(f"| {name} | {r['at_5min'].get(name, '-')} | {r['at_60min'].get(name, '-')}"
                     f" | {r['at_end'].get(name, '-')} | {r['slope_mb_per_h'].get(name)} |")
    t = s["messages"]["totals"]
    lines += ["", "## Messages", "",
              f"Reliable: {t.get('reliable_received', 0)} received, "
              f"{t.get('reliable_lost_outside', 0)} lost outside fault windows, "
              f"{t.get('reliable_lost_inside', 0)} inside. Best effort: "
              f"{t.get('best_effort_received', 0)} received, "
              f"{t.get('best_effort_lost_outside', 0)} lost outside fault windows, "
              f"{t.get('best_effort_lost_inside', 0)} inside. Duplicates: "
              f"{t.get('duplicates', 0)}.", "", "## Faults", ""]
    lines += [f"- {w['fault']}: {w['start_s']} s to {w['end_s']} s (with recovery)"
              for w in s["faults"]["windows"]] or ["none"]
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}](plots/{p}.png)" for p in (
            "latency_over_time", "latency_distribution", "rss", "laps")]
    return "\n".join(lines) + "\n"


def _f(x) -> str:
    return "-" if x is None else f"{x:.2f}"


def _shade(ax, windows, t0: float) -> None:
    for a, b, _ in windows:
        ax.axvspan((a - t0) / 60.0, ((b if math.isfinite(b) else a + 60) - t0) / 60.0,
                   color="tab:red", alpha=0.12, lw=0)


def _plots(data: SoakData, cfg: SoakConfig, s: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = data.run_dir / "plots"
    out.mkdir(exist_ok=True)
    t0 = s["started_s"]
    wall_w = fault_windows(data.events, cfg.recovery_s, clock="wall_s")
    sim_w = fault_windows(data.events, cfg.recovery_s, clock="t_s")
    intervals = data.intervals
    series = latency_series(intervals)

    fig, axes = plt.subplots(len(series) or 1, 1, figsize=(10, 2.4 * max(len(series), 1)),
                             sharex=True, squeeze=False)
    for ax, (metric, ivs) in zip(axes[:, 0], sorted(series.items()), strict=False):
        x = [(iv["start_s"] - t0) / 60.0 for iv in ivs]
        for key, style in (("p50_ms", "-"), ("p99_ms", "-"), ("max_ms", ":")):
            ax.plot(x, [iv[key] for iv in ivs], style, label=key.split("_")[0], lw=1)
        ax.set_yscale("log")
        ax.set_ylabel(f"{metric} (ms)")
        _shade(ax, wall_w, t0)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("minutes since start (red: fault windows)")
    fig.tight_layout()
    fig.savefig(out / "latency_over_time.png", dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 5))
    pcts = 100.0 * (1.0 - np.logspace(0, -5, 200))
    for metric in sorted(series):
        h = merged(intervals, metric)
        if h.get_total_count():
            ax.plot(1.0 / (1.0 - pcts / 100.0),
                    [h.get_value_at_percentile(p) / 1000.0 for p in pcts], label=metric)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([1, 10, 100, 1000, 10000, 100000])
    ax.set_xticklabels(["0%", "90%", "99%", "99.9%", "99.99%", "99.999%"])
    ax.set_xlabel("percentile")
    ax.set_ylabel("latency (ms)")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "latency_distribution.png", dpi=90)
    plt.close(fig)

    rows = data.resources
    fig, ax = plt.subplots(figsize=(10, 5))
    slopes = s["rss_mb"]["slope_mb_per_h"]
    for name in sorted({r["name"] for r in rows}):
        pts = [(r["t_s"] / 60.0, r["rss_mb"]) for r in rows if r["name"] == name]
        sl = slopes.get(name)
        ax.plot(*zip(*pts, strict=True), lw=1,
                label=f"{name} ({'-' if sl is None else f'{sl:+.2f}'} MB/h)")
    _shade(ax, wall_w, t0)
    ax.set_xlabel("minutes since start")
    ax.set_ylabel("RSS (MB)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "rss.png", dpi=90)
    plt.close(fig)

    laps = data.laps
    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for ax, key in zip(axes, ("fce_rms_m", "fse_rms_m", "stability_clean_pct",
                              "min_inter_vehicle_m"), strict=True):
        x = [(lap["t_end_s"] or 0) / 60.0 for lap in laps]
        ax.plot(x, [lap[key] if lap[key] is not None else np.nan for lap in laps], "o-")
        ax.set_ylabel(key, fontsize=8)
        _shade(ax, sim_w, 0.0)
    axes[-1].set_xlabel("simulated minutes (lap end)")
    fig.tight_layout()
    fig.savefig(out / "laps.png", dpi=90)
    plt.close(fig)
