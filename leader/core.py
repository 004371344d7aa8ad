"""The virtual leader (VL) core: plan once with improved A*, then follow with pure pursuit.

Pure: the leader process (and the in-process engine) call ``VirtualLeader.step`` once per tick.
Paper section 4.1 (improved A*, Eq. 12-13) and 4.5.1 (the VL as reference generator); docs/design.md
section 5 (MATLAB controllerPurePursuit semantics, stop inside ``goal_radius_m``).

``step(tick)`` returns VL(k): the pose at tick k and the twist the VL applies during [k, k+1);
then it integrates that twist exactly (unicycle arc) to the pose of tick k+1.

A patrol (``leader.waypoints``, docs/design.md section 12) is planned leg by leg with the same
planner, start -> w1 -> ... -> wn (-> w1 with ``leader.loop``). A looping VL never reaches a
goal: lap 0 is the lead-in from the start to w1 (``Patrol.lead_in``), each later lap one time
round the cycle (``Patrol.cycle``); at the end of one it counts the next lap and goes on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.geometry import integrate_unicycle, wrap_angle
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import PurePursuit, WorldPlan, plan_world
from dfcoa_net.state import VLState


class PlanningError(RuntimeError):
    """The leader found no path from start to goal."""


def _leg(scenario: Scenario, grid: OccupancyGrid, a, b, fields: str) -> WorldPlan:
    """One leg with room for the formation (``plan_inflation_m``), else with the room one
    robot needs (``plan_fallback_inflation_m``): the fleet can squeeze or file through."""
    lc = scenario.leader
    tries = [lc.plan_inflation_m] + ([lc.plan_fallback_inflation_m] if (
        lc.plan_fallback_inflation_m is not None
        and lc.plan_fallback_inflation_m < lc.plan_inflation_m) else [])
    for inflation in tries:
        try:
            wp = plan_world(grid, a, b, lc.planner, inflation, lc.plan_resolution_m)
        except ValueError as exc:  # start or goal blocked, off the map, no free cell near
            if inflation == tries[-1]:
                raise PlanningError(f"{scenario.name}: {exc} (fields {fields}, "
                                    f"leader.plan_inflation_m = {inflation})") from exc
            continue
        if wp.stats.found and len(wp.waypoints) >= 2:
            return wp
    raise PlanningError(
        f"{scenario.name}: no path from {tuple(a)} to {tuple(b)} with plan_inflation_m = "
        f"{' or '.join(f'{t:g}' for t in tries)} (fields {fields})")


@dataclass(frozen=True)
class Patrol:
    """Where a looping plan's cycle begins: ``plan.waypoints[cycle_from:]`` is the cycle
    (from w1 round to w1), the points before it the lead-in from the start."""

    cycle_from: int

    def cycle(self, plan: WorldPlan) -> np.ndarray:
        return plan.waypoints[self.cycle_from:]

    def lead_in(self, plan: WorldPlan) -> np.ndarray:
        return plan.waypoints[:self.cycle_from + 1]

    def path(self, plan: WorldPlan, lap: int) -> np.ndarray:
        return self.lead_in(plan) if lap == 0 else self.cycle(plan)


def make_plan(scenario: Scenario, grid: OccupancyGrid) -> WorldPlan:
    """The VL's path: start -> goal, or a patrol's legs joined (``patrol_of`` finds its
    cycle)."""
    lc = scenario.leader
    if not lc.waypoints:
        return _leg(scenario, grid, scenario.start, scenario.goal, "'start' / 'goal'")
    points = [tuple(scenario.start), *lc.waypoints] + ([lc.waypoints[0]] if lc.loop else [])
    legs = [_leg(scenario, grid, a, b, f"leader.waypoints[{max(i - 1, 0)}..{i}]")
            for i, (a, b) in enumerate(zip(points, points[1:], strict=False))]
    joined = np.concatenate([legs[0].waypoints] + [leg.waypoints[1:] for leg in legs[1:]])
    st = legs[0].stats
    stats = dataclasses.replace(st, path=[c for leg in legs for c in leg.stats.path],
                                length=sum(leg.stats.length for leg in legs),
                                expanded=sum(leg.stats.expanded for leg in legs),
                                seconds=sum(leg.stats.seconds for leg in legs))
    return dataclasses.replace(legs[0], waypoints=joined, stats=stats,
                               goal_cell=legs[-1].goal_cell,
                               length_m=sum(leg.length_m for leg in legs),
                               min_clearance_m=min(leg.min_clearance_m for leg in legs))


def patrol_of(scenario: Scenario, plan: WorldPlan) -> Patrol | None:
    """The cycle of a looping patrol's plan (None: the plan ends at its last point)."""
    lc = scenario.leader
    if not (lc.waypoints and lc.loop):
        return None
    # the lead-in ends exactly on w1 (plan_world ends exactly on its goal)
    w1 = np.asarray(lc.waypoints[0], dtype=float)
    hits = np.flatnonzero(np.all(np.isclose(plan.waypoints, w1), axis=1))
    return Patrol(int(hits[0]) if hits.size else 0)


