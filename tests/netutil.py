"""Test helpers for real Zenoh on loopback: a router process on a free port (ready by protocol,
stopped by its own pid), the CLI as a user runs it, and a bounded wait."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dfcoa_net.config import NetworkConfig
from dfcoa_net.metrics.compare import metric_differences  # noqa: F401 - the tests' import
from dfcoa_net.net.session import FleetSession
from dfcoa_net.ops.procs import stop_process


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def router_ready(endpoint: str, proc: subprocess.Popen, timeout_s: float = 30.0,
                 secrets: Path | None = None, fleet: str = "default") -> bool:
    """Ready by protocol: a client session to ``endpoint`` opens and sees a router's token
    (with ``secrets``: as that fleet's supervisor)."""
    end = time.monotonic() + timeout_s
    net = NetworkConfig(connect=[endpoint], fleet=fleet, secrets=secrets,
                        identity="supervisor" if secrets else None)
    while time.monotonic() < end and proc.poll() is None:
        try:
            fs = FleetSession(net)
        except Exception:  # noqa: BLE001 - zenoh's ZError: nobody listens there yet
            time.sleep(0.05)
            continue
        try:
            if fs.routers(0.5):
                return True
        finally:
            fs.close()
    return False


class RouterProc:
    """``dfcoa-net router`` on a free port: ``--insecure``, or with a fleet's ``secrets``
    (and ``name``, its identity there, for tls/ endpoints and links)."""

    def __init__(self, port: int, extra: list[str] | None = None, secrets: Path | None = None,
                 name: str | None = None, scheme: str = "tcp", fleet: str = "default"):
        self.port = port
        self.endpoint = f"{scheme}/127.0.0.1:{port}"
        self.log = tempfile.TemporaryFile(mode="w+")  # a pipe nobody reads could fill up
        sec = ["--insecure"] if secrets is None else [
            "--secrets", str(secrets), *(["--name", name] if name else [])]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "router", "--listen", self.endpoint,
             *sec, *(extra or [])], stdout=self.log, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "COLUMNS": "200"})
        if not router_ready(self.endpoint, self.proc, secrets=secrets, fleet=fleet):
            stop_process(self.proc, 20.0)
            self.log.seek(0)
            text = self.log.read()[-2000:]
            self.log.close()
            raise RuntimeError(f"router did not start: {text}")

    def stop(self, timeout_s: float = 20.0) -> int:
        try:
            return stop_process(self.proc, timeout_s)
        finally:
            self.log.close()


def run_cli(*args: str, cwd, timeout_s: float = 900) -> subprocess.CompletedProcess:
    """``dfcoa-net ARGS`` as a user runs it, with a timeout."""
    return subprocess.run([sys.executable, "-m", "dfcoa_net.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout_s, check=False)


def ctrl_c_when(proc: subprocess.Popen, ready, settle_s: float,
                timeout_s: float = 180) -> tuple[str, str]:
    """Wait until ``ready`` (a path that exists, or a predicate that holds), let it run
    ``settle_s``, send SIGINT to the process by its pid, and collect its output; it is
    killed if it outlives ``timeout_s``."""
    holds = ready if callable(ready) else ready.exists
    try:
        deadline = time.monotonic() + 180
        while not holds() and time.monotonic() < deadline:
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
    from dfcoa_net.loader import load_scenario, resolve_scenario
    from dfcoa_net.rundir.files import scenario_toml

    sc, _ = load_scenario(resolve_scenario("scenario1"))
    path = Path(tmp_path) / "slow.toml"
    path.write_text(scenario_toml(sc.with_overrides(**{"leader.desired_speed_mps": 0.03,
                                                       "duration_s": 1200.0})))
    return path


def ticking(run_dir: Path) -> bool:
    """The world is ticking: its clock is in the run's recording (the system is asked, not a
    log line)."""
    from dfcoa_net.rundir.mcap_log import read_messages

    mcap = Path(run_dir) / "run.mcap"
    return mcap.exists() and any(kind == "clock" for _t, kind, _s, _p in read_messages(mcap))


def require_netns() -> None:
    """Network namespaces can be made here (root, iproute2), or the test goes no further: in
    CI, which runs as root, their absence is a failure; in a developer's unprivileged
    checkout a skip that says what is missing."""
    import pytest

    from dfcoa_net.ops.netns import missing_privilege

    why = missing_privilege()
    if why and os.environ.get("CI"):
        pytest.fail(f"needs {why}")
    if why:
        pytest.skip(f"needs {why} (CI runs it)")
