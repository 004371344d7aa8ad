"""Wheel odometry: exact without noise, drifting with the configured encoder noise."""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import OdometryConfig, RobotConfig
from dfcoa_net.geometry import wrap_angle
from dfcoa_net.world.kinematics import drive
from dfcoa_net.world.odometry import WheelOdometry

ROBOT = RobotConfig()
DT = 0.1


def run(odom_cfg: OdometryConfig, n_robots: int, n_ticks: int, seed: int):
    """Drive n robots with varying commands; return (truth, odometry, reported wheel speeds)."""
    cmd_rng = np.random.default_rng(100)
    rng = np.random.default_rng(seed)
    truth = np.zeros((n_robots, 3))
    odo = WheelOdometry(ROBOT, odom_cfg, truth)
    for _ in range(n_ticks):
        cmd = np.tile([cmd_rng.uniform(0.0, 0.6), cmd_rng.uniform(-1.0, 1.0)], (n_robots, 1))
        truth, _, wheels = drive(truth, cmd, ROBOT, DT)
        odo.update(wheels, DT, rng)
    return truth, odo, wheels


def test_noise_free_odometry_equals_truth() -> None:
    truth, odo, wheels = run(OdometryConfig(wheel_noise_frac=0.0, wheel_noise_abs_rad=0.0), 3,
                             200, seed=1)
    assert np.allclose(odo.poses[:, :2], truth[:, :2], atol=1e-9)
    assert np.allclose(wrap_angle(odo.poses[:, 2] - truth[:, 2]), 0.0, atol=1e-9)
    assert np.allclose(odo.wheel_speeds_radps, wheels)


def test_drift_grows_with_distance() -> None:
    cfg = OdometryConfig()  # 2 % of each increment + 0.0005 rad
    n = 300  # independent noise realisations of one trajectory
    errs = []
    for ticks in (50, 200):
        truth, odo, _ = run(cfg, n, ticks, seed=2)
        errs.append(np.sqrt(np.mean(np.sum((odo.poses[:, :2] - truth[:, :2]) ** 2, axis=1))))
    assert 0 < errs[0] < errs[1]
    assert errs[1] > 2 * errs[0]  # position drift grows faster than sqrt(t) (heading errors)


def test_heading_drift_matches_encoder_noise_model() -> None:
    cfg = OdometryConfig(wheel_noise_frac=0.02, wheel_noise_abs_rad=0.0005)
    n, ticks = 400, 100
    rng = np.random.default_rng(3)
    wheels = np.full((n, 2), 10.0)  # straight at 0.5 m/s: dphi = 1 rad per wheel and tick
    odo = WheelOdometry(ROBOT, cfg, np.zeros((n, 3)))
    for _ in range(ticks):
        odo.update(wheels, DT, rng)
    sigma_wheel = 0.02 * 1.0 + 0.0005
    sigma_tick = ROBOT.wheel_radius_m / ROBOT.track_width_m * math.sqrt(2) * sigma_wheel
    expect = sigma_tick * math.sqrt(ticks)
    got = np.std(odo.poses[:, 2])
    assert abs(got - expect) < 0.12 * expect
    assert abs(np.mean(odo.poses[:, 2])) < 4 * expect / math.sqrt(n)
    # Reported wheel speeds are the noisy increments over dt.
    assert np.allclose(odo.wheel_speeds_radps.mean(), 10.0, atol=0.05)
    assert 0 < np.std(odo.wheel_speeds_radps) < 2 * sigma_wheel / DT


def test_stopped_robot_reads_zero_when_not_moving() -> None:
    odo = WheelOdometry(ROBOT, OdometryConfig(), np.array([[1.0, 2.0, 0.5], [0.0, 0.0, 0.0]]))
    rng = np.random.default_rng(0)
    odo.update(np.full((2, 2), 5.0), DT, rng, moving=np.array([False, True]))
    assert np.array_equal(odo.poses[0], [1.0, 2.0, 0.5])
    assert np.array_equal(odo.wheel_speeds_radps[0], [0.0, 0.0])
    assert odo.poses[1, 0] > 0
