"""What every process derives identically from the scenario (docs/design.md sections 1 and 3).

The plan of the virtual leader, the formation slots, the start poses on them, the seeded random
stream of each role, and the mission's stop rule. The in-process engine and every process shell
build these from the same scenario with these functions, so a networked lockstep run and
``simulate`` start from the same state and end on the same tick: ``world_rng``/``agent_rng``
are the single place that decides the random streams, seeded from (seed, role).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass

import numpy as np

from dfcoa_net.agents.core import AgentCore, warmup
from dfcoa_net.config import Scenario
from dfcoa_net.control.formation import column_offsets, slot_offsets, slot_targets
from dfcoa_net.leader.core import VirtualLeader, make_plan
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import WorldPlan
from dfcoa_net.planning.astar import warmup as planning_warmup
from dfcoa_net.state import VLState
from dfcoa_net.world.lidar import warmup as lidar_warmup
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


@dataclass(frozen=True)
class Setup:
    """What every process derives identically from the scenario: plan, slots, start poses.
    The fleet's size and seed are the scenario's (``formation.n_agents``, ``seed``)."""

    scenario: Scenario
    grid: OccupancyGrid
    plan: WorldPlan
    offsets: np.ndarray
    poses0: np.ndarray

    @property
    def n_agents(self) -> int:
        return self.scenario.formation.n_agents

    @property
    def digest(self) -> str:
        """16 hex digits of the resolved scenario and the map's cells: equal on every host
        that runs the same mission. The map's file path (each host has its own) and the
        file's name and descriptions are left out; the map's cells, resolution and origin
        are in."""
        data = self.scenario.model_dump(mode="json")
        data["map"].pop("path", None)
        for words in ("name", "description", "notes"):  # what a file says of itself
            data.pop(words, None)
        h = hashlib.sha256(json.dumps(data, sort_keys=True).encode())
        h.update(np.ascontiguousarray(self.grid.blocked).tobytes())
        h.update(json.dumps([self.grid.resolution_m, list(self.grid.origin_xy),
                             list(self.grid.blocked.shape)]).encode())
        return h.hexdigest()[:16]

    @property
    def seed(self) -> int:
        return self.scenario.seed


def blocked_starts(scenario: Scenario, grid: OccupancyGrid, poses0: np.ndarray) -> np.ndarray:
    """The 0-based agents whose start pose is inside an obstacle or off the map (the world's
    own contact test)."""
    probe = WorldSim(grid, scenario.robot, scenario.lidar, scenario.odometry, [], poses0,
                     scenario.dt_s, world_rng(scenario.seed))
    return np.flatnonzero(probe.map_clearance_m(poses0[:, :2]) < scenario.robot.body_radius_m)


def fleet_setup(scenario: Scenario, grid: OccupancyGrid) -> Setup:
    """Plan the VL's path and place the agents on their slots; refuse impossible starts."""
    plan = make_plan(scenario, grid)
    offsets = slot_offsets(scenario.formation, scenario.formation.n_agents)
    poses0 = initial_poses(VirtualLeader(scenario, plan).pose, offsets)
    inside = blocked_starts(scenario, grid, poses0)
    if len(inside):
        where = ", ".join(f"agent {i + 1} at ({poses0[i, 0]:.2f}, {poses0[i, 1]:.2f})"
                          for i in inside[:4]) + (
            f" and {len(inside) - 4} more agents" if len(inside) > 4 else "")
        raise StartPoseError(f"{scenario.name}: {where} would start inside an obstacle or "
                             f"outside the map; choose another formation shape, spacing or start")
    return Setup(scenario, grid, plan, offsets, poses0)


def make_world(setup: Setup) -> WorldSim:
    sc = setup.scenario
    return WorldSim(setup.grid, sc.robot, sc.lidar, sc.odometry, list(sc.disturbances),
                    setup.poses0, sc.dt_s, world_rng(setup.seed), sc.obstacles)


