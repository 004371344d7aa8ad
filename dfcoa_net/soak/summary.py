"""A soak directory's ``summary.json``, from its files alone (docs/design.md section 12).

Reads ``soak.json`` (the start and the request), ``latency.hlog`` (with the ``hdrhistogram``
package's reader), ``resources.csv``, ``laps.csv``, ``events.csv`` and ``messages.csv``, and
computes: latency percentiles per metric overall, per hour, per interval and their drift
(first against last 10 minutes, outside fault windows), RSS per process at 5 and 60 minutes
and its slope after the warm-up, messages received and lost per topic inside and outside
fault windows, laps, collisions, faults injected and recovered, and the verdict
(``soak.verdict``). ``dfcoa-net soak report DIR`` runs exactly this again.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dfcoa_net.config import SoakConfig
from dfcoa_net.metrics.latency import new_histogram, percentiles_ms
from dfcoa_net.metrics.windows import fault_windows, overlaps
from dfcoa_net.rundir.hlog import Interval, read_hlog
from dfcoa_net.soak import verdict as V

DRIFT_WINDOW_S = 600.0  # the first and the last 10 minutes


def read_rows(path: Path) -> list[dict]:
    """A CSV file's rows, numbers as floats ("" as None); no file: no rows."""
    if not path.exists():
        return []
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            conv = {}
            for k, v in row.items():
                if v in ("", None):
                    conv[k] = None
                elif v in ("True", "False"):
                    conv[k] = v == "True"
                else:
                    try:
                        conv[k] = float(v)
                    except ValueError:
                        conv[k] = v
            out.append(conv)
    return out


def events_of(rows: list[dict]) -> list[dict]:
    return [{**r, "tick": int(r["tick"] or 0), "t_s": float(r["t_s"] or 0.0),
             "wall_s": float(r["wall_s"] or 0.0), "text": r.get("text") or ""} for r in rows]


# ---------------------------------------------------------------------- latency
def latency_series(intervals: list[Interval]) -> dict[str, list[dict]]:
    """Per metric, one entry per interval: every process's histogram of it added together."""
    groups: dict[tuple[str, float], list[Interval]] = defaultdict(list)
    for iv in intervals:
        groups[(iv.metric, round(iv.start_s, 1))].append(iv)
    out: dict[str, list[dict]] = defaultdict(list)
    for (metric, _), ivs in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        h = new_histogram()
        for iv in ivs:
            h.add(iv.histogram)
        p = percentiles_ms(h)
        out[metric].append({"start_s": min(iv.start_s for iv in ivs),
                            "end_s": max(iv.end_s for iv in ivs), "count": p["count"],
                            "p50_ms": p["p50"], "p99_ms": p["p99"], "max_ms": p["max"]})
    return dict(out)


def merged(intervals: list[Interval], metric: str, t0: float = -math.inf,
           t1: float = math.inf, windows=()):
    """One histogram of ``metric`` over intervals starting in [t0, t1), outside ``windows``."""
    h = new_histogram()
    for iv in intervals:
        if (iv.metric == metric and t0 <= iv.start_s < t1
                and not overlaps(iv.start_s, iv.end_s, list(windows))):
            h.add(iv.histogram)
    return h


