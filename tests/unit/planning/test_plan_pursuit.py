"""Pure pursuit (MATLAB controllerPurePursuit semantics) in closed loop with a unicycle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dfcoa_net.geometry import wrap_angle, wrap_angle_scalar
from dfcoa_net.planning import PurePursuit

DT_S = 0.05


def _run(pp: PurePursuit, pose, steps: int, goal_radius_m: float):
    pose = np.asarray(pose, dtype=float)
    trace, prog = [pose.copy()], []
    for _ in range(steps):
        if pp.distance_to_goal(pose) < goal_radius_m:
            break
        v, w, _ = pp.step(pose)
        assert abs(w) <= pp.max_angular_speed_radps + 1e-12
        assert v == pp.desired_speed_mps
        pose = pose + DT_S * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
        trace.append(pose.copy())
        prog.append(pp.progress(pose))
    return np.array(trace), np.array(prog)


def test_converges_onto_a_straight_path():
    pp = PurePursuit([[0.0, 0.0], [10.0, 0.0]], lookahead_m=0.8, desired_speed_mps=0.5,
                     max_angular_speed_radps=1.5)
    trace, prog = _run(pp, [0.0, 1.0, 0.3], 2000, goal_radius_m=0.2)
    assert pp.distance_to_goal(trace[-1]) < 0.2
    after = trace[trace[:, 0] > 5.0]
    assert len(after) and np.abs(after[:, 1]).max() < 0.02  # on the line
    assert np.all(np.diff(prog) >= -1e-12) and prog[-1] > 0.95


def test_follows_an_l_shaped_path():
    path = [[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]]
    pp = PurePursuit(path, lookahead_m=0.6, desired_speed_mps=0.4, max_angular_speed_radps=2.0)
    trace, prog = _run(pp, [0.0, -0.3, 0.0], 3000, goal_radius_m=0.2)
    assert pp.distance_to_goal(trace[-1]) < 0.2
    # cross-track error to the L: distance to the nearer leg
    d1 = np.hypot(np.clip(trace[:, 0], 0, 5) - trace[:, 0], trace[:, 1])
    d2 = np.hypot(trace[:, 0] - 5.0, np.clip(trace[:, 1], 0, 5) - trace[:, 1])
    err = np.minimum(d1, d2)
    assert err.max() < 0.45  # the corner is cut by about a look-ahead's worth
    assert err[-len(err) // 4:].max() < 0.05  # and the second leg is tracked tightly
    assert np.all(np.diff(prog) >= -1e-12)


def test_never_jumps_back_or_ahead_on_a_u_turn():
    # The path's end passes right next to its start; the tracker must stay on the first leg.
    path = [[0.0, 0.0], [4.0, 0.0], [4.0, 0.4], [0.0, 0.4]]
    pp = PurePursuit(path, lookahead_m=0.3, desired_speed_mps=0.3, max_angular_speed_radps=2.0)
    assert pp.progress([0.1, 0.2, 0.0]) < 0.05
    v, w, target = pp.step([0.1, 0.2, 0.0])
    assert target[1] == pytest.approx(0.0) and target[0] == pytest.approx(0.4, abs=0.05)
    # far along the path, then pose back near the start: progress does not go back
    for x in np.linspace(0.2, 4.0, 40):
        pp.progress([x, 0.0, 0.0])
    p_far = pp.progress([4.0, 0.2, math.pi / 2])
    assert pp.progress([0.2, 0.0, 0.0]) >= p_far


def test_lookahead_point_and_saturation():
    pp = PurePursuit([[0.0, 0.0], [1.0, 0.0], [1.0, 3.0]], lookahead_m=1.5,
                     desired_speed_mps=1.0, max_angular_speed_radps=0.2)
    v, w, target = pp.step([0.0, 0.0, 0.0])
    np.testing.assert_allclose(target, [1.0, 0.5])  # 1.5 m along the path
    alpha = math.atan2(0.5, 1.0)
    assert 2 * v * math.sin(alpha) / 1.5 > 0.2 and w == pytest.approx(0.2)
    for y in np.linspace(0.0, 2.9, 30):  # the projection advances at most L per call
        _, _, end = pp.step([1.0, y, math.pi / 2])
    np.testing.assert_allclose(end, [1.0, 3.0])  # past the end: the last waypoint


def test_goal_radius_and_initial_progress():
    pp = PurePursuit([[0.0, 0.0], [2.0, 0.0]], 0.5, 0.3, 1.0, goal_radius_m=0.3,
                     initial_progress=0.5)
    assert pp.progress([0.0, 0.0, 0.0]) == pytest.approx(0.5)
    assert pp.step([1.9, 0.0, 0.0])[:2] == (0.0, 0.0)
    single = PurePursuit([[1.0, 1.0]], 0.5, 0.3, 1.0)
    v, w, target = single.step([0.0, 1.0, 0.0])
    assert w == pytest.approx(0.0) and single.progress([0, 0, 0]) == 1.0
    np.testing.assert_allclose(target, [1.0, 1.0])


def test_rejects_bad_arguments():
    with pytest.raises(ValueError, match="waypoints"):
        PurePursuit(np.zeros((0, 2)), 0.5, 0.3, 1.0)
    with pytest.raises(ValueError, match="lookahead_m"):
        PurePursuit([[0, 0], [1, 0]], 0.0, 0.3, 1.0)


def test_wrap_angle_scalar():
    assert wrap_angle_scalar(math.pi) == pytest.approx(math.pi)
    assert wrap_angle_scalar(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle_scalar(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    for a in np.linspace(-20.0, 20.0, 401):
        assert wrap_angle_scalar(float(a)) == pytest.approx(wrap_angle(float(a)), abs=1e-12)
