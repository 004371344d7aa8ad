"""The agent's control chain, end to end on exact geometry: scan -> neighbours -> slot target
(squeezed where the map has no room, as ``AgentCore`` does) -> formation law -> safety filter,
four agents in the paper's 2 x 2 rectangle meeting a box."""

import math

import numpy as np
import pytest

from dfcoa_net.config import ControllerConfig, FormationConfig, RobotConfig, VfhConfig
from dfcoa_net.control import (
    SafetyFilter,
    detect_neighbours,
    formation_law,
    slot_offsets,
    slot_targets,
)
from dfcoa_net.control.squeeze import squeeze_slot
from dfcoa_net.geometry import integrate_unicycle
from dfcoa_net.maps import OccupancyGrid

W, H = 40.0, 30.0
WALLS = [(0, 0, W, 0.2), (0, H - 0.2, W, H), (0, 0, 0.2, H), (W - 0.2, 0, W, H)]


def _box_gap(p, box):
    cx, cy = np.clip(p[0], box[0], box[2]), np.clip(p[1], box[1], box[3])
    return math.hypot(p[0] - cx, p[1] - cy)


@pytest.mark.parametrize(("profile", "with_box"),
                         [("paper", True), ("tuned", True), ("paper", False)])
def test_rectangle_formation_passes_box(profile, with_box, raycast):
    box = (10.0, 6.5, 11.0, 9.5)  # right across the formation's path (it spans y = 7..9)
    shapes = WALLS + ([box] if with_box else [])
    grid = OccupancyGrid.from_shapes(W, H, 0.05, rects=shapes)
    vfh, robot, ctl = VfhConfig(profile=profile), RobotConfig(), ControllerConfig()
    r = robot.body_radius_m
    off = slot_offsets(FormationConfig())
    vl = np.array([4.0, 8.0, 0.0])
    rng = np.random.default_rng(0)
    poses = np.column_stack([slot_targets(vl, off) + rng.normal(0, 0.3, (4, 2)),
                             rng.uniform(-0.4, 0.4, 4)])
    filters = [SafetyFilter(vfh, robot, ctl) for _ in range(4)]
    modes, err_hist = [], []
    min_inter, min_box = math.inf, math.inf
    for k in range(700):  # the turn ends at tick 380; 32 s to settle
        tw = np.array([0.3, 0.15 if 340 <= k < 380 else 0.0])  # straight, a turn, straight
        cmds = []
        for i in range(4):
            others = [(*poses[j, :2], r) for j in range(4) if j != i]
            ranges, amin, inc = raycast(poses[i], circles=others, boxes=shapes)
            det = detect_neighbours(ranges, amin, inc, poses[i], grid, vfh, r)
            slot = squeeze_slot(off[i], vl, tw, grid, r, FormationConfig())
            law = formation_law(poses[i], vl, tw, slot, ctl)
            out = filters[i].step(poses[i], det.points_map, det.neighbours, det.unknown_points,
                                  law.v, law.w, slot_targets(vl, slot))
            assert abs(out.v) <= ctl.max_speed_mps + 1e-9
            assert abs(out.w) <= ctl.max_angular_speed_radps + 1e-9
            cmds.append((out.v, out.w))
            modes.append(out.mode)
        for i in range(4):
            poses[i] = integrate_unicycle(poses[i], cmds[i], 0.1)
        vl = integrate_unicycle(vl, tw, 0.1)
        err_hist.append(np.linalg.norm(poses[:, :2] - slot_targets(vl, off), axis=1))
        d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)
        min_inter = min(min_inter, d[np.triu_indices(4, 1)].min())
        if with_box:
            min_box = min(min_box, min(_box_gap(p, box) for p in poses))
    err = np.array(err_hist)
    # no contact between robots, with room to spare: a box right across the formation splits it
    # and, with avoidance's gentle turn-rate limit, the pairs pass it ~0.6 m apart centre to centre
    assert min_inter > 2 * r + 0.1
    assert np.all(err[-1] < 0.05)  # formation recovered after the box and the turn
    if with_box:
        assert min_box > r  # no contact with the box
        assert "avoid" in modes
    else:
        assert set(modes[4 * 150 :]) == {"formation"}  # nothing to avoid once formed
        assert np.all(err[200:340].max(axis=0) < 0.05)  # straight: locked on
        assert np.all(err[340:].max(axis=0) < 0.5)  # the turn (0.15 rad/s) is a transient
