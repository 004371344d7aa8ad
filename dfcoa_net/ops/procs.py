"""The processes one supervisor started: start each by name, find, stop by its own pid.

Every child is ``python -m dfcoa_net.cli [log options] ROLE ...`` with its standard output and
error in ``RUN_DIR/logs/<name>.log``; it is stopped by its own pid (SIGINT, it closes cleanly;
SIGKILL after a timeout), never by name.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from dfcoa_net.config import LogConfig


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop_process(popen: subprocess.Popen, timeout_s: float = 20.0) -> int | None:
    """Stop one child by its own pid: SIGINT (it closes cleanly), SIGKILL after ``timeout_s``."""
    if popen.poll() is None:
        popen.send_signal(signal.SIGINT)
        try:
            popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            popen.kill()
            popen.wait(timeout=timeout_s)
    return popen.returncode


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    log: Path
    expected_exit: bool = False  # the world ends by itself; the others are stopped
    max_rss_kb: int = 0  # the largest resident set seen while the mission ran
    cpu_s: float = 0.0  # user + system CPU time at the last sample
    args: list[str] = field(default_factory=list)
    faulted: bool = False  # killed by the fault schedule: not a failure
    restarts: int = 0
    started_at: float = field(default_factory=time.monotonic)

    def sample_rss(self) -> None:
        """Peak RSS and CPU time so far, from /proc (the benchmark reports both)."""
        try:
            for line in Path(f"/proc/{self.popen.pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    self.max_rss_kb = max(self.max_rss_kb, int(line.split()[1]))
            # fields after the command name: utime and stime are the 12th and 13th, in ticks
            stat = Path(f"/proc/{self.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()
            self.cpu_s = (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            pass  # gone, or not Linux: RSS and CPU are a report, not a requirement

    def tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return "(no log)"


@dataclass
class ProcessGroup:
    """The processes this supervisor started, each with its log under ``run_dir/logs``."""

    run_dir: Path
    log: LogConfig = LogConfig()
    procs: list[Proc] = field(default_factory=list)

    def start(self, name: str, args: list[str], expected_exit: bool = False,
              nice: int = 0) -> Proc:
        """Start ``dfcoa-net [log options] ARGS`` as ``name``; a second start of one name (a
        restart) appends to its log and replaces it in ``find`` (the old one stays listed in
        ``procs``)."""
        log = self.run_dir / "logs" / f"{name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        again = self.find(name) is not None
        fh = log.open("a" if again else "w")
        if again:
            fh.write(f"--- started again at {time.strftime('%H:%M:%S')} ---\n")
            fh.flush()
        log_opts = ["--log-level", self.log.level, *(["--log-json"] if self.log.json_lines
                                                     else [])]
        # the child arms Linux's parent-death signal against this pid (dfcoa_net.cli)
        env = {**os.environ, "DFCOA_PARENT_PID": str(os.getpid())}
        popen = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", *log_opts, *args],
                                 stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                 env=env)
        fh.close()  # the child holds its own descriptor
        if nice:
            try:  # off the control loop's critical path: let the loop's processes run first
                os.setpriority(os.PRIO_PROCESS, popen.pid, nice)
            except OSError:
                pass
        p = Proc(name, popen, log, expected_exit, args=list(args))
        self.procs.append(p)
        return p

    def find(self, name: str) -> Proc | None:
        """The newest process started as ``name``."""
        return next((p for p in reversed(self.procs) if p.name == name), None)

    def current(self) -> list[Proc]:
        """The newest process of every name."""
        return [p for p in self.procs if self.find(p.name) is p]

    def stop(self, p: Proc, timeout_s: float = 20.0) -> int | None:
        return stop_process(p.popen, timeout_s)

    def stop_all(self, timeout_s: float = 20.0) -> None:
        for p in reversed(self.procs):
            if p.popen.poll() is None:
                p.popen.send_signal(signal.SIGCONT)  # a frozen process cannot stop itself
            self.stop(p, timeout_s)

    def failed(self) -> Proc | None:
        """A current process that exited when it should not have, or with an error."""
        for p in self.current():
            rc = p.popen.poll()
            if rc is not None and not p.faulted and (rc != 0 or not p.expected_exit):
                return p
        return None
