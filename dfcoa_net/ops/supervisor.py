"""``run_fleet``: start a whole fleet as separate OS processes, watch it, stop it cleanly.

The public library call behind ``dfcoa-net up``, ``experiment`` and ``bench up``: give it a
``RunRequest`` (``dfcoa_net.ops.request.resolve_request``), get a ``FleetResult``. It runs in
named phases (docs/design.md section 1), like a lifecycle node:

1. configure: pick the router endpoint and the fault schedule's link proxies, compile the
   kernels once;
2. wait for ready: start the router (unless ``connect`` names one) and the roles beside it
   (recorder, leader, standby, agents, world; with ``connect``, once it answers), each a child
   with its log in ``RUN_DIR/logs/<name>.log``; join with the supervisor's own session; wait
   until every one has declared its token and the world (if here) sends its first clock;
3. run: apply the fault schedule on the world's clock, the restart policy to unexpected deaths,
   sample memory and CPU, until the world exits (the mission ended);
4. drain: leader and agents leave by themselves, the recorder writes the run directory;
5. shut down: every child still running is stopped by its own pid, the session closed.

No phase reads another process's log: readiness is liveliness tokens and the world's clock.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from dfcoa_net.config import Mode, NetworkConfig
from dfcoa_net.fleet import warm_kernels
from dfcoa_net.metrics.verdict import verdict_line
from dfcoa_net.net import keys
from dfcoa_net.net.gate import Horizon
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.ops.commands import role_args
from dfcoa_net.ops.fault_runner import FaultRunner
from dfcoa_net.ops.procs import Proc, ProcessGroup, free_port
from dfcoa_net.ops.request import RunRequest
from dfcoa_net.ops.security import RunSecurity
from dfcoa_net.ops.status import write_fleet_file
from dfcoa_net.rundir.files import EXIT_DISK_FULL, nothing_recorded

# a role's liveliness token (role, id) per process name (a router's is outside the fleet)
_TOKENS = {"recorder": ("recorder", "0"), "leader": ("leader", "primary"),
           "leader-standby": ("leader", "standby"), "world": ("world", "0")}


def token_of(name: str) -> tuple[str, str]:
    return _TOKENS.get(name) or ("agent", name.removeprefix("agent"))


@dataclass
class FleetResult:
    """How the run ended: the exit code, the processes, and when the world's clock was seen."""

    rc: int
    procs: ProcessGroup
    started_at_s: float  # Unix time of the supervisor's start
    first_tick_at_s: float | None = None  # Unix time clock(0) reached the supervisor
    last_tick_at_s: float | None = None
    last_tick: int = -1
    verdict: dict | None = None  # the mission's verdict (metrics.json), where it was recorded


class _Watch:
    """The supervisor's own view of the fleet: tokens seen, the newest clock tick."""

    def __init__(self, n_ticks: int, horizon: int):
        self.n_ticks, self.ahead = n_ticks, Horizon(horizon)
        self.lock = threading.Lock()
        self.alive: set[tuple[str, str]] = set()
        self.tick, self.first_at, self.last_at = -1, None, None

    def on_clock(self, _key: str, clock) -> None:
        with self.lock:
            # past the mission's end, or a jump no world makes: a forged clock
            if self.tick < clock.tick < self.n_ticks and self.ahead.allows(
                    clock.tick, None if self.tick < 0 else self.tick):
                self.tick, self.last_at = clock.tick, time.time()
                self.first_at = self.first_at or self.last_at

    def on_alive(self, role: str, ident: str, up: bool) -> None:
        with self.lock:
            (self.alive.add if up else self.alive.discard)((role, ident))

    def has(self, role: str, ident: str | None = None) -> bool:
        with self.lock:
            return any(r == role and (ident is None or i == ident) for r, i in self.alive)

    def newest_tick(self) -> int:
        with self.lock:
            return self.tick