def initial_heading(scenario: Scenario, waypoints: np.ndarray) -> float:
    if scenario.start_heading_rad is not None:
        return wrap_angle(scenario.start_heading_rad)
    d = waypoints[1] - waypoints[0]
    return math.atan2(d[1], d[0])


class VirtualLeader:
    """The VL's state between ticks: its pose, its pure-pursuit follower and the goal flag."""

    def __init__(self, scenario: Scenario, plan: WorldPlan, pose: np.ndarray | None = None,
                 progress: float = 0.0, goal_reached: bool = False, lap: int = 0,
                 shaper=None):
        lc = scenario.leader
        self.shaper = shaper  # leader.shaper.FormationShaper: the formation's shape, or None
        self.plan = plan
        self.patrol = patrol_of(scenario, plan)
        if self.patrol is not None:  # a patrol's gentle turns (LeaderConfig)
            lc = lc.model_copy(update={"lookahead_m": lc.patrol_lookahead_m,
                                       "max_angular_speed_radps":
                                       lc.patrol_max_angular_speed_radps})
        self._lc = lc
        self._dt_s = scenario.dt_s
        self._goal_radius_m = lc.goal_radius_m
        self.lap = int(lap)
        path = plan.waypoints if self.patrol is None else self.patrol.path(plan, self.lap)
        self._pursuit = self._follow(path, progress)
        if pose is None:
            start = np.asarray(plan.waypoints[0], dtype=float)
            pose = np.array([start[0], start[1], initial_heading(scenario, plan.waypoints)])
        self.pose = np.asarray(pose, dtype=float).copy()
        self.goal_reached = bool(goal_reached)

    @classmethod
    def resume(cls, scenario: Scenario, plan: WorldPlan, last: VLState,
               shaper=None) -> VirtualLeader:
        """A leader that carries on from another's last published state (a hot standby taking
        over): at tick ``last.tick + 1`` it holds the pose ``last``'s twist led to (``shaper``:
        made from ``last``'s shape)."""
        pose = integrate_unicycle(last.pose[None, :], last.twist[None, :], scenario.dt_s)[0]
        return cls(scenario, plan, pose, progress=last.progress, goal_reached=last.goal_reached,
                   lap=last.lap, shaper=shaper)

    def _follow(self, path: np.ndarray, progress: float) -> PurePursuit:
        lc = self._lc
        return PurePursuit(path, lc.lookahead_m, lc.desired_speed_mps,
                           lc.max_angular_speed_radps, goal_radius_m=lc.goal_radius_m,
                           initial_progress=progress)

    def step(self, tick: int, due_s: float = 0.0) -> VLState:
        """VL(tick); ``due_s``: the clock's due time of the tick, carried for latencies."""
        # the plan's last waypoint is the goal itself (plan_world ends exactly on it)
        if self._pursuit.reached(self.pose, self._goal_radius_m) and self.patrol is not None:
            # round the cycle (again): a patrol has no goal
            self.lap += 1
            self._pursuit = self._follow(self.patrol.path(self.plan, self.lap), 0.0)
        if not self.goal_reached and self._pursuit.reached(self.pose, self._goal_radius_m):
            self.goal_reached = True
        if self.goal_reached:
            v, w = 0.0, 0.0
        else:
            v, w, _ = self._pursuit.step(self.pose)
        progress = 1.0 if self.goal_reached else float(self._pursuit.progress(self.pose))
        scale, column = (1.0, 0.0) if self.shaper is None else self.shaper.step(self.pose)
        state = VLState(tick=tick, stamp_s=tick * self._dt_s, pose=self.pose.copy(),
                        twist=np.array([v, w]), goal_reached=self.goal_reached,
                        progress=min(max(progress, 0.0), 1.0), lap=self.lap, due_s=due_s,
                        lateral_scale=scale, column=column)
        self.pose = integrate_unicycle(self.pose[None, :], np.array([[v, w]]), self._dt_s)[0]
        return state
