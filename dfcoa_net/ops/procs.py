"""The processes one supervisor started: start each by name, find, stop by its own pid.

Every child is ``dfcoa-net [log options] ROLE ...`` with its standard output and error in
``RUN_DIR/logs/<name>.log``: forked from the fork server where one runs (``ops.zygote``), else a
fresh ``python -m dfcoa_net.cli``. It is stopped by its own pid (SIGINT, it closes cleanly;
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

import psutil

from dfcoa_net.config import LogConfig
from dfcoa_net.ops.zygote import ForkedProc, Zygote, ZygoteError


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def stop_process(popen: subprocess.Popen | ForkedProc, timeout_s: float = 20.0) -> int | None:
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
class ProcStats:
    """One process's memory and CPU, as the kernel accounts them (psutil): the peak resident
    set, and every ``full_every``-th sample the peak unique (only this process's pages) and
    proportional (shared pages split among their users) sets: what a process costs where many
    share the fork server's pages. ``cpu_s``: user + system time at the last sample."""

    full_every: int = 10  # smaps_rollup is dearer than statm: every 5 s at the 0.5 s cadence
    max_rss_kb: int = 0
    max_uss_kb: int = 0
    max_pss_kb: int = 0
    cpu_s: float = 0.0
    samples: int = 0
    _ps: psutil.Process | None = field(default=None, repr=False)

    def sample(self, pid: int) -> bool:
        """One sample of ``pid``; False once it is gone (the figures so far are kept)."""
        full = self.samples % self.full_every == 0
        self.samples += 1
        try:
            if self._ps is None:  # one handle per process: psutil checks it is the same one
                self._ps = psutil.Process(pid)
            ps = self._ps
            with ps.oneshot():
                if full:
                    mem = ps.memory_full_info()
                    self.max_uss_kb = max(self.max_uss_kb, mem.uss // 1024)
                    self.max_pss_kb = max(self.max_pss_kb, getattr(mem, "pss", 0) // 1024)
                else:
                    mem = ps.memory_info()
                self.max_rss_kb = max(self.max_rss_kb, mem.rss // 1024)
                cpu = ps.cpu_times()
                self.cpu_s = cpu.user + cpu.system
        except (psutil.Error, OSError):
            return False  # gone: memory and CPU are a report, not a requirement
        return True


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen | ForkedProc
    log: Path
    expected_exit: bool = False  # the world ends by itself; the others are stopped
    stats: ProcStats = field(default_factory=ProcStats)  # sampled while the mission runs
    args: list[str] = field(default_factory=list)
    faulted: bool = False  # killed by the fault schedule: not a failure
    restarts: int = 0
    started_at: float = field(default_factory=time.monotonic)

    def tail(self, lines: int = 15) -> str:
        return log_tail(self.log, lines)


def log_tail(path: Path, lines: int = 15) -> str:
    """The last ``lines`` lines of a process's log, or "(no log)"."""
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


@dataclass
class ProcessGroup:
    """The processes this supervisor started, each with its log under ``run_dir/logs``."""

    run_dir: Path
    log: LogConfig = LogConfig()
    procs: list[Proc] = field(default_factory=list)
    zygote: Zygote | None = None  # the fork server, where the supervisor started one
    forker: Proc | None = None  # the fork server's process, sampled with the others

    def start_zygote(self) -> str | None:
        """Fork every later process from one pre-warmed Python (``ops.zygote``); None when
        started, else why not (the processes then start as fresh interpreters)."""
        try:
            self.zygote = Zygote(self.run_dir / "logs" / "zygote.log", self._env())
        except (ZygoteError, OSError) as exc:
            return str(exc)
        self.forker = Proc("zygote", self.zygote.proc, self.zygote.log)
        return None

    def sample_all(self) -> None:
        """Memory and CPU of every current process and of the fork server."""
        for p in [*self.current(), *([self.forker] if self.forker else [])]:
            p.stats.sample(p.popen.pid)

    def _env(self) -> dict[str, str]:
        # the child arms Linux's parent-death signal against this pid (dfcoa_net.cli)
        return {**os.environ, "DFCOA_PARENT_PID": str(os.getpid())}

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
        popen = None
        if self.zygote is not None:
            fh.close()  # the child appends to it
            try:
                popen = self.zygote.spawn([*log_opts, *args], log, self._env())
            except ZygoteError as exc:  # a fresh interpreter still does the job, slower
                self.zygote = None
                with log.open("a") as note:
                    note.write(f"(fork server gone: {exc}; started as a new interpreter)\n")
                fh = log.open("a")
        if popen is None:
            popen = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", *log_opts, *args],
                                     stdout=fh, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=self._env())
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
        if self.zygote is not None:
            self.zygote.close()
            self.zygote = None

    def failed(self) -> Proc | None:
        """A current process that exited when it should not have, or with an error."""
        for p in self.current():
            rc = p.popen.poll()
            if rc is not None and not p.faulted and (rc != 0 or not p.expected_exit):
                return p
        return None
