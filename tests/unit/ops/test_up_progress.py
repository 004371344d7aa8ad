"""What ``up`` shows while it runs: processes ready, then simulated time, the live FCE (from the
agents' own slot errors) and the loop latency."""

from __future__ import annotations

import io
import math
from types import SimpleNamespace

import numpy as np
from rich.console import Console

from dfcoa_net.ops.progress import UpProgress
from dfcoa_net.ops.supervisor import Supervisor, _Watch
from dfcoa_net.state import AgentStatus


def _status(i, ex, ey):
    return AgentStatus(i, 5, np.zeros(3), np.eye(3), ex, ey, "formation", 100, np.zeros((0, 2)),
                       0.0)


def _sup(watch, names):
    procs = [SimpleNamespace(name=n) for n in names]
    sup = SimpleNamespace(shell=None, watch=watch, group=SimpleNamespace(current=lambda: procs))
    sup.waited_for = lambda: Supervisor.waited_for(sup)  # the supervisor's own rule
    return sup


def test_start_up_then_simulated_time_with_the_live_figures():
    out = io.StringIO()
    prog = UpProgress(900, 0.1, Console(file=out, width=200), every_s=0.0)
    watch = _Watch(900, 5)
    sup = _sup(watch, ["router", "recorder", "agent1", "agent2", "world", "viewer"])
    watch.on_alive("agent", "1", True)
    prog(sup)
    assert "starting: 1/4 processes ready" in out.getvalue()  # router and viewer not waited for
    for i, e in ((1, (0.3, 0.1)), (2, (-0.1, 0.1)), (1, (0.1, 0.1))):  # the newest per agent
        prog._on_status("", _status(i, *e))
    assert math.isclose(prog.fce_m(), math.hypot(0.0, 0.1))
    prog._on_hdr("", SimpleNamespace(metric="control_loop", p99_ms=6.25))
    watch.on_clock("", SimpleNamespace(tick=300))
    prog(sup)
    line = out.getvalue().splitlines()[-1]
    assert line.startswith("running | t   30.0 / 90 s") and "FCE 0.10 m" in line
    assert "loop p99 6.2 ms" in line
