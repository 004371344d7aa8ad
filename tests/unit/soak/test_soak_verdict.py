"""The soak's criteria on a soak directory's files: what passes, and what makes it fail
(a leaking process, a lost message, a latency that grew, a lap that fell apart)."""

from __future__ import annotations

import csv
import json

import pytest

from dfcoa_net.config import SoakConfig
from dfcoa_net.metrics.laps import LAP_FIELDS
from dfcoa_net.metrics.latency import LatencyBook
from dfcoa_net.ops.resources import FIELDS
from dfcoa_net.recorder.soak import EVENT_FIELDS, MESSAGE_FIELDS
from dfcoa_net.rundir.hlog import HlogWriter
from dfcoa_net.soak.summary import build_summary, rss_slopes

T0 = 1_800_000_000.0
CFG = SoakConfig(warmup_s=60.0, recovery_s=10.0)


def _csv(path, fields, rows):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def _payload(ms: float, n: int = 100) -> str:
    book = LatencyBook()
    for i in range(n):
        book.record_ms("m", ms * (1.0 + 0.001 * i))
    return book.take()[0].payload


def soak_dir(tmp_path, *, leak_mb_per_h=0.0, lost=0, lost_in_fault=0, late_p99_ms=10.0,
             lap_stability=100.0):
    """A 30-minute soak's files: 3 processes, 10 s latency intervals, a freeze at 15 min."""
    (tmp_path / "soak.json").write_text(json.dumps({"started_s": T0, "ended_s": T0 + 1800}))
    w = HlogWriter(tmp_path / "latency.hlog", T0)
    for i in range(180):
        ms = late_p99_ms if i == 170 else 10.0
        w.write("control_loop.world", T0 + 10 * i, T0 + 10 * (i + 1), ms, _payload(ms))
    w.close()
    res = []
    for k in range(360):  # every 5 s
        t = 5.0 * k
        for name, pid in (("world", 10), ("agent1", 11), ("recorder", 12)):
            grow = leak_mb_per_h * t / 3600.0 if name == "recorder" else 0.0
            res.append({"t_s": t, "wall_s": T0 + t, "name": name, "pid": pid,
                        "rss_mb": 200.0 + grow + 0.01 * (k % 3), "uss_mb": 150.0,
                        "cpu_pct": 2.0, "threads": 20, "fds": 30})
    _csv(tmp_path / "resources.csv", FIELDS, res)
    ev = [{"wall_s": T0 + 900, "t_s": 900, "tick": 9000, "source": "supervisor",
           "what": "freeze", "target": "agent1", "phase": "start", "text": ""},
          {"wall_s": T0 + 905, "t_s": 905, "tick": 9050, "source": "supervisor",
           "what": "freeze", "target": "agent1", "phase": "end", "text": ""}]
    _csv(tmp_path / "events.csv", EVENT_FIELDS, ev)
    msgs = []
    for i in range(180):
        start = T0 + 10 * i
        gaps = (lost if i == 60 else 0) + (lost_in_fault if i == 90 else 0)
        msgs.append({"receiver": "recorder", "start_s": start, "end_s": start + 10,
                     "topic": "ugv-1-cmd", "publisher": "agent1-11", "reliable": True,
                     "received": 100, "gaps": gaps, "duplicates": 0, "reordered": 0})
    _csv(tmp_path / "messages.csv", MESSAGE_FIELDS, msgs)
    laps = [{"lap": i, "finished": True, "t_start_s": 300 * i, "t_end_s": 300 * i + 299.9,
             "lap_time_s": 300.0, "ticks": 3000, "missing_ticks": 0, "fce_rms_m": 0.1,
             "fse_rms_m": 0.2, "vce_rms": 0.1, "stability_pct": 100.0,
             "stability_clean_pct": lap_stability if i == 3 else 100.0, "clean_ticks": 3000,
             "min_inter_vehicle_m": 1.5, "min_obstacle_clearance_m": 0.5, "collisions": 0,
             "loc_rms_m": 0.05, "faults": 0} for i in range(6)]
    _csv(tmp_path / "laps.csv", LAP_FIELDS, laps)
    return tmp_path


def _results(summary) -> dict:
    return {c["name"]: c["ok"] for c in summary["verdict"]["criteria"]}


def test_a_healthy_soak_passes_every_criterion(tmp_path):
    s = build_summary(soak_dir(tmp_path), CFG)
    assert _results(s) == {"latency_p99": True, "rss_slope": True, "lost_messages": True,
                           "collisions": True, "stability": True, "faults_recovered": True}
    assert s["verdict"]["ok"]
    assert s["faults"] == {"injected": 1, "recovered": 1, "windows": [
        {"start_s": 900.0, "end_s": 915.0, "fault": "freeze:agent1"}]}
    assert s["rss_mb"]["at_5min"]["recorder"] == pytest.approx(200.0, abs=0.05)
    assert s["latency_ms"]["control_loop"]["per_hour"][0]["count"] == 180 * 100


@pytest.mark.parametrize("change, failed", [
    ({"leak_mb_per_h": 5.0}, "rss_slope"),          # a deliberate leak in one process
    ({"lost": 1}, "lost_messages"),                  # one message dropped, outside faults
    ({"late_p99_ms": 25.0}, "latency_p99"),          # one interval's p99 at 2.5x the first
    ({"lap_stability": 97.0}, "stability"),
])
def test_a_violated_criterion_fails_the_soak(tmp_path, change, failed):
    s = build_summary(soak_dir(tmp_path, **change), CFG)
    assert s["verdict"]["failed"] == [failed] and not s["verdict"]["ok"]


def test_losses_inside_a_fault_window_do_not_fail_it(tmp_path):
    s = build_summary(soak_dir(tmp_path, lost_in_fault=7), CFG)
    assert s["verdict"]["ok"]
    assert s["messages"]["totals"]["reliable_lost_inside"] == 7
    assert s["messages"]["totals"].get("reliable_lost_outside", 0) == 0


def test_rss_slope_is_fitted_per_run_after_its_warm_up():
    rows = [{"name": "a", "pid": 1, "t_s": float(t), "rss_mb": 100.0 + (50.0 if t < 60 else 0.0)
             + t / 3600.0 * 2.0} for t in range(0, 600, 5)]
    # a restart: a new pid whose short run is not the longest
    rows += [{"name": "a", "pid": 2, "t_s": 600.0 + t, "rss_mb": 300.0 + t}
             for t in range(0, 50, 5)]
    assert rss_slopes(rows, warmup_s=60.0)["a"] == pytest.approx(2.0, rel=1e-3)
    assert rss_slopes(rows, warmup_s=590.0)["a"] is None  # nothing long enough after warm-up
