"""One resolved request for a networked run: built once at the edge, handed down whole.

``resolve_request`` checks everything a run would refuse (the fleet can start on its slots and
its leader finds a path, the fleet name fits a key expression, the ``--only`` selection names
real roles) before it creates anything on disk, then creates the run directory with the
resolved ``scenario.toml`` that every process of the run reads. The fleet's size and seed are
the scenario's (``formation.n_agents``, ``seed``); the fault schedule and the restart policy are
the scenario's ``faults`` and ``supervisor``.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from dfcoa_net.config import LogConfig, Mode, Scenario, check_endpoint
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys
from dfcoa_net.ops.faults import FaultTimeline, format_fault
from dfcoa_net.rundir.files import scenario_toml, write_atomic

ROLES = ("world", "leader", "recorder")


@dataclass(frozen=True)
class Selection:
    """What this host starts (``--only``): some of ``ROLES`` and some agent ids."""

    roles: frozenset[str]
    agent_ids: tuple[int, ...]

    @classmethod
    def everything(cls, n_agents: int) -> Selection:
        return cls(frozenset(ROLES), tuple(range(1, n_agents + 1)))

    @classmethod
    def parse(cls, text: str | None, n_agents: int) -> Selection:
        """``world,leader,recorder`` / ``agents:3,4`` / ``agents:1-4`` (None: everything)."""
        if not text:
            return cls.everything(n_agents)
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
        return cls(frozenset(roles), tuple(sorted(set(ids))))


@dataclass(frozen=True)
class Security:
    """How the fleet is secured (docs/design.md section 13): by default a private secrets
    directory made for this run (credentials per process, the router's access control);
    ``secrets``: the fleet's own (``dfcoa-net secrets init``, several hosts); ``tls``: every
    link of this host over mutual TLS; ``insecure``: none of it; ``zenoh_config``: an
    operator's Zenoh settings over the generated ones."""

    insecure: bool = False
    secrets: Path | None = None
    tls: bool = False
    zenoh_config: Path | None = None


def _check_security(sec: Security | None, fleet: str, n_agents: int,
                    connect: str | None) -> None:
    from dfcoa_net.net.secrets import FleetSecrets
    from dfcoa_net.net.session import operator_settings

    sec = sec or Security()
    if sec.insecure and (sec.secrets is not None or sec.tls):
        raise ValueError("--insecure: cannot go with --secrets or --tls")
    if connect is not None and not sec.insecure and sec.secrets is None:
        raise ValueError(f"--connect {connect}: a fleet's router checks credentials: give the "
                         "fleet's --secrets DIR (dfcoa-net secrets init), or --insecure")
    if sec.tls and connect is not None:
        raise ValueError("--tls: applies to the router up starts; with --connect, give a tls/ "
                         "endpoint")
    if sec.secrets is not None:
        FleetSecrets.load(sec.secrets).check(fleet, n_agents)
    if sec.zenoh_config is not None:
        operator_settings(sec.zenoh_config)


@dataclass(frozen=True)
class RunRequest:
    """Everything ``run_fleet`` needs; ``scenario_file`` is ``run_dir/scenario.toml``."""

    scenario: Scenario
    run_dir: Path
    mode: Mode = Mode.lockstep
    speed: float = 1.0
    fleet: str = "default"
    connect: str | None = None  # another router to use (None: start one on a free port)
    only: Selection | None = None  # None: everything
    standby: bool = False
    log: LogConfig = field(default_factory=LogConfig)
    soak: bool = False  # a soak (docs/design.md section 12): segmented, bounded recording
    security: Security = field(default_factory=Security)
    view_port: int | None = None  # a live view (``dfcoa-net view``) on this port, or none

    @property
    def scenario_file(self) -> Path:
        return self.run_dir / "scenario.toml"

    @property
    def selection(self) -> Selection:
        return self.only or Selection.everything(self.scenario.formation.n_agents)


def resolve_request(scenario: Scenario, grid: OccupancyGrid, run_dir: Path, *,
                    mode: Mode = Mode.lockstep, speed: float = 1.0, fleet: str = "default",
                    connect: str | None = None, only: str | None = None,
                    standby: bool = False, log: LogConfig | None = None,
                    force: bool = False, soak: bool = False,
                    security: Security | None = None, view_port: int | None = None) -> RunRequest:
    """Validate a run and create its run directory; raises ``StartPoseError``,
    ``PlanningError`` or ``ValueError`` (with a one-line message) before touching the disk.
    ``force``: start a fleet even where this machine's memory looks too small for it."""
    # what this machine cannot hold is refused first, before any planning
    sel = Selection.parse(only, scenario.formation.n_agents)
    n_procs = len(sel.agent_ids) + len(sel.roles) + (1 if connect is None else 0) + (
        1 if standby else 0)
    need_mb = n_procs * scenario.supervisor.memory_per_process_mb
    have_mb = available_memory_mb()
    if not force and have_mb is not None and need_mb > have_mb:
        raise ValueError(f"{n_procs} processes need about {need_mb / 1024:.1f} GB and this "
                         f"machine has {have_mb / 1024:.1f} GB available (supervisor."
                         "memory_per_process_mb); use fewer agents, or --force")
    fleet_setup(scenario, grid)  # refuse a bad start or an unreachable goal now
    keys.check_fleet(fleet)
    if not (math.isfinite(speed) and 0.01 <= speed <= 1000):
        raise ValueError(f"--speed {speed}: a realtime speed-up in [0.01, 1000]")
    late = [f for f in scenario.faults if f.at_s >= scenario.duration_s]
    if late and not soak:
        raise ValueError(f"fault {format_fault(late[0])}: at {late[0].at_s:g} s, after the run's "
                         f"end (duration_s = {scenario.duration_s:g} s)")
    if connect is not None:
        try:
            check_endpoint(connect)
        except ValueError as exc:
            raise ValueError(f"--connect: {exc}") from None
    if connect is not None and FaultTimeline.link_targets(list(scenario.faults)) and (
            not connect.startswith(("tcp/", "tls/"))):
        raise ValueError(f"--connect {connect}: link faults (delay, partition, reset) need a "
                         "tcp/ or tls/HOST:PORT router endpoint")
    _check_security(security, fleet, scenario.formation.n_agents, connect)
    _check_run_dir(run_dir, disk_needed_mb(scenario, soak))
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        write_atomic(run_dir / "scenario.toml", scenario_toml(scenario))
    except OSError as exc:
        raise ValueError(f"--out {run_dir}: {exc.strerror}") from exc
    return RunRequest(scenario, run_dir, mode, speed, fleet, connect,
                      sel if only else None, standby, log or LogConfig(), soak,
                      security or Security(), view_port)


def available_memory_mb() -> float | None:
    """MemAvailable of /proc/meminfo (None where there is none: not Linux)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def disk_needed_mb(scenario: Scenario, soak: bool = False) -> float:
    """What a run of ``scenario`` writes, estimated: run.mcap holds per tick every agent's
    sensors (4 bytes a beam plus about 1.1 kB of the other messages and MCAP records), and
    about 0.5 kB for clock, VL and truth (scenario 1, 4 agents, 360 beams: 9.7 kB a tick
    measured, 10.7 kB estimated); plus 10 MB for the arrays, plots and logs, and the reserve."""
    sc = scenario
    per_tick = sc.formation.n_agents * (4 * sc.lidar.num_beams + 1100) + 500
    mcap_mb = sc.n_ticks * per_tick / 1e6
    if soak and sc.soak.keep_segments is not None:  # a soak keeps its newest segments only
        mcap_mb = min(mcap_mb, (sc.soak.keep_segments + 1) * sc.soak.segment_mb)
    return mcap_mb + 10.0 + sc.supervisor.disk_reserve_mb


def _check_run_dir(run_dir: Path, need_mb: float) -> None:
    """The run directory can be made, is a directory, is writable and has room (one-line
    ``ValueError`` otherwise); nothing is created here."""
    probe = run_dir
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe == run_dir and not run_dir.is_dir():
        raise ValueError(f"--out {run_dir}: exists and is not a directory")
    if probe != run_dir and not probe.is_dir():
        raise ValueError(f"--out {run_dir}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"--out {run_dir}: {probe} is not writable")
    try:
        free_mb = shutil.disk_usage(probe).free / 1e6
    except OSError as exc:
        raise ValueError(f"--out {run_dir}: cannot see its filesystem ({exc.strerror})") from exc
    if free_mb < need_mb:
        raise ValueError(f"--out {run_dir}: {free_mb:.1f} MB free at {probe}, the run needs "
                         f"about {need_mb:.0f} MB")
