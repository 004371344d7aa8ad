"""One resolved request for a networked run: built once at the edge, handed down whole.

``resolve_request`` checks everything a run would refuse (the fleet can start on its slots and
its leader finds a path, the fleet name fits a key expression, the ``--only`` selection names
real roles) before it creates anything on disk, then creates the run directory with the
resolved ``scenario.toml`` that every process of the run reads. The fleet's size and seed are
the scenario's (``formation.n_agents``, ``seed``); the fault schedule and the restart policy are
the scenario's ``faults`` and ``supervisor``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dfcoa_net.config import LogConfig, Mode, Scenario
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys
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

    @property
    def scenario_file(self) -> Path:
        return self.run_dir / "scenario.toml"

    @property
    def selection(self) -> Selection:
        return self.only or Selection.everything(self.scenario.formation.n_agents)


def resolve_request(scenario: Scenario, grid: OccupancyGrid, run_dir: Path, *,
                    mode: Mode = Mode.lockstep, speed: float = 1.0, fleet: str = "default",
                    connect: str | None = None, only: str | None = None,
                    standby: bool = False, log: LogConfig | None = None) -> RunRequest:
    """Validate a run and create its run directory; raises ``StartPoseError``,
    ``PlanningError`` or ``ValueError`` (with a one-line message) before touching the disk."""
    fleet_setup(scenario, grid)  # refuse a bad start or an unreachable goal now
    keys.check_fleet(fleet)
    selection = Selection.parse(only, scenario.formation.n_agents)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(run_dir / "scenario.toml", scenario_toml(scenario))
    return RunRequest(scenario, run_dir, mode, speed, fleet, connect,
                      selection if only else None, standby, log or LogConfig())
