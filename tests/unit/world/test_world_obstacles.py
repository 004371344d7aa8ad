"""Obstacles in the world and in no map (world.obstacles): their walk, the LiDAR sees them,
a robot that drives into one is refused, and one never walks into a robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dfcoa_net.config import LidarConfig, ObstacleConfig, OdometryConfig, RobotConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.world.obstacles import Obstacles
from dfcoa_net.world.sim import WorldSim

DT = 0.1
FAR = np.array([[100.0, 100.0]])  # no robot anywhere near


def _walk(obs: Obstacles, seconds: float) -> np.ndarray:
    """Walk ``seconds`` more, on one clock across calls."""
    t0 = getattr(obs, "_test_clock", 0)
    for k in range(t0, t0 + int(round(seconds / DT))):
        obs.advance(k * DT, DT, FAR, 0.25)
    obs._test_clock = t0 + int(round(seconds / DT))
    return obs.centres[0].copy()


def test_a_walker_bounces_or_loops_along_its_waypoints_from_its_start_time():
    line = [(0.0, 0.0), (4.0, 0.0)]
    bounce = Obstacles([ObstacleConfig(waypoints=line, speed_mps=1.0, start_s=1.0)])
    assert _walk(bounce, 1.0) == pytest.approx([0.0, 0.0])  # waits for its start
    assert _walk(bounce, 3.0) == pytest.approx([3.0, 0.0])
    assert _walk(bounce, 2.0) == pytest.approx([3.0, 0.0])  # 4 m and back 1 m
    square = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
    loop = Obstacles([ObstacleConfig(waypoints=square, speed_mps=1.0, path="loop")])
    assert _walk(loop, 7.0) == pytest.approx([0.0, 1.0])  # 7 m round the 8 m square
    still = Obstacles([ObstacleConfig(waypoints=[(5.0, 5.0)])])
    assert _walk(still, 10.0) == pytest.approx([5.0, 5.0])


def _sim(obstacles, poses, lidar=None) -> WorldSim:
    grid = OccupancyGrid.from_shapes(20.0, 20.0, 0.1)
    return WorldSim(grid, RobotConfig(), lidar or LidarConfig(noise_std_m=0.0),
                    OdometryConfig(wheel_noise_frac=0.0, wheel_noise_abs_rad=0.0), [],
                    np.asarray(poses, dtype=float), DT, np.random.default_rng(0), obstacles)


def test_the_lidar_sees_an_obstacle_that_no_map_has():
    sim = _sim([ObstacleConfig(radius_m=0.3, waypoints=[(8.0, 5.0)])], [[3.0, 5.0, 0.0]])
    (frame,) = sim.sense()
    fwd = int(round(math.pi / frame.angle_increment_rad))  # the beam straight ahead
    assert frame.ranges_m[fwd] == pytest.approx(5.0 - 0.3, abs=1e-4)
    assert not sim.grid.is_blocked_world(np.array([[8.0, 5.0]]))[0]  # in no map


def test_a_robot_driving_into_an_obstacle_is_refused_and_counted():
    sim = _sim([ObstacleConfig(radius_m=0.3, waypoints=[(4.0, 5.0)])], [[3.0, 5.0, 0.0]])
    kinds = []
    for _ in range(20):
        kinds += [k for _i, k in sim.step(np.array([[0.5, 0.0]])).collisions]
    assert kinds and set(kinds) == {"obstacle"} and sim.collision_counts["obstacle"] == len(kinds)
    assert np.hypot(*(sim.poses[0, :2] - [4.0, 5.0])) >= 0.55 - 1e-9  # never inside it


def test_a_walker_waits_for_a_robot_in_its_way():
    # the walker's line crosses a robot that stands still on it
    sim = _sim([ObstacleConfig(radius_m=0.3, waypoints=[(2.0, 5.0), (8.0, 5.0)],
                               speed_mps=0.5)], [[5.0, 5.0, 0.0]])
    for _ in range(100):
        sim.step(np.zeros((1, 2)))
    gap = np.hypot(*(sim.obstacles.centres[0] - sim.poses[0, :2]))
    assert gap >= 0.55 - 0.5 * DT and sim.obstacles.centres[0, 0] < 5.0
    assert sim.collision_count == 0
