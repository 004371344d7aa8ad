"""WorldSim: ticks and frames, collisions refused and counted, disturbances, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dfcoa_net.config import DisturbanceConfig, LidarConfig, OdometryConfig, RobotConfig
from dfcoa_net.geometry import integrate_unicycle
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.world.sim import WorldSim

ROBOT = RobotConfig()  # body radius 0.25 m
R = ROBOT.body_radius_m
DT = 0.1
QUIET_ODOM = OdometryConfig(wheel_noise_frac=0.0, wheel_noise_abs_rad=0.0)


def make_sim(poses, rects=(), disturbances=(), seed=0, lidar=None, odom=QUIET_ODOM, size=20.0):
    grid = OccupancyGrid.from_shapes(size, size, 0.1, rects=list(rects))
    return WorldSim(grid, ROBOT, lidar or LidarConfig(noise_std_m=0.0), odom, list(disturbances),
                    np.asarray(poses, dtype=float), DT, np.random.default_rng(seed))


def test_free_motion_has_no_collisions_and_follows_the_arc() -> None:
    start = np.array([[3.0, 3.0, 0.0], [3.0, 6.0, 0.5], [8.0, 8.0, -1.0], [12.0, 4.0, 2.0]])
    sim = make_sim(start)
    cmds = np.array([[0.3, 0.0], [0.2, 0.3], [0.4, -0.2], [0.0, 1.0]])
    expect = start.copy()
    for k in range(30):
        frame = sim.step(cmds)
        expect = integrate_unicycle(expect, cmds, DT)
        assert frame.tick == k and frame.collisions == []
    assert sim.collision_count == 0 and sim.tick == 30
    assert sim.time_s == pytest.approx(3.0)
    assert np.allclose(sim.poses, expect)
    assert np.allclose(sim.twists, cmds)


def test_sense_frames_ids_stamps_and_truth_timing() -> None:
    sim = make_sim([[3.0, 3.0, 0.0], [6.0, 3.0, 0.0], [9.0, 3.0, 0.0]])
    frames = sim.sense()
    assert [f.agent_id for f in frames] == [1, 2, 3]
    assert all(f.tick == 0 and f.stamp_s == 0.0 for f in frames)
    assert frames[0].ranges_m.dtype == np.float32 and frames[0].ranges_m.shape == (360,)
    assert np.allclose(frames[0].beam_angles()[180], 0.0)
    assert sim.sense() is frames  # one scan per tick, however often it is asked for
    truth = sim.step(np.zeros((3, 2)))
    assert truth.tick == 0 and truth.stamp_s == pytest.approx(DT)
    assert sim.sense()[0].tick == 1
    sim.set_alive(1, False)
    assert [f.agent_id for f in sim.sense()] == [1, 3]


def test_driving_into_a_wall_is_refused_and_counted() -> None:
    # Wall face at x = 5.0; the robot starts 1 m in front of it.
    sim = make_sim([[4.0 - R, 10.0, 0.0]], rects=[(5.0, 0.0, 6.0, 20.0)])
    events = []
    for _ in range(40):
        frame = sim.step(np.array([[0.5, 0.0]]))
        events += frame.collisions
    assert events and all(e == (0, "map") for e in events)
    assert sim.collision_count == len(events) == sim.collision_counts["map"]
    x = sim.poses[0, 0]
    assert 5.0 - R - 0.05 <= x < 5.0 - R  # stopped within one tick of contact, not in it
    assert sim.map_clearance_m(sim.poses[:, :2])[0] >= R
    assert np.array_equal(sim.twists, [[0.0, 0.0]])
    assert sim.sense()[0].wheel_speeds_radps.tolist() == [0.0, 0.0]


def test_two_robots_head_on_are_refused() -> None:
    sim = make_sim([[8.0, 10.0, 0.0], [10.0, 10.0, math.pi]])
    kinds = []
    for _ in range(30):
        frame = sim.step(np.array([[0.4, 0.0], [0.4, 0.0]]))
        kinds += frame.collisions
        assert np.linalg.norm(sim.poses[0, :2] - sim.poses[1, :2]) >= 2 * R
    assert {i for i, _ in kinds} == {0, 1} and {k for _, k in kinds} == {"robot"}
    assert sim.collision_counts["robot"] == len(kinds) == sim.collision_count
    assert np.linalg.norm(sim.poses[0, :2] - sim.poses[1, :2]) < 2 * R + 0.1


def test_dead_robot_stays_put_and_is_an_obstacle() -> None:
    sim = make_sim([[8.0, 10.0, 0.0], [9.0, 10.0, 0.0]])
    sim.set_alive(1, False)
    before = sim.poses[1].copy()
    frames = sim.sense()
    assert [f.agent_id for f in frames] == [1]
    assert frames[0].ranges_m[180] == pytest.approx(1.0 - R, abs=1e-5)
    events = []
    for _ in range(20):
        events += sim.step(np.array([[0.4, 0.0], [0.4, 0.0]])).collisions
    assert np.array_equal(sim.poses[1], before)
    assert not sim.alive[1] and np.array_equal(sim.twists[1], [0.0, 0.0])
    assert events and set(events) == {(0, "robot")}


def test_backing_out_of_contact_is_allowed() -> None:
    sim = make_sim([[5.0 - 0.2, 10.0, 0.0]], rects=[(5.0, 0.0, 6.0, 20.0)])  # overlapping
    frame = sim.step(np.array([[0.0, 1.0]]))  # turning on the spot changes no overlap
    assert frame.collisions == [] and sim.poses[0, 2] == pytest.approx(0.1)
    sim.step(np.array([[0.0, -1.0]]))
    frame = sim.step(np.array([[-0.3, 0.0]]))
    assert frame.collisions == [] and sim.poses[0, 0] < 4.8
    frame = sim.step(np.array([[0.5, 0.0]]))  # but not deeper in
    assert frame.collisions == [(0, "map")]


def test_map_clearance_is_exact() -> None:
    sim = make_sim([[1.0, 1.0, 0.0]], rects=[(5.0, 5.0, 6.0, 6.0)])
    pts = np.array([[4.8, 5.5], [5.5, 4.9], [4.9, 4.9], [5.5, 5.5], [10.0, 10.0], [-1.0, 3.0]])
    clear = sim.map_clearance_m(pts)
    assert clear[:4] == pytest.approx([0.2, 0.1, math.hypot(0.1, 0.1), 0.0], abs=1e-9)
    assert clear[4] >= R and clear[5] == 0.0  # far from everything; outside the map


def test_constant_disturbance_acts_only_inside_its_window() -> None:
    dist = DisturbanceConfig(agent=2, t_start_s=0.5, t_end_s=1.0, v_mps=0.2)
    sim = make_sim([[3.0, 3.0, 0.0], [3.0, 8.0, 0.0]], disturbances=[dist])
    moved = []
    for _ in range(15):
        frame = sim.step(np.zeros((2, 2)))
        moved.append(frame.twists[1, 0])
    # ticks at t = 0.5, 0.6, ..., 0.9 are inside [0.5, 1.0): five ticks at 0.2 m/s
    assert np.allclose(moved, [0.0] * 5 + [0.2] * 5 + [0.0] * 5)
    assert sim.poses[1, 0] == pytest.approx(3.1)
    assert np.array_equal(sim.poses[0], [3.0, 3.0, 0.0])


def test_sine_disturbance_adds_to_the_command() -> None:
    dist = DisturbanceConfig(agent=1, t_start_s=0.0, t_end_s=1.0, w_radps=0.5, kind="sine",
                             period_s=1.0)
    sim = make_sim([[5.0, 5.0, 0.0]], disturbances=[dist])
    ws = [sim.step(np.array([[0.1, 0.2]])).twists[0, 1] for _ in range(12)]
    expect = [0.2 + 0.5 * math.sin(2 * math.pi * k * DT) for k in range(10)] + [0.2, 0.2]
    assert np.allclose(ws, expect)
    with pytest.raises(ValueError, match="agent 3"):
        make_sim([[5.0, 5.0, 0.0]], disturbances=[DisturbanceConfig(agent=3)])


def test_wheel_limit_applies_to_the_world() -> None:
    sim = make_sim([[5.0, 5.0, 0.0]])
    sim.step(np.array([[5.0, 0.0]]))
    v_max = ROBOT.max_wheel_speed_radps * ROBOT.wheel_radius_m
    assert sim.twists[0, 0] == pytest.approx(v_max)


def test_odometry_in_frames_tracks_truth_without_noise() -> None:
    sim = make_sim([[3.0, 3.0, 0.2], [6.0, 6.0, 1.0]])
    for _ in range(25):
        sim.step(np.array([[0.3, 0.4], [0.2, -0.5]]))
    for f in sim.sense():
        assert np.allclose(f.odom_pose, sim.poses[f.agent_id - 1], atol=1e-9)


def test_same_seed_same_run() -> None:
    def run(seed):
        lidar = LidarConfig(noise_std_m=0.02, dropout_prob=0.05)
        sim = make_sim([[3.0, 3.0, 0.0], [4.0, 3.5, 1.0]], rects=[(6.0, 0.0, 7.0, 9.0)], seed=seed,
                       lidar=lidar, odom=OdometryConfig())
        out = []
        for _ in range(20):
            out.append(np.stack([f.ranges_m for f in sim.sense()]))
            out.append(np.stack([f.odom_pose for f in sim.sense()]))
            out.append(sim.step(np.array([[0.5, 0.1], [0.4, -0.2]])).poses)
        return out

    a, b, c = run(4), run(4), run(5)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, c, strict=True))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_random_driving_never_ends_in_overlap(seed: int) -> None:
    # Six robots packed into a 5 m room with two obstacles, driven at random: dozens of
    # refusals per run, and never an overlap afterwards.
    rng = np.random.default_rng(seed)
    rects = [(1.0, 3.5, 2.5, 4.0), (4.2, 1.0, 4.5, 3.0)]
    poses = [[x, y, rng.uniform(-3, 3)] for x in (1.5, 2.2, 2.9) for y in (1.5, 2.2)]
    sim = make_sim(poses, rects=rects, size=5.0, seed=seed)
    sim.set_alive(int(rng.integers(6)), False)
    for _ in range(40):
        sim.step(np.c_[rng.uniform(-1.0, 1.5, 6), rng.uniform(-3, 3, 6)])
        d = np.linalg.norm(sim.poses[:, None, :2] - sim.poses[None, :, :2], axis=-1)
        assert np.all(d[np.triu_indices(6, 1)] >= 2 * R)
        assert np.all(sim.map_clearance_m(sim.poses[:, :2]) >= R)