def make_agent(setup: Setup, agent_id: int, likelihood_field=None,
               pose: np.ndarray | None = None, cov: np.ndarray | None = None) -> AgentCore:
    """Agent ``agent_id``'s core on its slot (or at ``pose`` with ``cov``, after a restart)."""
    # compile (or load from numba's cache) the pipeline's kernels now, before the agent process
    # declares itself alive, so no tick pays for compilation
    warmup()
    i = agent_id - 1
    column = column_offsets(setup.offsets, setup.scenario.formation.spacing_m)[i]
    return AgentCore(agent_id, setup.scenario, setup.grid, setup.offsets[i],
                     setup.poses0[i] if pose is None else pose,
                     agent_rng(setup.seed, agent_id), likelihood_field=likelihood_field,
                     initial_cov=cov, column_slot=column)


def warm_kernels() -> float:
    """Compile (or load from numba's cache) every kernel of a fleet once, in this process,
    before the fleet starts: on a fresh install each process would otherwise compile the same
    kernels at the same time (about 13 s each on two cores) and race the world's start-up
    timeout. Returns the seconds it took."""
    t0 = time.monotonic()
    for warm in (planning_warmup, lidar_warmup, warmup):
        warm()
    return time.monotonic() - t0


def wall_timeout_s(timeout_s: float, speed: float) -> float:
    """A staleness limit of the scenario (``TimeoutConfig``) as wall time in a realtime run at
    ``speed``: never shorter than the limit itself, nor than the same span of simulated time,
    ``timeout_s / speed``, when the ticks come ``dt / speed`` apart. Measured before: at 0.05x
    (a tick every 2 s) the world counted every agent absent after tick 0 and each agent sent a
    stop between any two ticks, so the fleet never moved."""
    return timeout_s / min(speed, 1.0)


class StopRule:
    """The mission ends ``settle_s`` after it reached the goal, or at the duration cap
    (``n_ticks``): the one rule the engine and the world shell both apply. ``reason`` says
    which ("goal", "duration"; "stopped" until then, e.g. for a run cut short).

    The goal is reached when the VL first reports it; with ``goal_wait_s`` > 0, when the live
    robots' centroid is within the goal radius plus tau_c as well (the formation's own goal,
    as ``time_to_goal_formation_s`` measures it), waiting at most ``goal_wait_s`` after the VL;
    a centroid that leaves that radius again while settling restarts the wait.
    """

    def __init__(self, scenario: Scenario):
        self.n_ticks = scenario.n_ticks
        self._settle_ticks = int(round(scenario.settle_s / scenario.dt_s))
        self._wait_ticks = int(round(scenario.goal_wait_s / scenario.dt_s))
        self._goal = np.asarray(scenario.goal, dtype=float)
        self._radius_m = scenario.leader.goal_radius_m + scenario.metrics.tau_c_m
        self.vl_goal_tick: int | None = None
        self.goal_tick: int | None = None
        self.reason = "stopped"

    def done_after(self, k: int, vl: VLState | None, poses: np.ndarray | None = None,
                   alive: np.ndarray | None = None) -> bool:
        """Whether tick ``k`` (with the VL state it used, and the true ``poses`` of the robots
        ``alive`` after it) was the last one."""
        if vl is not None and vl.goal_reached and self.vl_goal_tick is None:
            self.vl_goal_tick = k
        if self.vl_goal_tick is not None:
            waited = k - self.vl_goal_tick >= self._wait_ticks
            if self.goal_tick is None and (waited or self._formation_in(poses, alive)):
                self.goal_tick = k
            elif self.goal_tick is not None and not waited and not self._formation_in(
                    poses, alive):
                self.goal_tick = None  # it left again while settling: wait on
        if self.goal_tick is not None and k - self.goal_tick >= self._settle_ticks:
            self.reason = "goal"
        elif k + 1 >= self.n_ticks:
            self.reason = "duration"
        return self.reason != "stopped"

    def _formation_in(self, poses: np.ndarray | None, alive: np.ndarray | None) -> bool:
        if poses is None or alive is None or not np.any(alive):
            return False
        centroid = np.asarray(poses)[np.asarray(alive, dtype=bool), :2].mean(axis=0)
        return bool(np.hypot(*(centroid - self._goal)) <= self._radius_m)
