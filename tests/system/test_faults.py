"""Fault injection on the real fleet (issue 4, short versions for CI): ``dfcoa-net up --fault``.

Each test runs scenario 1 in realtime mode at 3x (faults in simulated time: the supervisor
reads the world's clock) with one fault, and checks the defences by the figures the recorder's
fault table reports: survivors reach the goal without collisions, a killed agent is noticed,
a frozen or restarted agent rejoins its slot, a partitioned leader sends every agent into
``no_leader`` and back, a standby leader takes over. The supervisor starts and stops every
process by its own pid; each wait has a timeout.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from netutil import run_cli, ticking, wait_for

from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.rundir.files import load_recording, scenario_toml

SPEED = "3"


def _up(tmp_path, name: str, *extra: str) -> dict:
    out = tmp_path / name
    up = run_cli("up", "--agents", "4", "--mode", "realtime", "--speed", SPEED, "--out",
                 str(out), "--fleet", name, *extra, cwd=tmp_path, timeout_s=600)
    assert up.returncode == 0, up.stdout[-4000:] + up.stderr[-2000:]
    m = json.loads((out / "metrics.json").read_text())
    assert m["collisions"] == 0 and m["goal_reached"], up.stdout[-3000:]
    assert "## Faults" in (out / "report.md").read_text()
    return m


@pytest.mark.slow
def test_kill_an_agent_the_others_go_on(tmp_path):
    m = _up(tmp_path, "kill", "--fault", "kill:agent2@20s")
    (f,) = m["faults"]
    assert f["kind"] == "kill" and f["target"] == "agent2" and abs(f["start_s"] - 20.0) < 0.5
    assert f["detected_s"] is not None and f["detected_s"] <= 0.5
    # a kill has no end: "during" is the rest of the run, the survivors alone
    assert f["during"]["collisions"] == 0 and f["during"]["stability_pct"] >= 95.0
    assert f["after"] is None and m["stability_pct"] >= 95.0


@pytest.mark.slow
def test_freeze_an_agent_it_rejoins(tmp_path):
    m = _up(tmp_path, "freeze", "--fault", "freeze:agent1@20s+5s")
    (f,) = m["faults"]
    assert f["end_s"] == pytest.approx(25.0, abs=0.5)
    assert f["rejoin_s"] is not None and f["rejoin_s"] <= 10.0


@pytest.mark.slow
def test_partition_the_leader_every_agent_waits(tmp_path):
    # over mutual TLS: the link proxy forwards a TLS link's bytes as they are
    m = _up(tmp_path, "partition", "--tls", "--fault", "partition:leader@20s+3s")
    router = json.loads((tmp_path / "partition" / "zenoh" / "router.json").read_text())
    assert router["listen"]["endpoints"][0].startswith("tls/")
    assert router["transport"]["link"]["tls"]["enable_mtls"] is True
    (f,) = m["faults"]
    # vl_timeout 0.5 s + one tick, and the supervisor's view of the clock is a tick late at most
    assert all(t is not None and t <= 0.5 + 0.1 + 0.1 + 1e-9 for t in f["no_leader_s"]), f


@pytest.mark.slow
def test_kill_the_leader_the_standby_takes_over(tmp_path):
    m = _up(tmp_path, "standby", "--standby", "--fault", "kill:leader@20s")
    (f,) = m["faults"]
    assert f["takeover_s"] is not None and f["takeover_s"] <= 1.5


@pytest.mark.slow
def test_restart_an_agent_it_resumes_from_its_checkpoint(tmp_path):
    m = _up(tmp_path, "restart", "--fault", "restart:agent3@20s+3s")
    (f,) = m["faults"]
    assert f["restart_error_m"] is not None and f["restart_error_m"] <= 0.2
    # at 3x the new process's start-up (about 2 s of wall) is 6 s of sim: the 10 s bar is
    # measured at 1x by configs/experiments/freeze-restart.toml; here it must be back on its
    # slot within start-up plus that bar, long before the VL reaches the goal (about 86 s)
    assert f["rejoin_s"] is not None and f["rejoin_s"] <= 20.0


@pytest.mark.slow
def test_on_failure_policy_restarts_an_agent_that_died_by_itself(tmp_path):
    # not a scheduled fault: the test kills agent 2 by its pid, as a crash would; the
    # supervisor's on-failure policy starts it again (from its checkpoint) and the run succeeds
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    scen = tmp_path / "policy.toml"
    scen.write_text(scenario_toml(sc.with_overrides(**{"supervisor.restart": "on-failure",
                                                       "supervisor.restart_backoff_s": 0.5})))
    out = tmp_path / "policy"
    proc = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "up", "--agents", "4",
                             "--scenario", str(scen), "--mode", "realtime", "--speed", SPEED,
                             "--out", str(out), "--fleet", "policy"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        seen = ""  # the supervisor's list of what it started (the console may wrap it)
        while "world (pid" not in " ".join(seen.split()):
            line = proc.stdout.readline()
            assert line, seen
            seen += line
        pid = int(re.search(r"agent2 \(pid (\d+)\)", " ".join(seen.split())).group(1))
        assert wait_for(lambda: ticking(out), 120.0)
        time.sleep(5.0)
        os.kill(pid, signal.SIGKILL)
        text, _ = proc.communicate(timeout=600)
        text = seen + text
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    assert proc.returncode == 0, text[-3000:]
    assert re.search(r"warning: agent2 \(pid \d+\) exited with -9; restarting it",
                     " ".join(text.split()))
    m = json.loads((out / "metrics.json").read_text())
    assert m["collisions"] == 0 and m["goal_reached"]
    # the world saw agent 2 go down and come back (its presence events, in the recording)
    ev = [(e["target"], e["phase"]) for e in load_recording(out / "arrays.npz").events]
    assert ("agent2", "down") in ev and ("agent2", "up") in ev[ev.index(("agent2", "down")):]
