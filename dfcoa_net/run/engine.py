"""The in-process reference engine: world, leader and N agents stepped in one process.

It runs the lockstep order of DESIGN.md section 3 with exactly the step functions the processes
use (``WorldSim``, ``VirtualLeader``, ``AgentCore``): tick k = clock(k) -> VL(k) -> sensors(k) ->
cmd(k) from every live agent -> the world integrates once. The networked lockstep run must
reproduce its ``metrics.json`` exactly, so every random stream is seeded from (seed, role):
``fleet_rngs`` is the single place that decides them.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dfcoa_net.agent import MODES, AgentCore
from dfcoa_net.config import Scenario
from dfcoa_net.control.formation import slot_offsets, slot_targets
from dfcoa_net.leader import VirtualLeader, make_plan
from dfcoa_net.localization import LikelihoodField
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import WorldPlan
from dfcoa_net.run.recording import Recording
from dfcoa_net.state import AgentStatus, TruthFrame, VLState
from dfcoa_net.world.sim import WorldSim


class StartPoseError(ValueError):
    """A formation slot at the start lies inside an obstacle or outside the map."""


def world_rng(seed: int) -> np.random.Generator:
    return np.random.default_rng([seed, 0])


def agent_rng(seed: int, agent_id: int) -> np.random.Generator:
    return np.random.default_rng([seed, agent_id])


def initial_poses(vl_pose: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Agents start on their slots with the VL's heading (paper Eq. 4-5)."""
    xy = slot_targets(vl_pose, offsets)
    return np.column_stack([xy, np.full(len(xy), vl_pose[2])])


@dataclass
class Fleet:
    scenario: Scenario
    grid: OccupancyGrid
    plan: WorldPlan
    offsets: np.ndarray
    world: WorldSim
    leader: VirtualLeader
    agents: list[AgentCore]


@dataclass(frozen=True)
class Setup:
    """What every process derives identically from the scenario: plan, slots, start poses."""

    scenario: Scenario
    grid: OccupancyGrid
    plan: WorldPlan
    offsets: np.ndarray
    poses0: np.ndarray
    seed: int


def fleet_setup(scenario: Scenario, grid: OccupancyGrid, n_agents: int, seed: int) -> Setup:
    """Plan the VL's path and place the N agents on their slots; refuse impossible starts."""
    plan = make_plan(scenario, grid)
    offsets = slot_offsets(scenario.formation, n_agents)
    poses0 = initial_poses(VirtualLeader(scenario, plan).pose, offsets)
    probe = WorldSim(grid, scenario.robot, scenario.lidar, scenario.odometry, [], poses0,
                     scenario.dt_s, world_rng(seed))  # the world's own exact contact test
    clearance = probe.map_clearance_m(poses0[:, :2])
    inside = np.flatnonzero(clearance < scenario.robot.body_radius_m)
    if len(inside):
        where = ", ".join(f"agent {i + 1} at ({poses0[i, 0]:.2f}, {poses0[i, 1]:.2f})"
                          for i in inside)
        raise StartPoseError(f"{scenario.name}: {where} would start inside an obstacle or "
                             f"outside the map; choose another formation shape, spacing or start")
    return Setup(scenario, grid, plan, offsets, poses0, seed)


def make_world(setup: Setup) -> WorldSim:
    sc = setup.scenario
    return WorldSim(setup.grid, sc.robot, sc.lidar, sc.odometry, list(sc.disturbances),
                    setup.poses0, sc.dt_s, world_rng(setup.seed))


def make_agent(setup: Setup, agent_id: int, likelihood_field=None) -> AgentCore:
    from dfcoa_net.agent import warmup

    # compile (or load from numba's cache) the pipeline's kernels now, before the agent process
    # declares itself alive, so no tick pays for compilation
    warmup()
    i = agent_id - 1
    return AgentCore(agent_id, setup.scenario, setup.grid, setup.offsets[i], setup.poses0[i],
                     agent_rng(setup.seed, agent_id), likelihood_field=likelihood_field)


def build_fleet(scenario: Scenario, grid: OccupancyGrid, n_agents: int, seed: int) -> Fleet:
    setup = fleet_setup(scenario, grid, n_agents, seed)
    field = LikelihoodField(grid, scenario.mcl)
    agents = [make_agent(setup, i + 1, field) for i in range(n_agents)]
    return Fleet(scenario, grid, setup.plan, setup.offsets, make_world(setup),
                 VirtualLeader(scenario, setup.plan), agents)


@dataclass
class Tick:
    vl: VLState
    statuses: dict[int, AgentStatus]
    cmds: np.ndarray  # (N, 2) applied commands (zero for dead robots)
    poses_before: np.ndarray  # (N, 3) truth at the start of the tick
    alive: np.ndarray  # (N,)
    truth: TruthFrame  # after the world integrated


def step_tick(fleet: Fleet, k: int, marks: list[float] | None = None) -> Tick:
    """One lockstep tick (DESIGN.md section 3): VL(k) -> sensors(k) -> every cmd(k) -> integrate.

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
    n_agents: int | None = None,
    seed: int | None = None,
    progress: Callable[[float, float], None] | None = None,
    fleet: Fleet | None = None,
) -> Recording:
    """Run the scenario to its end (goal + settle_s, or duration_s) and return the recording.

    ``fleet`` lets a caller build (and so validate) the fleet before it creates any files.
    """
    n = n_agents or scenario.formation.n_agents
    seed = scenario.seed if seed is None else seed
    fleet = fleet or build_fleet(scenario, grid, n, seed)
    rec = Recording.empty(scenario, n, seed, fleet.offsets, fleet.plan, run_mode="simulate")
    settle_ticks = int(round(scenario.settle_s / scenario.dt_s))
    goal_tick: int | None = None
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
            if t.vl.goal_reached and goal_tick is None:
                goal_tick = k
            if goal_tick is not None and k - goal_tick >= settle_ticks:
                break
    except KeyboardInterrupt:
        # Ctrl-C ends the run, not the recording: what was simulated is kept and reported
        rec.interrupted = True
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    return rec.finish(MODES)