class Supervisor:
    """One run of one fleet on this host; ``run_fleet`` drives its phases in order."""

    def __init__(self, req: RunRequest, echo: Callable[[str], None] = print,
                 on_poll: Callable[[Supervisor], None] | None = None):
        self.req, self.echo, self.on_poll = req, echo, on_poll
        self.sc = req.scenario
        self.policy = self.sc.supervisor
        self.group = ProcessGroup(req.run_dir, req.log)
        self.shell: ProcessShell | None = None
        self.world: Proc | None = None
        # the secrets every process is handed: the fleet's, or made for this run in configure
        self.security = RunSecurity(req.security)
        self.endpoint = req.connect or f"{self.security.scheme}/127.0.0.1:{free_port()}"
        # a soak's kills are brought back by the restart policy (revive), like a crash
        self.faults = FaultRunner(list(self.sc.faults), self.endpoint, self.sc.dt_s, self.group,
                                  lambda name: self.start(name, resume=True), echo, self.sc.seed,
                                  revive=req.soak)
        net = NetworkConfig(fleet=req.fleet, connect=[self.endpoint])
        lease_s = net.lockstep_lease_s if req.mode == Mode.lockstep else net.lease_s
        self.net = net.model_copy(update={"lease_s": lease_s})
        self.watch = _Watch(self.sc.n_ticks, self.net.tick_horizon)
        # this supervisor's token id: its children leave with it (unique across hosts)
        self.ident = re.sub(r"[^A-Za-z0-9_-]", "-", f"{socket.gethostname()}-{os.getpid()}")[-64:]
        self.result = FleetResult(1, self.group, time.time())
        self.failed = False  # a process died and the policy could not bring it back

    # ------------------------------------------------------------------ processes
    def args_for(self, name: str, resume: bool) -> list[str]:
        endpoint = self.endpoint if name == "router" else self.faults.endpoint_for(name)
        return role_args(name, self.req, endpoint, self.net.lease_s, self.ident, self.security,
                         resume)

    def start(self, name: str, resume: bool = False) -> Proc:
        # the recorder only listens: it yields the CPU to the tick's critical path
        proc = self.group.start(name, self.args_for(name, resume), expected_exit=name != "router",
                                nice=10 if name == "recorder" else 0)
        self.write_fleet_file(running=True)
        return proc

    def write_fleet_file(self, running: bool) -> None:
        """``RUN_DIR/fleet.json`` (``ops.status``): how to reach this fleet while it runs."""
        write_fleet_file(self.req.run_dir, self.req.fleet, self.endpoint, self.security.dir,
                         running, {p.name: p.popen.pid for p in self.group.procs})

    def _check(self) -> int | None:
        """Apply the restart policy to a process that died unexpectedly; 1 when it cannot."""
        bad = self.group.failed()
        if bad is None:
            return None
        if bad.name == "recorder" and bad.popen.returncode == EXIT_DISK_FULL:
            self.echo(f"error: disk full at {self.req.run_dir}: the recording stopped; the "
                      "figures cover what was recorded")
            self.failed = True
            return 1
        if bad.name == "viewer":  # the live view is optional: the mission goes on without it
            self.echo(f"warning: the live view exited with {bad.popen.returncode}\n{bad.tail()}")
            bad.faulted = True
            return None
        # the world is the mission: it is never restarted, its death ends the run
        # a process that ran ``restart_reset_s`` before dying fails for the first time again
        if time.monotonic() - bad.started_at >= self.policy.restart_reset_s:
            bad.restarts = 0
        if bad is not self.world and self.policy.restart == "on-failure" and (
                bad.restarts < self.policy.restart_max):
            was = bad.name
            promoted = self._promote_standby(bad)
            backoff = self.policy.restart_backoff_s * 2 ** bad.restarts
            self.echo(f"warning: {was} (pid {bad.popen.pid}) exited with "
                      f"{bad.popen.returncode}; "
                      + ("the standby took over; " if promoted else "")
                      + f"restarting it{' as the new standby' if promoted else ''} "
                      f"in {backoff:.1f} s")
            bad.faulted = True  # handled
            time.sleep(backoff)
            self.start(bad.name, resume=True).restarts = bad.restarts + 1
            return None
        self.echo(f"error: {bad.name} (pid {bad.popen.pid}) exited with "
                  f"{bad.popen.returncode}\n{bad.tail()}")
        self.failed = True
        return 1

    def _promote_standby(self, bad: Proc) -> bool:
        """The primary leader died with a standby running: the standby takes over (it watches
        the primary's token), so it is the leader now and the restart is the new standby."""
        standby = self.group.find("leader-standby")
        if bad.name == "leader" and standby is not None and standby.popen.poll() is None:
            standby.name, bad.name = "leader", "leader-standby"
            return True
        return False

    def end_mission(self) -> None:
        """Ask the world to end the mission now (its last word, then everyone leaves and the
        recorder keeps everything): SIGINT to its pid."""
        if self.world is not None and self.world.popen.poll() is None:
            self.world.popen.send_signal(signal.SIGINT)

    # ------------------------------------------------------------------ phases
    def configure(self) -> int | None:
        self.security.prepare(self.req.fleet, self.sc.formation.n_agents)
        self.net = self.security.net_for(self.net, "supervisor")
        if self.security.dir is None:
            self.echo("warning: --insecure: no credentials, no access control; any process "
                      f"that reaches {self.endpoint} can read and write every topic")
        if self.req.connect is None:  # what the router this run starts enforces
            self.security.write_router_config(self.req.run_dir, self.req.fleet, self.endpoint)
        # the fork server loads (a first run: compiles) the kernels once for every process
        why = self.group.start_zygote() if self.policy.fork_server else "fork_server = false"
        took = warm_kernels() if why else self.group.zygote.preload_s
        if took > 2.0:
            self.echo(f"compiled the numba kernels in {took:.1f} s (cached from now on)")
        if why and self.policy.fork_server:
            self.echo(f"warning: no fork server ({why}); every process imports on its own")
        return None

    def wait_for_ready(self) -> int | None:
        # with a router of its own the roles start beside it (they dial until it answers): their
        # set-up overlaps its start-up; with another host's, only once it answers
        first = (self._connect, self._start_roles)[::-1 if self.req.connect is None else 1]
        for step in (*first, self._wait_tokens):
            if (rc := step()) is not None:
                return rc
        return None

    def _connect(self) -> int | None:
        """Join the fleet once the router (this run's, started here) accepts us."""
        router = None if self.req.connect else self.group.find("router")
        end = time.monotonic() + self.net.startup_timeout_s
        told = False
        while self.shell is None:
            try:
                shell = ProcessShell("supervisor", self.ident, self.net, signals=False,
                                     retry_s=0).__enter__()
            except Exception:  # noqa: BLE001 - zenoh's ZError: nobody listens there yet
                if router is None and not told:
                    told = True
                    self.echo(f"waiting for the router at {self.endpoint} (up to "
                              f"{self.net.startup_timeout_s:.0f} s)")
                if time.monotonic() > end or (router and router.popen.poll() is not None):
                    self.echo(f"error: no router at {self.endpoint}"
                              + (f"\n{router.tail()}" if router else ""))
                    return 1
                time.sleep(0.05)
                continue
            self.shell = shell
        self.shell.subscribe("clock", keys.clock(self.shell.fleet), self.watch.on_clock)
        self.shell.watch_alive(self.watch.on_alive)
        self.shell.ready()
        events = self.shell.publisher(keys.events(self.shell.fleet))
        self.faults.attach(self.watch.newest_tick, events.put)
        if router is not None and not self._wait(lambda: bool(self.shell.fs.routers(0.2))):
            if not self.failed:
                self.echo(f"error: the router did not declare itself\n{router.tail()}")
            return 1
        return None

    def _start_roles(self) -> int | None:
        sel = self.req.selection
        if self.req.connect is None:
            self.start("router")
        for role in ("recorder", "leader"):
            if role in sel.roles:
                self.start(role)
        if "leader" in sel.roles and self.req.standby:
            self.start("leader-standby")
        for i in sel.agent_ids:
            self.start(f"agent{i}")
        view = self.req.view_port is not None and self.start("viewer")
        self.world = self.start("world") if "world" in sel.roles else None
        self.echo(f"fleet '{self.req.fleet}' via {self.endpoint}: " + ", ".join(
            f"{p.name} (pid {p.popen.pid})" for p in self.group.procs))
        if view:
            self.echo(f"live view: open ws://127.0.0.1:{self.req.view_port} in Foxglove")
        return None

    def waited_for(self) -> list[str]:
        """What the start-up waits for: not the router (of no fleet), nor the live view."""
        return [p.name for p in self.group.current() if p.name not in ("router", "viewer")]

    def _wait_tokens(self) -> int | None:
        """Every process started here has declared its token, and the world (if here) ticks."""
        names = self.waited_for()
        if not self._wait(lambda: all(self.watch.has(*token_of(n)) for n in names) and (
                self.world is None or self.watch.newest_tick() >= 0
                or self.world.popen.poll() is not None)):
            if not self.failed:
                missing = [n for n in names if not self.watch.has(*token_of(n))]
                self.echo(f"error: not ready after {self.net.startup_timeout_s:.0f} s: "
                          + (", ".join(missing) or "no clock from the world"))
            return 1
        return None

    def run(self) -> int | None:
        """Until the world exits (or, on a host without it, every process here has left)."""
        next_sample = 0.0
        while True:
            self.faults.poll()
            if (rc := self._check()) is not None:
                return rc
            if self.world is not None and self.world.popen.poll() is not None:
                return None
            workers = [p for p in self.group.current() if p.name != "router"]
            if self.world is None and all(p.popen.poll() is not None for p in workers):
                return 0
            if time.monotonic() >= next_sample:
                self.group.sample_all()
                next_sample = time.monotonic() + 0.5
            if self.on_poll is not None:
                self.on_poll(self)
            time.sleep(0.02)

    def drain(self) -> int:
        self.faults.release()
        for p in self.group.current():  # leader and agents leave by themselves; wait, insist
            if p.name.startswith(("agent", "leader")):
                try:
                    p.popen.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    self.group.stop(p)
        recorder = self.group.find("recorder")
        if recorder is not None:
            try:
                recorder.popen.wait(timeout=120)
            except subprocess.TimeoutExpired:
                self.group.stop(recorder)
            if recorder.popen.returncode == EXIT_DISK_FULL:
                self.echo(f"error: disk full at {self.req.run_dir}: the recording stopped; "
                          "the figures cover what was recorded")
                return 1
            if recorder.popen.returncode != 0:
                self.echo(f"error: recorder exited with {recorder.popen.returncode}\n"
                          f"{recorder.tail()}")
                return 1
        bad = self.group.failed()
        if bad is not None and bad.name != "router":
            self.echo(f"error: {bad.name} exited with {bad.popen.returncode}\n{bad.tail()}")
            return 1
        return 0 if self.req.soak else self._verdict()  # a soak's verdict is its summary

    def _verdict(self) -> int:
        """The mission's verdict, from the recorder's metrics.json (none on a host without the
        recorder: there the processes' exits are the result)."""
        if self.group.find("recorder") is None:
            return 0
        try:
            v = json.loads((self.req.run_dir / "metrics.json").read_text())["verdict"]
        except (OSError, ValueError, KeyError):
            self.echo("error: the recorder left no metrics.json")
            return 1
        self.result.verdict = v
        self.echo(verdict_line(v))
        return 0 if v["ok"] else 1

    def shut_down(self) -> None:
        self.faults.release()
        if self.shell is not None:  # while the router is still there to say goodbye to
            self.shell.__exit__(None, None, None)
        self.group.stop_all()
        self.faults.close()
        self.security.close()

    def _wait(self, pred, step_s: float = 0.05) -> bool:
        """Poll ``pred`` (and the processes) up to the start-up timeout."""
        end = time.monotonic() + self.net.startup_timeout_s
        while not pred():
            if time.monotonic() > end or self._check() is not None:
                return False
            if self.on_poll is not None:
                self.on_poll(self)
            time.sleep(step_s)
        return True


