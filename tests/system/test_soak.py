"""``dfcoa-net soak`` end to end (docs/design.md section 12): a 2-minute soak of scenario 2's
patrol with one fault, its outputs read back (the .hlog with the hdrhistogram package), the
report rebuilt, and the verdict made to fail by a deliberate leak and a dropped message.

The soak's own verdict depends on the machine (a 2-minute soak's RSS slope, a busy CI host's
p99), so it is not asserted; what is asserted is that the files say what happened and that
the verdict follows them.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys

import pytest
from hdrh.histogram import HdrHistogram
from hdrh.log import HistogramLogReader
from netutil import ctrl_c_when, run_cli

from dfcoa_net.rundir.mcap_log import read_messages

pytestmark = pytest.mark.slow


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def soak_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("soak") / "soak"
    res = run_cli("soak", "--scenario", "scenario2", "--agents", "4", "--duration", "120s",
                  "--warmup", "20s", "--fault", "kill:agent2@45s", "--out", str(out),
                  cwd=out.parent, timeout_s=600)
    print(res.stdout[-3000:], res.stderr[-2000:])
    assert res.returncode in (0, 1), res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert (res.returncode == 0) == summary["verdict"]["ok"]  # the exit code is the verdict
    return out


def test_the_soak_directory_has_every_output(soak_dir):
    for name in ("latency.hlog", "resources.csv", "laps.csv", "events.csv", "messages.csv",
                 "run-0000.mcap", "summary.json", "report.md", "soak.json", "scenario.toml",
                 "plots/latency_over_time.png", "plots/latency_distribution.png",
                 "plots/rss.png", "plots/laps.png"):
        assert (soak_dir / name).stat().st_size > 0, name
    assert not list(soak_dir.glob("metrics.json"))  # nothing per tick was kept for a soak


def test_the_latency_log_reads_back_with_hdrhistogram(soak_dir):
    reader = HistogramLogReader(str(soak_dir / "latency.hlog"), HdrHistogram(1, 60_000_000, 3))
    counts: dict[str, int] = {}
    while (h := reader.get_next_interval_histogram()) is not None:
        counts[h.get_tag()] = counts.get(h.get_tag(), 0) + h.get_total_count()
    reader.close()
    for tag in ("control_loop.world", "tick.world", "clock_lateness.world",
                "vl_receipt.agent1", "compute.agent3"):
        assert counts.get(tag, 0) > 0, (tag, sorted(counts))
    ticks = counts["tick.world"]
    assert 900 <= ticks <= 1300  # 120 s at 10 Hz: every tick the world ran
    # the control loop: one sample per command that answered a tick, about 4 per tick
    assert 3 * ticks <= counts["control_loop.world"] <= 4 * ticks + 10


def test_resources_events_laps_and_messages_say_what_happened(soak_dir):
    res = _rows(soak_dir / "resources.csv")
    names = {r["name"] for r in res}
    assert {"world", "recorder", "leader", "leader-standby", "router", "supervisor",
            "agent1", "agent2", "agent3", "agent4"} <= names
    assert len({r["pid"] for r in res if r["name"] == "agent2"}) == 2  # killed, restarted
    # a sample taken as a restarted process execs can be tiny; each process's largest is real
    assert all(max(float(r["rss_mb"]) for r in res if r["name"] == n) > 10 for n in names)
    events = _rows(soak_dir / "events.csv")
    kinds = [(e["source"], e["what"], e["target"], e["phase"]) for e in events]
    assert ("supervisor", "kill", "agent2", "start") in kinds
    down = kinds.index(("world", "presence", "agent2", "down"))
    assert ("world", "presence", "agent2", "up") in kinds[down:]
    laps = _rows(soak_dir / "laps.csv")
    assert [int(r["lap"]) for r in laps][:2] == [0, 1] and laps[0]["finished"] == "True"
    assert all(float(r["lap_time_s"]) > 0 and r["fce_rms_m"] for r in laps)
    msgs = _rows(soak_dir / "messages.csv")
    reliable = [m for m in msgs if m["reliable"] == "True"]
    assert {m["topic"] for m in reliable} >= {"world-clock", "world-truth", "ugv-1-cmd"}
    assert sum(int(m["received"]) for m in reliable) > 1000
    s = json.loads((soak_dir / "summary.json").read_text())
    assert s["faults"]["injected"] == 1 and s["faults"]["recovered"] == 1
    assert s["latency_ms"]["control_loop"]["all"]["count"] > 2700
    segment = list(read_messages(soak_dir / "run-0000.mcap"))  # whole and readable alone
    assert sum(1 for _t, kind, _ns, _p in segment if kind == "truth") >= 900


def test_report_rebuilds_the_same_verdict_and_fails_a_leak_or_a_lost_message(soak_dir,
                                                                             tmp_path):
    first = json.loads((soak_dir / "summary.json").read_text())["verdict"]
    again = run_cli("soak", "report", str(soak_dir), "--no-plots", cwd=tmp_path, timeout_s=300)
    assert again.returncode == (0 if first["ok"] else 1), again.stderr
    assert json.loads((soak_dir / "summary.json").read_text())["verdict"] == first

    bad = tmp_path / "bad"
    shutil.copytree(soak_dir, bad)
    res = _rows(bad / "resources.csv")
    with open(bad / "resources.csv", "a", newline="") as fh:  # a process leaking 50 MB/h
        w = csv.writer(fh)
        for i in range(60):
            t = 30.0 + 2.0 * i
            w.writerow([t, float(res[0]["wall_s"]) + t, "leaky", 999999, 100 + 50 * t / 3600,
                        50.0, 1.0, 4, 8])
    msgs = _rows(bad / "messages.csv")
    last = msgs[-1]
    with open(bad / "messages.csv", "a", newline="") as fh:  # one reliable message lost
        csv.writer(fh).writerow(["recorder", last["start_s"], last["end_s"], "world-truth",
                                 "world-1", True, 10, 1, 0, 0])
    out = run_cli("soak", "report", str(bad), "--no-plots", cwd=tmp_path, timeout_s=300)
    assert out.returncode == 1
    verdict = json.loads((bad / "summary.json").read_text())["verdict"]
    assert {"rss_slope", "lost_messages"} <= set(verdict["failed"])
    assert "FAIL" in (bad / "report.md").read_text().splitlines()[0]


def test_soak_input_errors_are_one_line(tmp_path):
    for args, needle in ((["--duration", "5x"], "--duration '5x'"),
                         (["--fault", "explode:agent1@3s"], "--fault"),
                         (["--scenario", str(tmp_path / "none.toml")], "none.toml")):
        r = run_cli("soak", *args, "--out", str(tmp_path / "o"), cwd=tmp_path, timeout_s=120)
        assert r.returncode != 0 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = run_cli("soak", "report", str(tmp_path), cwd=tmp_path, timeout_s=120)
    assert r.returncode != 0 and "not a soak directory" in r.stderr
    assert not (tmp_path / "o").exists()


def test_ctrl_c_ends_the_soak_and_keeps_what_was_recorded(tmp_path):
    out = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "soak", "--scenario",
                             "scenario2", "--agents", "2", "--duration", "20m", "--out",
                             str(out)], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    # the first lap closed (laps.csv has its row): then Ctrl-C, by the soak's own pid
    laps = out / "laps.csv"
    stdout, stderr = ctrl_c_when(
        proc, lambda: laps.exists() and len(laps.read_text().splitlines()) >= 2,
        settle_s=0.0, timeout_s=240)
    assert proc.returncode == 130, stdout[-2000:] + stderr[-2000:]
    assert "ending the soak" in stdout and "Traceback" not in stderr
    s = json.loads((out / "summary.json").read_text())
    assert 10 < s["duration_s"] < 20 * 60 and s["laps"]["rows"] >= 2  # the one in progress too
    assert (out / "report.md").exists() and (out / "resources.csv").stat().st_size > 0
    assert s["latency_ms"]["control_loop"]["all"]["count"] > 0
