"""Maps for sweeps (dfcoa_net.mapgen): random obstacle fields of a given density with free
corners, and a start and goal with room on any map."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.mapgen import field_start_goal, random_field, start_and_goal
from dfcoa_net.maps import OccupancyGrid, grid_from_config


@pytest.mark.parametrize("density", [0.05, 0.2])
def test_a_random_field_covers_its_density_and_keeps_the_corners_free(density):
    cfg = random_field(25.0, density, np.random.default_rng(3))
    grid = grid_from_config(cfg.model_copy(update={"border_m": 0.0}))
    covered = grid.blocked.mean()
    assert density <= covered <= density + 0.01  # measured on the cells: overlaps count once
    for end in field_start_goal(25.0):  # 4 m from two walls and from every obstacle
        assert grid.distance_at(np.array([end]))[0] >= 4.0 - 0.1
    again = random_field(25.0, density, np.random.default_rng(3))
    assert again == cfg  # the seed gives the same map


def test_start_and_goal_have_room_and_lie_far_apart_in_one_region():
    # two rooms joined by a door; a closed-off pocket that is roomier must not be chosen
    grid = OccupancyGrid.from_shapes(30.0, 10.0, 0.1, rects=[
        (10.0, 0.0, 10.5, 4.0), (10.0, 6.0, 10.5, 10.0), (20.0, 0.0, 20.5, 10.0)])
    start, goal = start_and_goal(grid, 1.0, np.random.default_rng(0))
    assert grid.distance_at(np.array([start, goal])).min() >= 1.0
    assert start[0] < 20.0 and goal[0] < 20.0  # the rooms left of the wall at x = 20
    assert abs(start[0] - goal[0]) > 10.0
    with pytest.raises(ValueError, match="no free cell"):
        start_and_goal(grid, 6.0, np.random.default_rng(0))
