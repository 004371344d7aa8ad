"""``dfcoa-net soak``: a fleet on patrol for hours, watched and judged (docs/design.md 12).

``soak_scenario`` turns a scenario into a soak's: the leader patrols (the scenario's own
``leader.waypoints``, else its bundled ``leader.patrol``) with ``loop = true``, for the wall
duration asked (times the realtime speed), the restart policy brings crashed processes back,
and ``--chaos`` adds a seeded random fault schedule (``soak.chaos``). ``run_soak`` runs it with
``run_fleet`` (a soak's recorder: segments and line files, nothing per tick), samples every
process into ``resources.csv`` and prints a live line while it runs, then writes
``summary.json``, ``report.md`` and the plots (``soak.report``). Ctrl-C ends the soak and
keeps everything recorded so far.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable

from dfcoa_net.config import FaultConfig, Scenario
from dfcoa_net.net import keys
from dfcoa_net.ops.faults import format_fault, with_faults
from dfcoa_net.ops.request import RunRequest
from dfcoa_net.ops.resources import ResourceLog
from dfcoa_net.ops.supervisor import Supervisor, run_fleet
from dfcoa_net.rundir.files import write_atomic
from dfcoa_net.soak.chaos import chaos_schedule
from dfcoa_net.soak.report import verdict_line, write_report

FOREVER_S = 604_800.0  # the scenario's cap: a week
FOREVER_KEEP_SEGMENTS = 12  # a soak without an end keeps its newest 2 hours of segments


def soak_scenario(sc: Scenario, wall_s: float | None, speed: float = 1.0,
                  chaos: bool = False, faults: list[FaultConfig] = ()) -> Scenario:
    """The soak of ``sc``: a looping patrol for ``wall_s`` (None: until stopped)."""
    points = sc.leader.waypoints or sc.leader.patrol
    if len(points) < 2:
        raise ValueError(f"scenario {sc.name!r} has no patrol: set [leader] waypoints = "
                         "[[x, y], ...] (at least 2) and loop = true")
    changes = {"leader.waypoints": [list(p) for p in points], "leader.loop": True,
               "duration_s": min(FOREVER_S if wall_s is None else wall_s * speed, FOREVER_S),
               "supervisor.restart": "on-failure",
               "supervisor.restart_max": max(sc.supervisor.restart_max, 1000)}
    if wall_s is None and sc.soak.keep_segments is None:
        changes["soak.keep_segments"] = FOREVER_KEEP_SEGMENTS
    if chaos:
        changes["soak.chaos.enabled"] = True
    sc = sc.with_overrides(**changes)
    extra = list(faults)
    if sc.soak.chaos.enabled:
        extra += chaos_schedule(sc.soak.chaos, sc.duration_s, sc.formation.n_agents)
    return with_faults(sc, extra)


class SoakMonitor:
    """Called on every turn of the supervisor: samples resources, keeps the newest control-loop
    p99 (from the fleet's own telemetry) and prints the live line."""

    def __init__(self, req: RunRequest, t0_s: float, echo: Callable[[str], None],
                 live_every_s: float | None = None):
        cfg = req.scenario.soak
        self.req, self.t0_s, self.echo = req, t0_s, echo
        self.resources = ResourceLog(req.run_dir / "resources.csv", cfg.resources_every_s, t0_s)
        self.tty = sys.stdout.isatty()
        self.live_every_s = live_every_s or (10.0 if self.tty else 60.0)
        self.p99_ms: float | None = None
        self._subscribed = False
        self._next_line = time.monotonic() + self.live_every_s

    def _on_hdr(self, _key: str, msg) -> None:
        if msg.metric == "control_loop":  # read off by the world: nothing to decode here
            self.p99_ms = msg.p99_ms

    def __call__(self, sup: Supervisor) -> None:
        if not self._subscribed and sup.shell is not None:
            sup.shell.subscribe("hdr", keys.all_telemetry(sup.shell.fleet, "hdr"), self._on_hdr)
            self._subscribed = True
        procs = [(p.name, p.popen.pid) for p in sup.group.current() if p.popen.poll() is None]
        self.resources.poll(procs)
        if time.monotonic() >= self._next_line:
            self._next_line = time.monotonic() + self.live_every_s
            self.echo(self.line(sup))

    def line(self, sup: Supervisor) -> str:
        elapsed = time.time() - self.t0_s
        laps_file = self.req.run_dir / "laps.csv"
        laps = max(0, len(laps_file.read_text().splitlines()) - 1) if laps_file.exists() else 0
        rss = self.resources.last
        top = max(rss.items(), key=lambda kv: kv[1]) if rss else ("-", 0.0)
        p99 = "-" if self.p99_ms is None else f"{self.p99_ms:.1f} ms"
        return (f"soak {elapsed / 60:6.1f} min | tick {sup.watch.newest_tick()} | laps {laps} | "
                f"control-loop p99 {p99} | RSS {sum(rss.values()):.0f} MB (largest {top[0]} "
                f"{top[1]:.0f} MB) | fault actions {sup.faults.done} "
                f"({len(sup.faults.faults)} faults scheduled)")

    def close(self) -> None:
        self.resources.close()


def run_soak(req: RunRequest, wall_s: float | None, echo: Callable[[str], None] = print,
             plots: bool = True) -> tuple[int, dict]:
    """Run the soak of ``req`` (made by ``soak_scenario``); (exit code, summary)."""
    sc = req.scenario
    t0 = time.time()
    meta = {"started_s": t0, "request": {
        "scenario": sc.name, "agents": sc.formation.n_agents, "seed": sc.seed,
        "mode": req.mode.value, "speed": req.speed, "wall_s": wall_s,
        "patrol": [list(p) for p in sc.leader.waypoints], "chaos": sc.soak.chaos.enabled,
        "faults": [format_fault(f) for f in sc.faults]}}
    write_atomic(req.run_dir / "soak.json", json.dumps(meta, indent=2) + "\n")
    echo(f"soak of {sc.name} with {sc.formation.n_agents} agents "
         + ("until Ctrl-C" if wall_s is None else f"for {wall_s / 60:.1f} min")
         + f", {len(sc.faults)} faults scheduled; writing {req.run_dir}")
    monitor = SoakMonitor(req, t0, echo)
    try:
        res = run_fleet(req, echo, on_poll=monitor)
    finally:
        monitor.close()
        meta["ended_s"] = time.time()
        write_atomic(req.run_dir / "soak.json", json.dumps(meta, indent=2) + "\n")
    summary = write_report(req.run_dir, sc.soak, plots=plots)
    echo(verdict_line(summary))
    for c in summary["verdict"]["criteria"]:
        mark = {True: "pass", False: "FAIL", None: "----"}[c["ok"]]
        echo(f"  {mark}  {c['name']}: {c['text']}")
    if res.rc not in (0, None):
        return res.rc, summary
    return (0 if summary["verdict"]["ok"] else 1), summary
