"""``dfcoa-net up``: start a whole fleet as separate OS processes, watch it, stop it cleanly.

Starts a router (the Python Zenoh library in router mode, on a free loopback port), the
recorder, the leader, N agents and the world, each as its own process with its log in
``RUN_DIR/logs/<name>.log``. The world waits for every liveliness token before tick 0 and exits
when the mission ends; the recorder then writes the run directory. Every other process is
stopped by its own pid (SIGINT, then SIGKILL after a timeout). A process that dies unexpectedly
fails the run, naming it with the tail of its log, unless the restart policy
(``SupervisorConfig``: never, or on-failure with a doubling backoff and a cap) starts it again.
The fault schedule (``FaultRunner``) kills, freezes, restarts and cuts processes on purpose:
those deaths are the experiment, not failures. ``--standby`` adds a hot-standby leader.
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
    procs: list[Proc] = field(default_factory=list)

    def start(self, name: str, args: list[str], expected_exit: bool = False,
              nice: int = 0) -> Proc:
        """Start ``dfcoa-net ARGS`` as ``name``; a second start of one name (a restart) appends
        to its log and replaces it in ``find`` (the old one stays listed in ``procs``)."""
        log = self.run_dir / "logs" / f"{name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        again = self.find(name) is not None
        fh = log.open("a" if again else "w")
        if again:
            fh.write(f"--- started again at {time.strftime('%H:%M:%S')} ---\n")
            fh.flush()
        popen = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", *args], stdout=fh,
                                 stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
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


def wait_for_line(log: Path, prefix: str, proc: subprocess.Popen, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if any(line.startswith(prefix) for line in log.read_text().splitlines()):
                return True
        except OSError:
            pass
        if proc.poll() is not None:
            return False
        time.sleep(0.05)
    return False


ROLES = ("world", "leader", "recorder")


def parse_only(text: str | None, n_agents: int) -> tuple[set[str], list[int]]:
    """``--only world,leader,recorder`` / ``--only agents:3,4`` / ``agents:1-4``: the roles and
    agent ids this host starts (default: everything)."""
    if not text:
        return set(ROLES), list(range(1, n_agents + 1))
    roles: set[str] = set()
    ids: list[int] = []
    in_agents = False
    for tok in (t.strip() for t in text.split(",") if t.strip()):
        if tok.startswith("agents:"):
            in_agents, tok = True, tok[len("agents:"):]
        if tok in ROLES:
            roles.add(tok)
            in_agents = False
        elif tok == "agents":
            ids.extend(range(1, n_agents + 1))
        elif in_agents:
            lo, _, hi = tok.partition("-")
            if not (lo.isdigit() and (not hi or hi.isdigit())):
                raise ValueError(f"--only: bad agent id {tok!r}")
            ids.extend(range(int(lo), int(hi or lo) + 1))
        else:
            raise ValueError(f"--only: unknown part {tok!r} (world, leader, recorder, "
                             "agents[:ids])")
    bad = [i for i in ids if not 1 <= i <= n_agents]
    if bad:
        raise ValueError(f"--only: no agent {bad[0]} in a fleet of {n_agents}")
    return roles, sorted(set(ids))


@dataclass
class UpOptions:
    """What ``up`` runs beyond the fleet itself: the fault schedule, the restart policy, a
    hot-standby leader."""

    faults: list = field(default_factory=list)  # FaultConfig
    policy: object = None  # SupervisorConfig
    standby: bool = False
    dt_s: float = 0.1
    seed: int = 0


def warm_kernels(echo=print) -> float:
    """Compile (or load from numba's cache) every kernel once, here, before the fleet starts:
    on a fresh install each process would otherwise compile the same kernels at the same time
    (about 13 s each on two cores) and race the world's start-up timeout. Returns seconds."""
    from dfcoa_net.agent import warmup as agent_warmup
    from dfcoa_net.planning.astar import warmup as planning_warmup
    from dfcoa_net.world.lidar import warmup as lidar_warmup

    t0 = time.monotonic()
    for warm in (planning_warmup, lidar_warmup, agent_warmup):
        warm()
    took = time.monotonic() - t0
    if took > 2.0:
        echo(f"compiled the numba kernels in {took:.1f} s (cached from now on)")
    return took


def run_up(scenario_file: Path, n_agents: int, run_dir: Path, lockstep: bool, speed: float,
           fleet_name: str, echo=print, connect: str | None = None, only: str | None = None,
           mission_timeout_s: float = 3600.0,
           options: UpOptions | None = None) -> tuple[int, ProcessGroup]:
    """Run the mission; returns (exit code, the fleet's processes for the caller's report).

    ``connect``: use that router (another host's, or one already running) instead of starting
    one; ``only``: start just these roles (see ``parse_only``).
    """
    from dfcoa_net.config import NetworkConfig, SupervisorConfig
    from dfcoa_net.run.fault_runner import FaultRunner

    opts = options or UpOptions()
    policy = opts.policy or SupervisorConfig()
    roles, agent_ids = parse_only(only, n_agents)
    fleet = ProcessGroup(run_dir)
    endpoint = connect or f"tcp/127.0.0.1:{free_port()}"
    faults = FaultRunner(opts.faults, NetworkConfig(fleet=fleet_name), endpoint, opts.dt_s,
                         fleet, lambda name: start(name, resume=True), echo, opts.seed)
    mode = ["--mode", "lockstep" if lockstep else "realtime"]
    ckpt_dir = run_dir / "checkpoints"

    def args_for(name: str, resume: bool) -> list[str]:
        common = ["--connect", faults.endpoint_for(name), "--fleet", fleet_name,
                  "--scenario", str(scenario_file), "--agents", str(n_agents), *mode]
        if name == "recorder":
            return ["record", *common, "--out", str(run_dir)]
        if name.startswith("leader"):
            return ["leader", *common, *(["--standby"] if resume or name != "leader" else [])]
        if name == "world":
            return ["world", *common, "--speed", str(speed)]
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        return ["agent", "--id", name[5:], *common,
                "--checkpoint", str(ckpt_dir / f"{name}.json"), *(["--resume"] if resume else [])]

    def start(name: str, resume: bool = False) -> Proc:
        # the recorder only listens: it yields the CPU to the tick's critical path
        return fleet.start(name, args_for(name, resume), expected_exit=True,
                           nice=10 if name == "recorder" else 0)

    try:
        warm_kernels(echo)
        if connect is None:
            router = fleet.start("router", ["router", "--listen", endpoint])
            if not wait_for_line(router.log, "ready", router.popen, 30.0):
                echo(f"error: the router did not start\n{router.tail()}")
                return 1, fleet
        faults.open()
        if "recorder" in roles:
            start("recorder")
        if "leader" in roles:
            start("leader")
            if opts.standby:
                start("leader-standby")
        for i in agent_ids:
            start(f"agent{i}")
        world = start("world") if "world" in roles else None
        echo(f"fleet '{fleet_name}' via {endpoint}: " + ", ".join(
            f"{p.name} (pid {p.popen.pid})" for p in fleet.procs))
        end = time.monotonic() + mission_timeout_s
        next_rss = 0.0
        # the mission ends when the world does (or, on a host without it, when every process
        # here has left after the world went away)
        while time.monotonic() < end:
            faults.poll()
            bad = fleet.failed()
            if bad is not None and bad is not world and policy.restart == "on-failure" and (
                    bad.restarts < policy.restart_max):
                backoff = policy.restart_backoff_s * 2 ** bad.restarts
                echo(f"warning: {bad.name} (pid {bad.popen.pid}) exited with "
                     f"{bad.popen.returncode}; restarting it in {backoff:.1f} s")
                bad.faulted = True  # handled
                time.sleep(backoff)
                start(bad.name, resume=True).restarts = bad.restarts + 1
                continue
            if bad is not None:
                echo(f"error: {bad.name} (pid {bad.popen.pid}) exited with "
                     f"{bad.popen.returncode}\n{bad.tail()}")
                return 1, fleet
            if world is not None and world.popen.poll() is not None:
                break
            workers = [p for p in fleet.current() if p.name != "router"]
            if world is None and all(p.popen.poll() is not None for p in workers):
                return 0, fleet
            if time.monotonic() >= next_rss:
                for p in fleet.current():
                    p.sample_rss()
                next_rss = time.monotonic() + 0.5
            time.sleep(0.02)
        else:
            echo(f"error: the mission did not end within {mission_timeout_s:.0f} s")
            return 1, fleet
        faults.release()
        for p in fleet.current():  # leader and agents leave by themselves; wait, then insist
            if p.name.startswith(("agent", "leader")):
                try:
                    p.popen.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    fleet.stop(p)
        recorder = fleet.find("recorder")
        if recorder is not None:
            try:
                recorder.popen.wait(timeout=120)
            except subprocess.TimeoutExpired:
                fleet.stop(recorder)
            if recorder.popen.returncode != 0:
                echo(f"error: recorder exited with {recorder.popen.returncode}\n"
                     f"{recorder.tail()}")
                return 1, fleet
        bad = fleet.failed()
        if bad is not None and bad.name != "router":
            echo(f"error: {bad.name} exited with {bad.popen.returncode}\n{bad.tail()}")
            return 1, fleet
        return 0, fleet
    except KeyboardInterrupt:
        echo("interrupted: stopping the fleet")
        return 130, fleet
    finally:
        faults.release()
        faults.close_session()  # while the router is still there to say goodbye to
        fleet.stop_all()
        faults.close()
