"""The in-process reference engine: world, leader and N agents stepped in one process.

It runs the lockstep order of docs/design.md section 3 with exactly the step functions the
processes use (``WorldSim``, ``VirtualLeader``, ``AgentCore``), built by ``dfcoa_net.fleet``:
tick k = clock(k) -> VL(k) -> sensors(k) -> cmd(k) from every live agent -> the world integrates
once. The networked lockstep run must reproduce its ``metrics.json`` exactly.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from dfcoa_net.agents.core import AgentCore
from dfcoa_net.config import Scenario
from dfcoa_net.fleet import StopRule, fleet_setup, make_agent, make_world
from dfcoa_net.leader.core import VirtualLeader
from dfcoa_net.leader.shaper import shaper_for
from dfcoa_net.localization import LikelihoodField
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import WorldPlan
from dfcoa_net.recording import Recording
from dfcoa_net.state import MODES, AgentStatus, MissionEnd, TruthFrame, VLState
from dfcoa_net.world.sim import WorldSim


@dataclass
class Fleet:
    scenario: Scenario
    grid: OccupancyGrid
    plan: WorldPlan
    offsets: np.ndarray
    world: WorldSim
    leader: VirtualLeader
    agents: list[AgentCore]


def build_fleet(scenario: Scenario, grid: OccupancyGrid) -> Fleet:
    """The whole fleet of ``scenario`` (its ``formation.n_agents`` and ``seed``) in one process."""
    setup = fleet_setup(scenario, grid)
    field = LikelihoodField(grid, scenario.mcl)
    agents = [make_agent(setup, i + 1, field) for i in range(setup.n_agents)]
    return Fleet(scenario, grid, setup.plan, setup.offsets, make_world(setup),
                 VirtualLeader(scenario, setup.plan,
                               shaper=shaper_for(scenario, grid, setup.plan)), agents)


@dataclass
class Tick:
    vl: VLState
    statuses: dict[int, AgentStatus]
    cmds: np.ndarray  # (N, 2) applied commands (zero for dead robots)
    poses_before: np.ndarray  # (N, 3) truth at the start of the tick
    alive: np.ndarray  # (N,)
    truth: TruthFrame  # after the world integrated


def step_tick(fleet: Fleet, k: int, marks: list[float] | None = None) -> Tick:
    """One lockstep tick (docs/design.md section 3): VL(k), sensors(k), every cmd(k), integrate.

    ``marks``, when given, receives a ``perf_counter`` stamp before and after each phase (the
    tick benchmark's breakdown); the run itself never reads a clock.
    """
    _mark(marks)
    vl = fleet.leader.step(k)
    _mark(marks)
    frames = fleet.world.sense()
    _mark(marks)
    cmds = np.zeros((len(fleet.agents), 2))
    statuses = {}
    for f in frames:
        cmd, st = fleet.agents[f.agent_id - 1].step(f, vl)
        cmds[f.agent_id - 1] = (cmd.v_mps, cmd.w_radps)
        statuses[f.agent_id] = st
    _mark(marks)
    poses_before, alive = fleet.world.poses.copy(), fleet.world.alive.copy()
    truth = fleet.world.step(cmds)
    _mark(marks)
    return Tick(vl, statuses, cmds, poses_before, alive, truth)


def _mark(marks: list[float] | None) -> None:
    if marks is not None:
        marks.append(time.perf_counter())


def run_simulation(
    scenario: Scenario,
    grid: OccupancyGrid,
    progress: Callable[[float, float], None] | None = None,
    fleet: Fleet | None = None,
) -> Recording:
    """Run the scenario to its end (``StopRule``) and return the recording.

    ``fleet`` lets a caller build (and so validate) the fleet before it creates any files.
    """
    fleet = fleet or build_fleet(scenario, grid)
    rec = Recording.empty(scenario, fleet.offsets, fleet.plan, run_mode="simulate")
    stop_rule = StopRule(scenario)
    # Ctrl-C ends the run between ticks: a KeyboardInterrupt raised inside a numba kernel
    # comes out as a SystemError, and half a tick is no state to keep
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set()) if main else None
    try:
        for k in range(scenario.n_ticks):
            if stop.is_set():
                raise KeyboardInterrupt
            t = step_tick(fleet, k)
            rec.append(k * scenario.dt_s, t.poses_before, t.truth.twists, t.alive, t.vl,
                       t.statuses, t.cmds, t.truth.collisions)
            if progress is not None:
                progress((k + 1) * scenario.dt_s, scenario.duration_s)
            if stop_rule.done_after(k, t.vl, t.truth.poses, t.alive):
                break
    except KeyboardInterrupt:
        # Ctrl-C ends the run, not the recording: what was simulated is kept and reported
        rec.interrupted = True
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    # the engine is its own world: its last word, as the world process publishes it
    rec.end = asdict(MissionEnd(rec.ticks - 1, stop_rule.reason, len(rec.collisions), 0))
    return rec.finish(MODES)
