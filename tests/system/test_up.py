"""``dfcoa-net up``: the whole fleet as separate OS processes over a real Zenoh router.

The lockstep run must reproduce the in-process reference run: every figure of metrics.json
equal to 1e-9 (only the mode differs). That is the proof that the network layer changes
nothing. Every process is started and stopped by the supervisor by its own pid; each subprocess
wait here has a timeout.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

TIMEOUT_S = 900


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dfcoa_net.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=TIMEOUT_S, check=False)


def _differences(a, b, path=""):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            yield from _differences(a.get(k), b.get(k), f"{path}.{k}")
    elif isinstance(a, float) and isinstance(b, float):
        if abs(a - b) > 1e-9:
            yield path, a, b
    elif a != b:
        yield path, a, b


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_lockstep_up_equals_simulate(scenario, tmp_path):
    up = _cli("up", "--agents", "4", "--scenario", scenario, "--out", str(tmp_path / "up"),
              "--fleet", f"eq-{scenario}", cwd=tmp_path)
    assert up.returncode == 0, up.stdout[-3000:] + up.stderr[-3000:]
    sim = _cli("simulate", scenario, "--out", str(tmp_path / "sim"), "--no-plots", cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr[-2000:]
    a = json.loads((tmp_path / "up" / "metrics.json").read_text())
    b = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert a["mode"] == "lockstep" and b["mode"] == "simulate"
    assert list(_differences(a, b)) == [(".mode", "lockstep", "simulate")]
    assert a["goal_reached"] and a["collisions"] == 0 and a["ticks"] > 800
    # every process ran as its own OS process, each with its log
    logs = sorted(p.stem for p in (tmp_path / "up" / "logs").glob("*.log"))
    assert logs == ["agent1", "agent2", "agent3", "agent4", "leader", "recorder", "router",
                    "world"]
    # the decentralisation invariant: each agent declared exactly its two subscriptions
    for i in range(1, 5):
        line = next(ln for ln in (tmp_path / "up" / "logs" / f"agent{i}.log").read_text()
                    .splitlines() if ln.startswith("subscriptions:"))
        subs = line.split()[1:]
        assert subs == [f"dfcoa/eq-{scenario}/vl/state", f"dfcoa/eq-{scenario}/ugv/{i}/sensors"]
    assert (tmp_path / "up" / "plots" / "trajectories.png").exists()