def run_fleet(req: RunRequest, echo: Callable[[str], None] = print,
              on_poll: Callable[[Supervisor], None] | None = None) -> FleetResult:
    """Run the mission of ``req`` on this host (see the module docstring for the phases);
    ``on_poll(supervisor)`` is called on every turn of the run phase (a soak's monitor)."""
    sup = Supervisor(req, echo, on_poll)
    rc: int | None = None
    try:
        for phase in (sup.configure, sup.wait_for_ready, sup.run):
            rc = phase()
            if rc is not None:
                break
        else:
            rc = sup.drain()
    except KeyboardInterrupt:
        rc = 130
        if req.soak and sup.world is not None:  # keep the soak: end it, drain, report
            echo("interrupted: ending the soak; everything recorded so far is kept "
                 "(Ctrl-C again: stop at once)")
            try:
                sup.end_mission()
                sup.on_poll = None
                if sup.run() is None:
                    sup.drain()
            except KeyboardInterrupt:
                pass
        else:
            echo("interrupted: stopping the fleet")
    finally:
        sup.shut_down()
        if (req.run_dir / "fleet.json").exists():
            sup.write_fleet_file(running=False)
    if rc and nothing_recorded(req.run_dir):
        # a fleet that never started leaves no run directory behind: only its scenario.toml,
        # which this run wrote, was there
        shutil.rmtree(req.run_dir, ignore_errors=True)
        echo(f"nothing was recorded: {req.run_dir} removed")
    res = sup.result
    res.rc = rc
    res.first_tick_at_s, res.last_tick_at_s = sup.watch.first_at, sup.watch.last_at
    res.last_tick = sup.watch.tick
    return res


__all__ = ["FleetResult", "Mode", "RunRequest", "run_fleet"]
