"""A running ``up`` operated by its run directory (``fleet.json``): status, logs, stop."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from netutil import run_cli, slow_scenario1, ticking, wait_for


@pytest.mark.slow
def test_status_logs_and_stop_find_the_fleet_by_its_run_directory(tmp_path):
    run = tmp_path / "up"
    proc = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "up", str(
        slow_scenario1(tmp_path)), "--out", str(run), "--fleet", "ctl"], cwd=tmp_path,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: ticking(run), 120.0)
        info = json.loads((run / "fleet.json").read_text())
        assert info["fleet"] == "ctl" and info["running"] and info["secrets"]
        assert info["supervisor_pid"] == proc.pid
        assert set(info["processes"]) == {"router", "recorder", "leader", "world", "agent1",
                                          "agent2", "agent3", "agent4"}
        # status from the run directory alone: the router answers for every process
        st = run_cli("status", str(run), cwd=tmp_path, timeout_s=120)
        assert st.returncode == 0, st.stdout + st.stderr
        # world, leader, recorder, 4 agents and up's supervisor (the router is no fleet member)
        assert "fleet 'ctl'" in st.stdout and "8 live processes" in st.stdout
        for role in ("world", "leader", "recorder", "agent", "supervisor"):
            assert role in st.stdout
        lg = run_cli("logs", str(run), "--role", "world", cwd=tmp_path)
        assert lg.returncode == 0 and lg.stdout.strip()
        assert all(line.startswith("world |") for line in lg.stdout.strip().splitlines())
        bad = run_cli("logs", str(run), "--role", "agent9", cwd=tmp_path)
        assert bad.returncode == 2 and "agent1" in bad.stdout + bad.stderr
        stop = run_cli("stop", str(run), cwd=tmp_path, timeout_s=120)
        assert stop.returncode == 0, stop.stdout + stop.stderr
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    assert proc.returncode == 130
    assert not json.loads((run / "fleet.json").read_text())["running"]
    for pid in info["processes"].values():  # every process of the fleet is gone
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert json.loads((run / "metrics.json").read_text())["interrupted"]
    again = run_cli("stop", str(run), cwd=tmp_path)
    assert again.returncode == 2 and "not running" in again.stdout + again.stderr