def latency_summary(intervals: list[Interval], start_s: float, end_s: float,
                    windows) -> dict:
    out = {}
    # whole hours; the minutes past the last one (start-up, the drain) go to the last hour
    hours = max(1, int((end_s - start_s) // 3600.0))
    for metric in sorted({iv.metric for iv in intervals}):
        first = percentiles_ms(merged(intervals, metric, start_s, start_s + DRIFT_WINDOW_S,
                                      windows))
        last = percentiles_ms(merged(intervals, metric, end_s - DRIFT_WINDOW_S, end_s,
                                     windows))
        out[metric] = {
            "all": percentiles_ms(merged(intervals, metric)),
            "outside_faults": percentiles_ms(merged(intervals, metric, windows=windows)),
            "per_hour": [percentiles_ms(merged(
                intervals, metric, -math.inf if h == 0 else start_s + 3600.0 * h,
                math.inf if h == hours - 1 else start_s + 3600.0 * (h + 1)))
                for h in range(hours)],
            "first_10min": first, "last_10min": last,
            "drift_p50_ms": _diff(last, first, "p50"), "drift_p99_ms": _diff(last, first, "p99"),
        }
    return out


def _diff(a: dict, b: dict, key: str) -> float | None:
    return round(a[key] - b[key], 3) if key in a and key in b else None


# ---------------------------------------------------------------------- resources
def rss_slopes(rows: list[dict], warmup_s: float, min_span_s: float = 60.0) -> dict:
    """MB/h per process name: the least-squares slope of RSS over its longest run (one pid)
    after that run's own warm-up; None where no run lasted ``min_span_s`` beyond it."""
    runs: dict[tuple[str, float], list[tuple[float, float]]] = defaultdict(list)
    for r in rows:
        runs[(r["name"], r["pid"])].append((r["t_s"], r["rss_mb"]))
    best: dict[str, tuple[float, float | None]] = {}
    for (name, _pid), pts in runs.items():
        t0 = pts[0][0]
        use = np.array([p for p in pts if p[0] >= t0 + warmup_s])
        span = float(use[-1, 0] - use[0, 0]) if len(use) >= 5 else 0.0
        slope = (float(np.polyfit(use[:, 0] / 3600.0, use[:, 1], 1)[0])
                 if span >= min_span_s else None)
        if name not in best or span > best[name][0]:
            best[name] = (span, slope)
    return {name: (None if s is None else round(s, 4)) for name, (_span, s) in best.items()}


def rss_at(rows: list[dict], t_s: float) -> dict[str, float]:
    """Each process's RSS (MB) at the sample nearest ``t_s`` (within 30 s)."""
    out: dict[str, tuple[float, float]] = {}
    for r in rows:
        d = abs(r["t_s"] - t_s)
        if d <= 30.0 and (r["name"] not in out or d < out[r["name"]][0]):
            out[r["name"]] = (d, r["rss_mb"])
    return {k: round(v, 1) for k, (_d, v) in sorted(out.items())}


# ---------------------------------------------------------------------- messages
def message_losses(rows: list[dict], windows) -> dict:
    """Received and lost (gaps not made good by a late arrival) per topic, on reliable and
    best-effort topics, inside and outside the fault windows (wall clock)."""
    topics: dict[str, dict] = defaultdict(lambda: defaultdict(int))
    totals: dict[str, int] = defaultdict(int)
    for r in rows:
        inside = overlaps(r["start_s"], r["end_s"], list(windows))
        lost = int(r["gaps"]) - int(r["reordered"])
        kind = "reliable" if r["reliable"] else "best_effort"
        where = "inside" if inside else "outside"
        t = topics[r["topic"]]
        t["received"] += int(r["received"])
        t[f"lost_{where}"] += lost
        t["duplicates"] += int(r["duplicates"])
        t["reliable"] = bool(r["reliable"])
        totals[f"{kind}_received"] += int(r["received"])
        totals[f"{kind}_lost_{where}"] += lost
        totals["duplicates"] += int(r["duplicates"])
    return {"totals": dict(totals), "per_topic": {k: dict(v) for k, v in sorted(topics.items())}}


# ---------------------------------------------------------------------- all of it
@dataclass(frozen=True)
class SoakData:
    """A soak directory's files, read once (``load``) for the summary and the plots."""

    run_dir: Path
    meta: dict
    intervals: list[Interval]
    resources: list[dict]
    laps: list[dict]
    events: list[dict]
    messages: list[dict]

    @classmethod
    def load(cls, run_dir: Path) -> SoakData:
        meta = run_dir / "soak.json"
        hlog = run_dir / "latency.hlog"
        return cls(run_dir, json.loads(meta.read_text()) if meta.exists() else {},
                   read_hlog(hlog) if hlog.exists() else [],
                   read_rows(run_dir / "resources.csv"), read_rows(run_dir / "laps.csv"),
                   events_of(read_rows(run_dir / "events.csv")),
                   read_rows(run_dir / "messages.csv"))


def build_summary(run_dir: Path, cfg: SoakConfig, data: SoakData | None = None) -> dict:
    d = data or SoakData.load(run_dir)
    meta, intervals, resources, laps, events, msgs = (d.meta, d.intervals, d.resources,
                                                      d.laps, d.events, d.messages)
    start = float(meta.get("started_s") or min((iv.start_s for iv in intervals), default=0.0))
    end = max([float(meta.get("ended_s") or 0.0), *(iv.end_s for iv in intervals)])
    wall_windows = fault_windows(events, cfg.recovery_s, clock="wall_s")
    series = latency_series(intervals)
    slopes = rss_slopes(resources, cfg.warmup_s)
    losses = message_losses(msgs, wall_windows)
    t = losses["totals"]
    collisions = int(sum(lap["collisions"] or 0 for lap in laps))
    injected = [e for e in events if e["source"] == "supervisor" and e["phase"] == "start"]
    criteria = [
        V.latency_criterion(series.get("control_loop", []), wall_windows, start, cfg),
        V.rss_criterion(slopes, cfg),
        V.loss_criterion(t.get("reliable_lost_outside", 0), t.get("reliable_lost_inside", 0),
                         cfg),
        V.collision_criterion(collisions),
        V.stability_criterion(laps, cfg),
        V.recovery_criterion(wall_windows),
    ]
    return {
        "run_dir": str(run_dir), "request": meta.get("request", {}),
        "started_s": start, "ended_s": end, "duration_s": round(end - start, 1),
        "laps": {"closed": sum(1 for lap in laps if lap["finished"]), "rows": len(laps),
                 "lap_time_s_mean": _mean([lap["lap_time_s"] for lap in laps
                                           if lap["finished"] and lap["lap"] > 0])},
        "latency_ms": latency_summary(intervals, start, end, wall_windows),
        "rss_mb": {"at_5min": rss_at(resources, 300.0), "at_60min": rss_at(resources, 3600.0),
                   "at_end": rss_at(resources, max((r["t_s"] for r in resources), default=0.0)),
                   "slope_mb_per_h": slopes},
        "messages": losses,
        "collisions": collisions,
        "faults": {"injected": len(injected), "windows": [
            {"start_s": round(a - start, 1), "end_s": None if not math.isfinite(b)
             else round(b - start, 1), "fault": label} for a, b, label in wall_windows],
            "recovered": sum(1 for _a, b, _l in wall_windows if math.isfinite(b))},
        "verdict": V.verdict(criteria),
    }


def _mean(xs: list) -> float | None:
    xs = [x for x in xs if x is not None]
    return round(float(np.mean(xs)), 2) if xs else None
