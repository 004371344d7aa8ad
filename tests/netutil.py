"""Test helpers for real Zenoh on loopback: a router process on a free port, stopped by its
own pid, and a bounded wait."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from dfcoa_net.run.supervisor import stop_process


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RouterProc:
    def __init__(self, port: int, extra: list[str] | None = None):
        self.port = port
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "router", "--listen", self.endpoint,
             *(extra or [])], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "COLUMNS": "200"})
        line = self.proc.stdout.readline()  # blocks until "ready" or the process ends
        if not line.startswith("ready"):
            self.stop()
            raise RuntimeError(f"router did not start: {line!r} {self.proc.stderr.read()}")

    def stop(self, timeout_s: float = 20.0) -> int:
        return stop_process(self.proc, timeout_s)


def run_cli(*args: str, cwd, timeout_s: float = 900) -> subprocess.CompletedProcess:
    """``dfcoa-net ARGS`` as a user runs it, with a timeout."""
    return subprocess.run([sys.executable, "-m", "dfcoa_net.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout_s, check=False)


def ctrl_c_when(proc: subprocess.Popen, ready, settle_s: float,
                timeout_s: float = 180) -> tuple[str, str]:
    """Wait until the path ``ready`` exists, let it run ``settle_s``, send SIGINT to the
    process by its pid, and collect its output; it is killed if it outlives ``timeout_s``."""
    try:
        deadline = time.monotonic() + 120
        while not ready.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(settle_s)
        proc.send_signal(signal.SIGINT)
        return proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)


def wait_for(pred, timeout_s: float = 15.0, step_s: float = 0.02) -> bool:
    """Poll ``pred`` until true or the bound runs out (a bound on work, not a timing assert)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step_s)
    return bool(pred())


def slow_scenario1(tmp_path) -> Path:
    """Scenario 1 with a leader at 0.03 m/s: about 9000 ticks to the goal, so a run is
    certainly still going when a test interrupts it (the real one simulates in under 2 s)."""
    from dfcoa_net.config import load_scenario, resolve_scenario
    from dfcoa_net.run.rundir import scenario_toml

    sc, _ = load_scenario(resolve_scenario("scenario1"))
    path = Path(tmp_path) / "slow.toml"
    path.write_text(scenario_toml(sc.with_overrides(**{"leader.desired_speed_mps": 0.03,
                                                       "duration_s": 1200.0})))
    return path
