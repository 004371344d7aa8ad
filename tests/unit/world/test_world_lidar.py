"""Simulated LiDAR: hand-computed ranges, limits, noise and dropout, accuracy vs a fine march."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dfcoa_net.config import LidarConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.world.lidar import LidarModel, beam_layout, march_map_ranges

R_BODY = 0.25
EXACT = LidarConfig(noise_std_m=0.0)  # 360 beams over 360 deg, 0.12-10 m


def open_map(size_m: float = 30.0, rects=()) -> OccupancyGrid:
    return OccupancyGrid.from_shapes(size_m, size_m, 0.1, rects=list(rects))


def forward_beam(cfg: LidarConfig) -> int:
    angle_min, inc = beam_layout(cfg)
    return int(round(-angle_min / inc))


def test_beam_layout_has_a_forward_beam() -> None:
    model = LidarModel(open_map(), EXACT, R_BODY)
    angles = model.beam_angles()
    assert len(angles) == 360 and angles[0] == pytest.approx(-math.pi)
    assert angles[forward_beam(EXACT)] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.diff(angles), 2 * math.pi / 360)


def test_wall_at_known_distance() -> None:
    # Cells with centres in x >= 6 are blocked: the wall face is the line x = 6.0.
    grid = open_map(rects=[(6.0, 0.0, 30.0, 30.0)])
    model = LidarModel(grid, EXACT, R_BODY)
    pose = np.array([[2.0, 15.03, 0.0]])
    ranges = model.scan(pose, None, np.random.default_rng(0))[0]
    assert ranges.dtype == np.float32 and ranges.shape == (360,)
    fwd = forward_beam(EXACT)
    assert ranges[fwd] == pytest.approx(4.0, abs=1e-5)
    for k in (-40, -10, 7, 30):  # oblique beams hit the same face at 4 / cos(angle)
        ang = model.beam_angles()[fwd + k]
        assert ranges[fwd + k] == pytest.approx(4.0 / math.cos(ang), abs=1e-4)
    # Heading +y: the wall (+x in the map) is on the robot's right, its -90 deg beam.
    heading_up = np.array([[2.0, 15.03, math.pi / 2]])
    right_beam = forward_beam(EXACT) - 90
    assert model.scan(heading_up, None, np.random.default_rng(0))[0, right_beam] == (
        pytest.approx(4.0, abs=1e-4)
    )


def test_other_robot_disk_at_known_distance() -> None:
    model = LidarModel(open_map(), EXACT, R_BODY)
    poses = np.array([[15.0, 15.0, 0.0], [18.0, 15.0, 1.0]])
    ranges = model.scan(poses, None, np.random.default_rng(0))
    fwd = forward_beam(EXACT)
    assert ranges[0, fwd] == pytest.approx(3.0 - R_BODY, abs=1e-5)
    angles = model.beam_angles()
    for k in (-4, -2, 3):  # ray-circle by hand: t = d cos a - sqrt(R^2 - d^2 sin^2 a)
        a = angles[fwd + k]
        expect = 3.0 * math.cos(a) - math.sqrt(R_BODY**2 - (3.0 * math.sin(a)) ** 2)
        assert ranges[0, fwd + k] == pytest.approx(expect, abs=1e-5)
    assert np.isinf(ranges[0, fwd + 6])  # asin(0.25 / 3) = 4.8 deg: beam 6 passes by
    # Robot 1 (heading 1 rad) sees robot 0 at bearing pi - 1 in its own frame.
    k1 = int(np.argmin(np.abs(angles - (math.pi - 1.0))))
    assert ranges[1, k1] == pytest.approx(3.0 - R_BODY, abs=2e-3)
    # Beams whose direction is within asin(R / d) = 4.78 deg of the centre bearing hit:
    # 0, +-1..+-4 deg for robot 0; 118..127 deg around 122.7 deg for robot 1.
    assert np.isfinite(ranges[0]).sum() == 9 and np.isfinite(ranges[1]).sum() == 10


def test_own_body_not_seen_and_out_of_range_is_inf() -> None:
    # A 30 m map: from its centre every wall is 15 m away, beyond range_max (10 m).
    model = LidarModel(open_map(), EXACT, R_BODY)
    ranges = model.scan(np.array([[15.0, 15.0, 0.3]]), None, np.random.default_rng(0))
    assert np.all(np.isposinf(ranges))
    wall_far = LidarModel(open_map(rects=[(25.5, 0, 30, 30)]), EXACT, R_BODY)
    r = wall_far.scan(np.array([[15.0, 15.0, 0.0]]), None, np.random.default_rng(0))[0]
    assert np.isposinf(r[forward_beam(EXACT)])  # wall at 10.5 m


def test_below_range_min_is_inf() -> None:
    cfg = LidarConfig(noise_std_m=0.0, range_min_m=0.5)
    model = LidarModel(open_map(), cfg, R_BODY)
    poses = np.array([[10.0, 10.0, 0.0], [10.7, 10.0, 0.0]])  # surface 0.45 m ahead
    ranges = model.scan(poses, None, np.random.default_rng(0))
    assert np.isposinf(ranges[0, forward_beam(cfg)])


def test_dead_robot_row_is_nan_but_its_body_is_seen() -> None:
    model = LidarModel(open_map(), EXACT, R_BODY)
    poses = np.array([[10.0, 10.0, 0.0], [12.0, 10.0, 0.0]])
    ranges = model.scan(poses, np.array([True, False]), np.random.default_rng(0))
    assert np.all(np.isnan(ranges[1]))
    assert ranges[0, forward_beam(EXACT)] == pytest.approx(2.0 - R_BODY, abs=1e-5)


def test_partial_field_of_view() -> None:
    cfg = LidarConfig(noise_std_m=0.0, fov_rad=math.pi, num_beams=180)
    model = LidarModel(open_map(), cfg, R_BODY)
    angles = model.beam_angles()
    assert angles[0] == pytest.approx(-math.pi / 2) and angles[-1] < math.pi / 2
    behind = np.array([[15.0, 15.0, 0.0], [13.0, 15.0, 0.0]])
    assert np.all(np.isinf(model.scan(behind, None, np.random.default_rng(0))[0]))
    bearing = 0.6
    other_xy = [15.0 + 2 * math.cos(bearing), 15.0 + 2 * math.sin(bearing), 0.0]
    side = np.array([[15.0, 15.0, 0.0], other_xy])
    r = model.scan(side, None, np.random.default_rng(0))[0]
    k = int(np.argmin(np.abs(angles - bearing)))
    assert r[k] == pytest.approx(2.0 - R_BODY, abs=2e-3)
    assert np.isfinite(r).sum() < 20


def test_noise_and_dropout_statistics() -> None:
    grid = open_map(rects=[(6.0, 0.0, 30.0, 30.0)])
    cfg = LidarConfig(noise_std_m=0.05, dropout_prob=0.2)
    model = LidarModel(grid, cfg, R_BODY)
    exact = LidarModel(grid, EXACT, R_BODY)
    poses = np.array([[2.0, 15.0, 0.0], [3.0, 12.0, 0.5], [4.0, 18.0, -0.4], [2.5, 14.0, 0.1]])
    truth = exact.scan(poses, None, np.random.default_rng(0))
    rng = np.random.default_rng(7)
    scans = np.stack([model.scan(poses, None, rng) for _ in range(20)])
    dropped = np.isnan(scans).mean()
    n = scans.size
    assert abs(dropped - 0.2) < 4 * math.sqrt(0.2 * 0.8 / n)
    both = np.isfinite(scans) & np.isfinite(truth)[None] & (truth[None] < 9.0)
    err = scans[both] - np.broadcast_to(truth, scans.shape)[both]
    assert abs(err.std() - 0.05) < 0.005 and abs(err.mean()) < 0.005


def test_same_seed_same_scan() -> None:
    cfg = LidarConfig(noise_std_m=0.02, dropout_prob=0.1)
    model = LidarModel(open_map(rects=[(6.0, 0.0, 30.0, 30.0)]), cfg, R_BODY)
    poses = np.array([[2.0, 15.0, 0.0], [3.0, 12.0, 0.5]])
    a = model.scan(poses, None, np.random.default_rng(11))
    b = model.scan(poses, None, np.random.default_rng(11))
    assert np.array_equal(a, b, equal_nan=True)


def random_map(seed: int) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    rects = []
    for _ in range(14):
        x, y = rng.uniform(1, 18, 2)
        w, h = rng.uniform(0.15, 2.5, 2)
        rects.append((x, y, x + w, y + h))
    circles = [(*rng.uniform(2, 18, 2), rng.uniform(0.2, 1.0)) for _ in range(5)]
    return OccupancyGrid.from_shapes(20, 20, 0.1, rects=rects, circles=circles, border_m=0.2)


def free_poses(grid: OccupancyGrid, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        xy = rng.uniform(0.5, 19.5, 2)
        if grid.distance_at(xy) > 0.4:
            out.append([*xy, rng.uniform(-math.pi, math.pi)])
    return np.array(out)


def test_map_ranges_match_a_fine_march_on_a_random_map() -> None:
    grid = random_map(5)
    poses = free_poses(grid, 6, 6)
    model = LidarModel(grid, EXACT, 0.0)  # zero radius: map only
    exact = model.true_ranges(poses, np.arange(len(poses))).ravel()
    angles = (poses[:, 2:3] + model.beam_angles()).ravel()
    step = 0.002
    ref = march_map_ranges(grid, np.repeat(poses[:, :2], 360, axis=0), angles, 10.0, step)
    both = np.isfinite(ref) & np.isfinite(exact)
    assert np.mean(np.isfinite(ref) == np.isfinite(exact)) > 0.998
    # The march can only report a sample at or after the true entry point ...
    assert np.all(exact[both] <= ref[both] + 1e-9)
    # ... and at most one step after it, unless it skipped a corner thinner than its step.
    gap = ref[both] - exact[both]
    assert np.mean(gap <= step + 1e-9) > 0.998
    assert np.percentile(gap, 99.9) < grid.resolution_m


def test_map_hits_are_exact_cell_entry_points_on_a_random_map() -> None:
    # Just before the reported range the ray is in a free cell, just after it in a blocked one
    # (a ray that clips a corner by less than the probe distance is the only exception).
    grid = random_map(3)
    poses = free_poses(grid, 6, 4)
    model = LidarModel(grid, EXACT, 0.0)
    r = model.true_ranges(poses, np.arange(len(poses))).ravel()
    angles = (poses[:, 2:3] + model.beam_angles()).ravel()
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    origins = np.repeat(poses[:, :2], 360, axis=0)
    fin = np.isfinite(r)
    assert fin.mean() > 0.5
    probe = 1e-7
    before = grid.is_blocked_world(origins[fin] + (r[fin] - probe)[:, None] * d[fin])
    after = grid.is_blocked_world(origins[fin] + (r[fin] + probe)[:, None] * d[fin])
    assert not before.any()
    assert after.mean() > 0.999


def test_result_does_not_depend_on_the_jumps() -> None:
    grid = random_map(9)
    poses = free_poses(grid, 5, 10)
    walk = LidarModel(grid, EXACT, R_BODY, jump_min_cells=math.inf)  # cell by cell only
    base = walk.true_ranges(poses, np.arange(5))
    assert np.isfinite(base).mean() > 0.5
    for jump in (0.5, 1.0, 3.0, 10.0):
        got = LidarModel(grid, EXACT, R_BODY, jump_min_cells=jump).true_ranges(poses, np.arange(5))
        assert np.array_equal(got, base)


def test_oblique_wall_is_exact_with_an_offset_map_origin() -> None:
    # Cells with centres in x >= 6 (map frame) are blocked: the face is at world x = 6 + ox.
    ox, oy = -7.3, 2.45
    shapes = open_map(rects=[(6.0, 0.0, 30.0, 30.0)])
    grid = OccupancyGrid(shapes.blocked, 0.1, (ox, oy))
    model = LidarModel(grid, EXACT, R_BODY)
    pose = np.array([[ox + 2.0, oy + 15.03, 0.2]])
    r = model.true_ranges(pose, np.array([0]))[0]
    ang = 0.2 + model.beam_angles()
    facing = np.abs(ang) < 1.1  # these beams reach the face (10 m range, 30 m tall wall)
    np.testing.assert_allclose(r[facing], 4.0 / np.cos(ang[facing]), rtol=0, atol=1e-9)


def test_disk_is_exact_in_true_ranges() -> None:
    model = LidarModel(open_map(), EXACT, R_BODY)
    poses = np.array([[15.0, 15.0, 0.0], [18.0, 15.0, 1.0]])
    r = model.true_ranges(poses, np.array([0]))[0]
    a = model.beam_angles()
    hit = np.abs(3.0 * np.sin(a)) < R_BODY
    hit &= np.cos(a) > 0
    expect = 3.0 * np.cos(a[hit]) - np.sqrt(R_BODY**2 - (3.0 * np.sin(a[hit])) ** 2)
    np.testing.assert_allclose(r[hit], expect, rtol=0, atol=1e-12)
    assert np.all(np.isinf(r[~hit]))


def test_jump_landing_on_an_obstacle_corner() -> None:
    # One blocked cell (5, 5) on a 1 m grid, a ray from the corner point (12, 12) along the
    # diagonal towards it: the distance bound is tight here, so the jump lands on the cell's
    # corner (6, 6), which is the entry point.
    blocked = np.zeros((40, 40), dtype=bool)
    blocked[5, 5] = True
    grid = OccupancyGrid(blocked, 1.0)
    cfg = LidarConfig(noise_std_m=0.0, num_beams=8)
    pose = np.array([[12.0, 12.0, -0.75 * math.pi]])
    for jump in (1.0, math.inf):
        r = LidarModel(grid, cfg, R_BODY, jump_min_cells=jump).true_ranges(pose, np.array([0]))
        assert r[0, forward_beam(cfg)] == pytest.approx(6.0 * math.sqrt(2.0), abs=1e-9)


def test_sensor_off_the_map_or_in_an_obstacle_has_no_returns_but_is_seen() -> None:
    grid = open_map(size_m=10.0, rects=[(4.0, 4.0, 6.0, 6.0)])
    model = LidarModel(grid, EXACT, R_BODY)
    # Robot 1 stands just off the map edge x = 0 (its disk reaches x = 0.15), robot 2 far off,
    # robot 3 inside the box.
    poses = np.array([[2.0, 8.0, math.pi], [-0.1, 8.0, 0.0], [-30.0, 50.0, 0.0],
                      [5.0, 5.0, 0.0]])
    true = model.true_ranges(poses, np.arange(4))
    assert np.all(true[1:] == 0.0)
    ranges = model.scan(poses, None, np.random.default_rng(0))
    assert np.all(np.isposinf(ranges[1:]))
    fwd = forward_beam(EXACT)
    assert true[0, fwd] == pytest.approx(2.0 + 0.1 - R_BODY, abs=1e-12)  # the disk, not the edge
    assert true[0, fwd + 20] == pytest.approx(2.0 / math.cos(math.radians(20)), abs=1e-9)


def test_wall_just_inside_and_just_beyond_range_max() -> None:
    grid = open_map(rects=[(11.92, 0, 30, 30)])  # first blocked centre 11.95: face x = 11.9
    pose = np.array([[2.0, 15.0, 0.0]])
    fwd = forward_beam(EXACT)
    for range_max_m, expect in ((9.91, 9.9), (9.89, math.inf)):
        cfg = LidarConfig(noise_std_m=0.0, range_max_m=range_max_m)
        r = LidarModel(grid, cfg, R_BODY).true_ranges(pose, [0])[0, fwd]
        assert r == pytest.approx(expect, abs=1e-9)


def test_partial_field_of_view_sees_a_wall_only_in_front() -> None:
    cfg = LidarConfig(noise_std_m=0.0, fov_rad=math.pi / 2, num_beams=90)
    model = LidarModel(open_map(rects=[(6.0, 0, 30, 30), (0, 0, 1.0, 30)]), cfg, R_BODY)
    pose = np.array([[3.0, 15.0, 0.0]])  # walls 3 m ahead and 2 m behind (face x = 1.0)
    r = model.true_ranges(pose, [0])[0]
    a = model.beam_angles()
    np.testing.assert_allclose(r, 3.0 / np.cos(a), rtol=0, atol=1e-9)


def test_axis_parallel_rays_and_map_edge() -> None:
    # No obstacles, 8 m map: the map edge (outside = blocked) is the only return.
    grid = OccupancyGrid.from_shapes(8, 8, 0.1)
    cfg = LidarConfig(noise_std_m=0.0, num_beams=8)
    model = LidarModel(grid, cfg, R_BODY)
    ranges = model.scan(np.array([[3.0, 2.0, 0.0]]), None, np.random.default_rng(0))[0]
    # beams at -180, -135, -90, -45, 0, 45, 90, 135 deg
    assert ranges[0] == pytest.approx(3.0, abs=1e-5)
    assert ranges[2] == pytest.approx(2.0, abs=1e-5)
    assert ranges[4] == pytest.approx(5.0, abs=1e-5)
    assert ranges[6] == pytest.approx(6.0, abs=1e-5)
    assert ranges[3] == pytest.approx(2.0 * math.sqrt(2), abs=1e-5)
