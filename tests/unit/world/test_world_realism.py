"""The realism knobs of the world (docs/design.md section 4): acceleration limits, range noise
that grows with the range, beams without return, odometry's systematic errors and slip. Each is
off by default (the paper's ideal robot and sensors)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dfcoa_net.config import LidarConfig, OdometryConfig, RobotConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.world.lidar import LidarModel
from dfcoa_net.world.odometry import WheelOdometry
from dfcoa_net.world.sim import WorldSim

DT = 0.1
QUIET = OdometryConfig(wheel_noise_frac=0.0, wheel_noise_abs_rad=0.0)


def _sim(robot: RobotConfig) -> WorldSim:
    grid = OccupancyGrid.from_shapes(30.0, 30.0, 0.1)
    return WorldSim(grid, robot, LidarConfig(noise_std_m=0.0), QUIET, [],
                    np.array([[3.0, 15.0, 0.0]]), DT, np.random.default_rng(0))


def test_the_world_limits_acceleration_and_the_ideal_robot_jumps():
    ideal = _sim(RobotConfig())
    ideal.step(np.array([[0.6, 1.0]]))
    assert ideal.twists[0] == pytest.approx([0.6, 1.0])  # at once
    sim = _sim(RobotConfig(max_accel_mps2=1.0, max_angular_accel_radps2=2.0))
    v, w = [], []
    for _ in range(10):
        sim.step(np.array([[0.6, 1.0]]))
        v.append(sim.twists[0, 0])
        w.append(sim.twists[0, 1])
    assert np.diff([0.0, *v]).max() <= 1.0 * DT + 1e-12
    assert v[5] == pytest.approx(0.6) and v[4] == pytest.approx(0.5)  # 0.1 m/s a tick
    assert w[4] == pytest.approx(1.0) and w[3] == pytest.approx(0.8)  # 0.2 rad/s a tick
    for _ in range(3):  # braking is limited too
        sim.step(np.zeros((1, 2)))
    assert sim.twists[0, 0] == pytest.approx(0.3)


def _wall_scans(cfg: LidarConfig, distance_m: float, n: int = 400) -> np.ndarray:
    grid = OccupancyGrid.from_shapes(60.0, 60.0, 0.05, rects=[(2.0 + distance_m, 0.0, 60.0,
                                                              60.0)])
    model = LidarModel(grid, cfg, 0.25)
    rng = np.random.default_rng(1)
    pose = np.array([[2.0, 30.0, 0.0]])
    fwd = int(round(math.pi / (2 * math.pi / cfg.num_beams)))
    return np.array([model.scan(pose, None, rng)[0, fwd] for _ in range(n)])


def test_range_noise_grows_with_the_range():
    cfg = LidarConfig(noise_std_m=0.01, noise_per_m=0.01, range_max_m=30.0)
    near, far = _wall_scans(cfg, 2.0), _wall_scans(cfg, 20.0)
    assert np.std(near) == pytest.approx(0.01 + 0.01 * 2.0, rel=0.2)
    assert np.std(far) == pytest.approx(0.01 + 0.01 * 20.0, rel=0.2)


def test_a_share_of_beams_report_no_return():
    cfg = LidarConfig(noise_std_m=0.0, no_return_prob=0.1, range_max_m=30.0)
    got = _wall_scans(cfg, 5.0, n=2000)
    assert np.mean(np.isinf(got)) == pytest.approx(0.1, abs=0.03)
    assert np.allclose(got[np.isfinite(got)], 5.0, atol=0.01)


def _odometry_after_10_m(cfg: OdometryConfig, robot: RobotConfig) -> np.ndarray:
    odo = WheelOdometry(robot, cfg, np.zeros((1, 3)))
    wheel = 0.5 / robot.wheel_radius_m  # 0.5 m/s on both wheels
    rng = np.random.default_rng(2)
    for _ in range(200):  # 20 s: 10 m straight ahead
        odo.update(np.array([[wheel, wheel]]), DT, rng)
    return odo.poses[0]


def test_odometry_systematic_errors_and_slip():
    robot = RobotConfig()
    assert _odometry_after_10_m(QUIET, robot)[0] == pytest.approx(10.0)
    bigger = QUIET.model_copy(update={"wheel_radius_error_frac": 0.05})
    assert _odometry_after_10_m(bigger, robot)[0] == pytest.approx(10.5)
    slipping = QUIET.model_copy(update={"slip_frac": 0.05})
    # the wheels turned more than the robot moved: the odometry overestimates, by about
    # E|N(0, 0.05)| = 0.05 * sqrt(2 / pi) on each tick
    assert _odometry_after_10_m(slipping, robot)[0] == pytest.approx(
        10.0 * (1 + 0.05 * math.sqrt(2 / math.pi)), rel=0.01)
