"""The decentralisation rule enforced by the router, not by convention (docs/design.md
sections 2 and 13): a real agent process whose code is changed to also subscribe to the
world's ground truth runs its mission on its sensors alone and receives no truth frame."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from netutil import RouterProc, free_port, run_cli

from dfcoa_net.ops.procs import stop_process

FLEET = "peek"

# agent 2, changed: before it declares itself ready it also subscribes to the world's truth
# (and, as the control, counts its own sensor frames); the counts go to the file it is given
AGENT_WITH_A_PEEK = """
import json, sys
from pathlib import Path
import dfcoa_net.net.scaffold as scaffold
from dfcoa_net.net import keys

out = Path(sys.argv.pop(1))
counts = {"truth": 0, "sensors": 0}
ready = scaffold.ProcessShell.ready

def count(kind):
    def on(_key, _payload):
        counts[kind] += 1
        out.write_text(json.dumps(counts))
    return on

def ready_and_peek(self, ident=None):
    if self.role == "agent":
        self.subscribe_raw(keys.truth(self.fleet), count("truth"))
        self.subscribe_raw(keys.sensors(self.fleet, int(self.ident)), count("sensors"))
    ready(self, ident)

scaffold.ProcessShell.ready = ready_and_peek
from dfcoa_net.cli import main
main()
"""


@pytest.mark.slow
def test_an_agent_changed_to_subscribe_to_the_truth_receives_none(tmp_path):
    secrets = tmp_path / "secrets"
    assert run_cli("secrets", "init", str(secrets), "--agents", "4", "--fleet", FLEET,
                   cwd=tmp_path).returncode == 0
    router = RouterProc(free_port(), secrets=secrets, fleet=FLEET)
    counts = tmp_path / "agent2-counts.json"
    common = ["--fleet", FLEET, "--scenario", "scenario1", "--agents", "4", "--connect",
              router.endpoint, "--secrets", str(secrets)]
    agent = up = None
    try:
        env = {k: v for k, v in os.environ.items() if k != "DFCOA_PARENT_PID"}
        agent = subprocess.Popen(
            [sys.executable, "-c", AGENT_WITH_A_PEEK, str(counts), "agent", "--id", "2",
             *common], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        up = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "up", *common, "--only",
             "world,leader,recorder,agents:1,3,4", "--out", str(tmp_path / "up")],
            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        out, err = up.communicate(timeout=900)
        agent_out, _ = agent.communicate(timeout=120)  # it leaves with the world
    finally:
        for p in (up, agent):
            if p is not None:
                stop_process(p, 20.0)
        router.stop()
    assert up.returncode == 0, out[-3000:] + err[-2000:]
    assert agent.returncode == 0, agent_out[-3000:]
    got = json.loads(counts.read_text())
    metrics = json.loads((tmp_path / "up" / "metrics.json").read_text())
    assert got["sensors"] >= metrics["ticks"] - 1  # it ran the whole mission on its sensors
    assert got["truth"] == 0  # and the router never gave it the world's truth
    assert metrics["goal_reached"] and metrics["collisions"] == 0
