"""Diff-drive kinematics (paper Eq. 1-2): exact arcs, wheel saturation, Eq. 2 round trip."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dfcoa_net.config import RobotConfig
from dfcoa_net.geometry import arc_poses, integrate_unicycle, wrap_angle
from dfcoa_net.world.kinematics import drive, saturate_wheels, twist_to_wheels, wheels_to_twist

ROBOT = RobotConfig()


def euler(pose: np.ndarray, twist: np.ndarray, dt_s: float, n: int) -> np.ndarray:
    """Fine forward-Euler integration of Eq. (1) (first-order reference)."""
    x, y, th = pose
    h = dt_s / n
    for _ in range(n):
        x += twist[0] * np.cos(th) * h
        y += twist[0] * np.sin(th) * h
        th += twist[1] * h
    return np.array([x, y, wrap_angle(th)])


def test_exact_arc_matches_fine_euler() -> None:
    rng = np.random.default_rng(3)
    poses = np.c_[rng.uniform(-5, 5, (6, 2)), rng.uniform(-np.pi, np.pi, 6)]
    twists = np.array([[0.5, 0.0], [0.3, 1.5], [-0.4, -2.0], [0.0, 1.0], [1.2, 1e-9], [0.8, -0.3]])
    dt = 0.5
    exact = integrate_unicycle(poses, twists, dt)
    for p, tw, e in zip(poses, twists, exact, strict=True):
        ref = euler(p, tw, dt, 20000)
        assert np.allclose(e[:2], ref[:2], atol=1e-4)
        assert abs(wrap_angle(e[2] - ref[2])) < 1e-9


def test_straight_line_and_spin_limits() -> None:
    pose = np.array([[1.0, 2.0, 0.3]])
    out = integrate_unicycle(pose, np.array([[2.0, 0.0]]), 0.1)
    assert np.allclose(out[0], [1.0 + 0.2 * np.cos(0.3), 2.0 + 0.2 * np.sin(0.3), 0.3])
    spun = integrate_unicycle(pose, np.array([[0.0, 1.0]]), 0.1)
    assert np.allclose(spun[0], [1.0, 2.0, 0.4])


def test_quarter_circle() -> None:
    # v = 1, omega = 1 for pi/2 seconds from the origin heading +x: ends at (1, 1) heading +y.
    out = integrate_unicycle(np.zeros((1, 3)), np.array([[1.0, 1.0]]), np.pi / 2)
    assert np.allclose(out[0], [1.0, 1.0, np.pi / 2])


def test_single_pose_shapes() -> None:
    pose, tw = np.array([0.5, -1.0, 2.9]), np.array([0.7, 1.3])
    one = integrate_unicycle(pose, tw, 0.4)
    assert one.shape == (3,)
    assert np.array_equal(one, integrate_unicycle(pose[None, :], tw[None, :], 0.4)[0])


@settings(max_examples=50, deadline=None)
@given(v=st.floats(-2, 2), w=st.floats(-3, 3), th=st.floats(-np.pi, np.pi))
def test_arc_poses_match_integrate_unicycle(v: float, w: float, th: float) -> None:
    pose, tw = np.array([0.5, -1.0, th]), np.array([v, w])
    taus = np.linspace(0.0, 2.0, 9)
    arc = arc_poses(pose, tw, taus)
    assert arc.shape == (9, 3)
    ref = np.array([integrate_unicycle(pose[None, :], tw[None, :], t)[0] for t in taus])
    assert np.allclose(arc[:, :2], ref[:, :2], atol=1e-12)
    assert np.allclose(wrap_angle(arc[:, 2] - ref[:, 2]), 0.0, atol=1e-12)
    assert np.allclose(arc[0], [0.5, -1.0, wrap_angle(th)])


@settings(max_examples=50, deadline=None)
@given(
    v=st.floats(-2, 2), w=st.floats(-3, 3), th=st.floats(-np.pi, np.pi), dt=st.floats(0.01, 1.0)
)
def test_two_half_steps_equal_one_step(v: float, w: float, th: float, dt: float) -> None:
    pose = np.array([[0.5, -1.0, th]])
    tw = np.array([[v, w]])
    once = integrate_unicycle(pose, tw, dt)
    twice = integrate_unicycle(integrate_unicycle(pose, tw, dt / 2), tw, dt / 2)
    assert np.allclose(once[0, :2], twice[0, :2], atol=1e-9)
    assert abs(wrap_angle(once[0, 2] - twice[0, 2])) < 1e-9


@settings(max_examples=50, deadline=None)
@given(v=st.floats(-3, 3), w=st.floats(-10, 10))
def test_eq2_round_trip(v: float, w: float) -> None:
    wheels = twist_to_wheels(v, w, ROBOT)
    back = wheels_to_twist(wheels, ROBOT)
    assert np.allclose(back, [v, w], atol=1e-9)


def test_wheel_formula_and_turn_sign() -> None:
    wheels = twist_to_wheels(0.3, 1.0, ROBOT)
    b, r = ROBOT.track_width_m, ROBOT.wheel_radius_m
    assert np.allclose(wheels, [(0.3 - b / 2) / r, (0.3 + b / 2) / r])
    # Right wheel faster -> omega > 0 -> counter-clockwise (left) turn, as Eq. (2) says.
    assert wheels_to_twist(np.array([1.0, 2.0]), ROBOT)[1] > 0


def test_saturation_keeps_turn_ratio() -> None:
    limit = ROBOT.max_wheel_speed_radps
    cmds = np.array([[5.0, 2.0], [-4.0, 9.0], [0.0, 30.0], [3.0, 0.0]])
    raw = twist_to_wheels(cmds[:, 0], cmds[:, 1], ROBOT)
    sat = saturate_wheels(raw, limit)
    assert np.allclose(np.max(np.abs(sat), axis=1), limit)
    # Same direction in wheel space: the common factor keeps phi_R / phi_L and omega / v.
    cross = raw[:, 0] * sat[:, 1] - raw[:, 1] * sat[:, 0]
    assert np.allclose(cross, 0.0, atol=1e-9)
    tw = wheels_to_twist(sat, ROBOT)
    for t_row, c in zip(tw, cmds, strict=True):
        ratios = t_row[c != 0] / c[c != 0]
        assert np.allclose(ratios, ratios[0]) and 0 < ratios[0] < 1


def test_saturation_leaves_feasible_commands_alone() -> None:
    wheels = twist_to_wheels(np.array([0.3, -0.5]), np.array([0.5, 1.0]), ROBOT)
    assert np.array_equal(saturate_wheels(wheels, ROBOT.max_wheel_speed_radps), wheels)
    assert np.array_equal(saturate_wheels(np.zeros((2, 2)), 1.0), np.zeros((2, 2)))


def test_drive_is_vectorised_and_applies_the_limit() -> None:
    poses = np.zeros((3, 3))
    cmds = np.array([[0.3, 0.0], [10.0, 0.0], [0.0, 0.0]])
    new, applied, wheels = drive(poses, cmds, ROBOT, 0.1)
    v_max = ROBOT.max_wheel_speed_radps * ROBOT.wheel_radius_m
    assert new.shape == (3, 3) and applied.shape == (3, 2) and wheels.shape == (3, 2)
    assert np.allclose(applied[:, 0], [0.3, v_max, 0.0])
    assert np.allclose(new[:, 0], [0.03, v_max * 0.1, 0.0])
