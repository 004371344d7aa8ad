"""The virtual leader (VL) core: plan once with improved A*, then follow with pure pursuit.

Pure: the leader process (and the in-process engine) call ``VirtualLeader.step`` once per tick.
Paper section 4.1 (improved A*, Eq. 12-13) and 4.5.1 (the VL as reference generator); docs/design.md
section 5 (MATLAB controllerPurePursuit semantics, stop inside ``goal_radius_m``).

``step(tick)`` returns VL(k): the pose at tick k and the twist the VL applies during [k, k+1);
then it integrates that twist exactly (unicycle arc) to the pose of tick k+1.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.geometry import integrate_unicycle, wrap_angle
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import PurePursuit, WorldPlan, plan_world
from dfcoa_net.state import VLState


class PlanningError(RuntimeError):
    """The leader found no path from start to goal."""


def make_plan(scenario: Scenario, grid: OccupancyGrid) -> WorldPlan:
    lc = scenario.leader
    try:
        wp = plan_world(grid, scenario.start, scenario.goal, lc.planner, lc.plan_inflation_m,
                        lc.plan_resolution_m)
    except ValueError as exc:  # start or goal blocked, off the map, or with no free cell near
        raise PlanningError(f"{scenario.name}: {exc} (fields 'start' / 'goal', "
                            f"leader.plan_inflation_m = {lc.plan_inflation_m})") from exc
    if not wp.stats.found or len(wp.waypoints) < 2:
        raise PlanningError(
            f"{scenario.name}: no path from {tuple(scenario.start)} to {tuple(scenario.goal)} "
            f"with plan_inflation_m = {lc.plan_inflation_m}")
    return wp


def initial_heading(scenario: Scenario, waypoints: np.ndarray) -> float:
    if scenario.start_heading_rad is not None:
        return wrap_angle(scenario.start_heading_rad)
    d = waypoints[1] - waypoints[0]
    return math.atan2(d[1], d[0])


class VirtualLeader:
    """The VL's state between ticks: its pose, its pure-pursuit follower and the goal flag."""

    def __init__(self, scenario: Scenario, plan: WorldPlan, pose: np.ndarray | None = None,
                 progress: float = 0.0, goal_reached: bool = False):
        lc = scenario.leader
        self._dt_s = scenario.dt_s
        self._goal_radius_m = lc.goal_radius_m
        self.plan = plan
        self._pursuit = PurePursuit(plan.waypoints, lc.lookahead_m, lc.desired_speed_mps,
                                    lc.max_angular_speed_radps, goal_radius_m=lc.goal_radius_m,
                                    initial_progress=progress)
        if pose is None:
            start = np.asarray(plan.waypoints[0], dtype=float)
            pose = np.array([start[0], start[1], initial_heading(scenario, plan.waypoints)])
        self.pose = np.asarray(pose, dtype=float).copy()
        self.goal_reached = bool(goal_reached)

    @classmethod
    def resume(cls, scenario: Scenario, plan: WorldPlan, last: VLState) -> VirtualLeader:
        """A leader that carries on from another's last published state (a hot standby taking
        over): at tick ``last.tick + 1`` it holds the pose ``last``'s twist led to."""
        pose = integrate_unicycle(last.pose[None, :], last.twist[None, :], scenario.dt_s)[0]
        return cls(scenario, plan, pose, progress=last.progress, goal_reached=last.goal_reached)

    def step(self, tick: int) -> VLState:
        # the plan's last waypoint is the goal itself (plan_world ends exactly on it)
        if not self.goal_reached and self._pursuit.reached(self.pose, self._goal_radius_m):
            self.goal_reached = True
        if self.goal_reached:
            v, w = 0.0, 0.0
        else:
            v, w, _ = self._pursuit.step(self.pose)
        progress = 1.0 if self.goal_reached else float(self._pursuit.progress(self.pose))
        state = VLState(tick=tick, stamp_s=tick * self._dt_s, pose=self.pose.copy(),
                        twist=np.array([v, w]), goal_reached=self.goal_reached, progress=progress)
        self.pose = integrate_unicycle(self.pose[None, :], np.array([[v, w]]), self._dt_s)[0]
        return state
