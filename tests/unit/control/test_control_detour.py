"""The recovery that plans (``control/detour.py``): a way round on the agent's own map, handed
back once the straight way is free, the slot is near, or the robot is held still."""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import ControllerConfig, PlannerConfig
from dfcoa_net.control.detour import Detour, steer_to
from dfcoa_net.maps import OccupancyGrid

# a 10 x 10 m room with a wall from y = 0 to 7 m at x = 4.5-5.5: the way from (2, 2) to (8, 2)
# goes round its top end
GRID = OccupancyGrid.from_shapes(10.0, 10.0, 0.1, [[4.5, 0.0, 5.5, 7.0]], border_m=0.1)
CTL = ControllerConfig(recovery="plan", recovery_after_s=5.0)


def _detour(**kw) -> Detour:
    return Detour(GRID, 0.45, CTL.model_copy(update=kw), PlannerConfig(), 0.1)


def test_a_slot_behind_a_wall_gets_a_path_round_it():
    d = _detour()
    pose, slot = np.array([2.0, 2.0, 0.0]), np.array([8.0, 2.0])
    assert d.start(pose, slot) and d.active
    carrot = d.carrot(pose, slot, v_last_mps=0.3)
    assert carrot is not None
    assert math.hypot(*(carrot - pose[:2])) <= d._ctl.detour_lookahead_m + 0.05
    assert carrot[1] > pose[1]  # toward the wall's open end, not into the wall
    # driven along the carrots, the robot gets round: every point it passes is off the wall
    for _ in range(400):
        carrot = d.carrot(pose, slot, v_last_mps=0.3)
        if carrot is None:
            break
        v, w = steer_to(pose, carrot, CTL)
        pose = pose + 0.1 * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
        assert GRID.distance_at(pose[None, :2])[0] > 0.3
    assert not d.active and pose[0] > 5.5  # past the wall, handed back to the law


def test_nothing_to_go_round_or_no_way_at_all_starts_nothing():
    assert not _detour().start(np.array([2.0, 8.0, 0.0]), np.array([8.0, 8.0]))  # straight
    closed = OccupancyGrid.from_shapes(10.0, 10.0, 0.1, [[4.5, 0.0, 5.5, 10.0]], border_m=0.1)
    d = Detour(closed, 0.45, CTL, PlannerConfig(), 0.1)
    assert not d.start(np.array([2.0, 2.0, 0.0]), np.array([8.0, 2.0])) and not d.active
    off = Detour(GRID, 0.45, ControllerConfig(), PlannerConfig(), 0.1)  # recovery = "backup"
    assert not off.start(np.array([2.0, 2.0, 0.0]), np.array([8.0, 2.0]))


def test_a_robot_held_still_gives_the_detour_up():
    d = _detour()
    pose, slot = np.array([2.0, 2.0, 0.0]), np.array([8.0, 2.0])
    assert d.start(pose, slot)
    held = [d.carrot(pose, slot, v_last_mps=0.0) for _ in range(12)]
    n = int(round(CTL.detour_replan_s / 0.1))
    assert all(c is not None for c in held[:n - 1]) and held[n] is None and not d.active

