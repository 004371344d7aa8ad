"""Neighbour detection from the agent's own scan (docs/design.md section 6, no communication)."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dfcoa_net.config import VfhConfig
from dfcoa_net.control.neighbours import detect_neighbours, scan_to_map
from dfcoa_net.maps import OccupancyGrid

R = 0.25
WALLS = [(0, 0, 10, 0.1), (0, 9.9, 10, 10), (0, 0, 0.1, 10), (9.9, 0, 10, 10), (6.0, 0, 6.2, 10)]
CFG = VfhConfig(profile="tuned")


@pytest.fixture(scope="module")
def grid():
    return OccupancyGrid.from_shapes(10, 10, 0.05, rects=WALLS)


def _match(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Distance from each true centre to the nearest detection."""
    d = np.linalg.norm(truth[:, None, :] - found[None, :, :], axis=-1)
    return d.min(axis=1)


def test_scan_to_map_transform():
    ranges = np.array([1.0, np.inf, np.nan, 2.0], dtype=np.float32)
    pts, valid = scan_to_map(ranges, 0.0, math.pi / 2, np.array([1.0, 2.0, math.pi / 2]))
    np.testing.assert_array_equal(valid, [True, False, False, True])
    np.testing.assert_allclose(pts[0], [1.0, 3.0], atol=1e-12)  # beam 0 along the heading
    np.testing.assert_allclose(pts[3], [1.0 + 2.0, 2.0], atol=1e-6)  # beam 3: heading - 90 deg


def test_three_robots_near_a_wall(grid, raycast):
    pose = np.array([3.0, 5.0, 0.3])
    robots = np.array([[5.4, 4.0], [5.5, 5.6], [2.0, 7.0]])  # two 0.25-0.35 m off the wall
    r, amin, inc = raycast(pose, circles=[(*c, R) for c in robots], boxes=WALLS)
    det = detect_neighbours(r, amin, inc, pose, grid, CFG, R)
    assert det.neighbours.shape == (3, 2)
    assert _match(det.neighbours, robots).max() < 0.1
    assert _match(det.neighbours, robots).max() < 0.01  # the circle fit is much better than that
    assert len(det.unknown_points) == 0  # the wall is explained by the map
    assert det.points_map.shape == (np.isfinite(r).sum(), 2)


def test_robot_touching_the_wall(grid, raycast):
    pose = np.array([3.0, 5.0, 0.0])
    robots = np.array([[6.0 - R, 5.0]])  # its surface touches the wall face
    r, amin, inc = raycast(pose, circles=[(*robots[0], R)], boxes=WALLS)
    det = detect_neighbours(r, amin, inc, pose, grid, CFG, R)
    assert det.neighbours.shape == (1, 2)
    assert _match(det.neighbours, robots).max() < 0.1
    assert len(det.unknown_points) == 0


@pytest.mark.parametrize("angle_min", [-math.pi, -math.pi + 0.5 * math.pi / 180])
def test_wrap_around_cluster_is_one_robot(grid, raycast, angle_min):
    pose = np.array([3.0, 5.0, 0.0])
    robots = np.array([[1.5, 5.0]])  # straight behind: seen by the first and the last beams
    r, amin, inc = raycast(pose, circles=[(*robots[0], R)], boxes=WALLS, angle_min=angle_min)
    assert np.isfinite(r[0]) and np.isfinite(r[-1])
    det = detect_neighbours(r, amin, inc, pose, grid, CFG, R)
    assert det.neighbours.shape == (1, 2)
    assert _match(det.neighbours, robots).max() < 0.1


def test_unknown_obstacle_and_noise(grid, raycast):
    rng = np.random.default_rng(0)
    pose = np.array([3.0, 5.0, -0.4])
    robots = np.array([[4.5, 3.5], [3.0, 6.8]])
    box = (1.0, 2.0, 2.0, 3.0)  # 1 m box not on the map
    r, amin, inc = raycast(pose, circles=[(*c, R) for c in robots], boxes=[*WALLS, box])
    r = (r + rng.normal(0, 0.01, r.shape)).astype(np.float32)
    drop = rng.random(r.shape) < 0.05
    r[drop] = np.nan
    det = detect_neighbours(r, amin, inc, pose, grid, CFG, R)
    assert det.neighbours.shape == (2, 2)
    assert _match(det.neighbours, robots).max() < 0.1
    up = det.unknown_points
    assert len(up) > 10
    assert np.all((up[:, 0] > 0.95) & (up[:, 0] < 2.05) & (up[:, 1] > 1.95) & (up[:, 1] < 3.05))


def test_range_jump_splits_clusters(grid, raycast):
    """Two robots overlapping in bearing but at different ranges are two neighbours."""
    pose = np.array([3.0, 5.0, 0.0])
    robots = np.array([[4.0, 5.0], [5.0, 5.6]])  # the far one half hidden
    r, amin, inc = raycast(pose, circles=[(*c, R) for c in robots], boxes=WALLS)
    det = detect_neighbours(r, amin, inc, pose, grid, CFG, R)
    assert det.neighbours.shape == (2, 2)
    assert _match(det.neighbours, robots).max() < 0.1


def test_empty_and_all_invalid(grid):
    pose = np.array([3.0, 5.0, 0.0])
    for r in (np.full(360, np.inf, np.float32), np.full(360, np.nan, np.float32)):
        det = detect_neighbours(r, -math.pi, 2 * math.pi / 360, pose, grid, CFG, R)
        assert det.neighbours.shape == (0, 2) and det.unknown_points.shape == (0, 2)
        assert det.points_map.shape == (0, 2)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dist=st.floats(0.6, 4.0), bearing=st.floats(-math.pi, math.pi),
       heading=st.floats(-math.pi, math.pi))
def test_single_robot_anywhere_is_found(grid, raycast, dist, bearing, heading):
    pose = np.array([3.0, 5.0, heading])
    centre = pose[:2] + dist * np.array([math.cos(bearing), math.sin(bearing)])
    # in the sensor's room (west of the inner wall), not touching any wall
    assume(centre[0] < 6.0 - R - 0.3 and grid.distance_at(centre) > R + 0.3)
    r, amin, inc = raycast(pose, circles=[(*centre, R)], boxes=WALLS)
    det = detect_neighbours(r, amin, inc, pose, grid, CFG, R)
    assert det.neighbours.shape == (1, 2)
    assert np.linalg.norm(det.neighbours[0] - centre) < 0.1
    assert len(det.unknown_points) == 0
