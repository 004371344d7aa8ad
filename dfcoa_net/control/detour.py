"""The recovery that plans (docs/design.md section 6, "Recovery"): a pinned agent's own way
round what holds it.

The formation law (Eq. 15-28) and the VFH* layer (Algorithm 1) are local. An agent whose slot
lies behind an obstacle is pushed straight at it, and VFH* steers along the obstacle's face
until the cost of turning away from the slot wins again: in dense fields agents stay in such a
pocket while the formation drives on (measured on the bundled map sweep, with the run waiting
for the formation at the goal: 91 of 106 runs succeed without this recovery, 99 with it).

``Detour`` starts when the agent's recovery is due (``controller.recovery_after_s`` held off
its slot without progress, ``recovery = "plan"``). It plans with A* (the leader's planner
settings) on the agent's own map, inflated by ``room_m`` (the agent gives its body and twice
``vfh.body_margin_m``: pure pursuit cuts corners), from the estimate to the slot target, and
gives the point ``detour_lookahead_m`` along that path to steer to; it replans every
``detour_replan_s``, because the slot moves with the VL. It ends when the agent is within
``recovery_error_m`` of its slot or has a straight way to it, when no path exists, or when the
safety layer has held the agent still for ``detour_replan_s`` (a neighbour in the way: let the
law and VFH* sort it out, rather than queue behind it). Only the agent's map and its slot
target go in: no communication, as everywhere in its pipeline.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import ControllerConfig, PlannerConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import PurePursuit, WorldPlanner, snap_to_free


class Detour:
    """One agent's planning recovery: ``start``, then ``carrot`` per tick while ``active``."""

    def __init__(self, grid: OccupancyGrid, room_m: float, ctl: ControllerConfig,
                 planner: PlannerConfig, dt_s: float):
        self._ctl, self._planner_cfg, self._dt_s = ctl, planner, dt_s
        self._planner = WorldPlanner(grid, room_m, None) if ctl.recovery == "plan" else None
        self._snap_m = room_m + 2 * grid.resolution_m
        self._path: PurePursuit | None = None
        self._age_s = 0.0  # since the last plan
        self._held_s = 0.0  # how long the safety layer has held it still meanwhile

    @property
    def active(self) -> bool:
        return self._path is not None

    def start(self, pose: np.ndarray, target_xy: np.ndarray) -> bool:
        """Plan a way to the slot; False when there is none (or nothing to go round)."""
        if self._planner is None or self._straight_free(pose, target_xy):
            return False
        self._held_s = 0.0
        self._plan(pose, target_xy)
        return self.active

    def carrot(self, pose: np.ndarray, target_xy: np.ndarray, v_last_mps: float
               ) -> np.ndarray | None:
        """The point to steer to this tick; None once the detour is over."""
        if self._path is None:
            return None
        ctl = self._ctl
        self._held_s = self._held_s + self._dt_s if abs(v_last_mps) < 1e-3 else 0.0
        near = math.hypot(target_xy[0] - pose[0], target_xy[1] - pose[1]) < ctl.recovery_error_m
        if near or self._held_s >= ctl.detour_replan_s or self._straight_free(pose, target_xy):
            self._path = None
            return None
        self._age_s += self._dt_s
        if self._age_s >= ctl.detour_replan_s:
            self._plan(pose, target_xy)
            if self._path is None:
                return None
        return self._path.step(pose)[2]

    def _plan(self, pose: np.ndarray, target_xy: np.ndarray) -> None:
        # round the map only: planning round the neighbours in sight as well measured worse
        # on the bundled map sweep (97 against 99 of 106 runs), the jams it was for resolve
        # once the held robot hands back to the law
        self._age_s = 0.0
        try:
            plan = self._planner.plan(pose[:2], target_xy, self._planner_cfg, self._snap_m)
        except ValueError:  # the estimate or the slot deep inside an obstacle: nothing to plan
            plan = None
        if plan is None or not plan.found or len(plan.waypoints) < 2:
            self._path = None
            return
        ctl = self._ctl
        self._path = PurePursuit(plan.waypoints, ctl.detour_lookahead_m, ctl.max_speed_mps,
                                 ctl.max_angular_speed_radps)

    def _straight_free(self, pose: np.ndarray, target_xy: np.ndarray) -> bool:
        """The body fits along the segment to the slot. Both ends move to the nearest room
        first: a squeezed slot, or an agent beside a wall, sits inside the inflation."""
        grid = self._planner.planning_grid
        try:
            a, _ = snap_to_free(grid, pose[:2], self._snap_m, "agent")
            b, _ = snap_to_free(grid, target_xy, self._snap_m, "slot")
        except ValueError:
            return True  # nowhere to plan from or to: leave it to the law and VFH*
        return self._planner.cells.visible(a, b)


def steer_to(pose: np.ndarray, point: np.ndarray, ctl: ControllerConfig) -> tuple[float, float]:
    """(v, w) toward ``point``: turn at 2 rad/s per radian of bearing error (limited), drive at
    the law's top speed times cos(error), none while the point is behind."""
    err = math.atan2(point[1] - pose[1], point[0] - pose[0]) - pose[2]
    err = math.atan2(math.sin(err), math.cos(err))
    w = float(np.clip(2.0 * err, -ctl.max_angular_speed_radps, ctl.max_angular_speed_radps))
    return ctl.max_speed_mps * max(math.cos(err), 0.0), w
