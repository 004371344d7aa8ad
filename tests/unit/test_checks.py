"""``validate``'s checks of a scenario (dfcoa_net.checks): plan, start slots, the narrowest
passage against the formation, unknown map cells."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from dfcoa_net.checks import check_scenario, formation_width_m, narrowest_passage
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import OccupancyGrid, grid_from_config, load_ros_map


def _scenario1():
    sc, base = load_scenario(resolve_scenario("scenario1"))
    return sc, grid_from_config(sc.map, base)


def test_the_bundled_scenario_passes_and_its_narrowest_gap_is_found():
    sc, grid = _scenario1()
    check = check_scenario(sc, grid)
    assert check.ok and check.plan is not None and check.blocked == []
    # the rectangle's 2 m width plus two bodies
    assert formation_width_m(sc) == pytest.approx(sc.formation.width_m
                                                  + 2 * sc.robot.body_radius_m)
    # the reported place really is that narrow: twice its distance to the nearest obstacle
    at = np.array(check.narrowest_at)
    assert check.narrowest_m == pytest.approx(2 * grid.distance_at(at[None])[0])
    assert check.narrowest_m < 4.0  # scenario 1 passes between obstacles


def test_a_corridor_is_as_wide_as_it_is_built():
    # a 20 x 6 m room with a 1.2 m corridor through a wall at x = 9-11
    grid = OccupancyGrid.from_shapes(20.0, 6.0, 0.05, rects=[(9.0, 0.0, 11.0, 2.4),
                                                            (9.0, 3.6, 11.0, 6.0)])
    w, at = narrowest_passage(grid, np.array([[2.0, 3.0], [18.0, 3.0]]))
    assert w == pytest.approx(1.2, abs=0.1) and 9.0 <= at[0] <= 11.0


def test_blocked_start_slots_are_named_and_planning_failures_reported():
    sc, grid = _scenario1()
    # a wall through the start slots, the start itself left free
    x, y = sc.start
    walled = OccupancyGrid.from_shapes(grid.width_m, grid.height_m, grid.resolution_m,
                                       rects=[(x - 3.0, y + 0.5, x + 3.0, y + 0.8)])
    check = check_scenario(sc, walled)
    errors = {f.what: f.message for f in check.findings if f.level == "error"}
    assert check.blocked and "start slots" in errors
    assert all(f"agent {i + 1}" in errors["start slots"] for i in check.blocked)
    # the same map with the goal boxed in: the plan fails, the slots are still placed
    gx, gy = sc.goal
    boxed = OccupancyGrid.from_shapes(grid.width_m, grid.height_m, grid.resolution_m, rects=[
        (gx - 2.0, gy - 2.0, gx + 2.0, gy - 1.8), (gx - 2.0, gy + 1.8, gx + 2.0, gy + 2.0),
        (gx - 2.0, gy - 2.0, gx - 1.8, gy + 2.0), (gx + 1.8, gy - 2.0, gx + 2.0, gy + 2.0)])
    check = check_scenario(sc, boxed)
    assert not check.ok and check.plan is None and len(check.starts) == sc.formation.n_agents
    assert any(f.what == "plan" for f in check.findings)


def test_unknown_cells_of_a_ros_map_are_counted(shared_data):
    yaml = shared_data / "maps" / "turtlebot3_world" / "map.yaml"
    grid = load_ros_map(yaml)
    img = np.asarray(Image.open(yaml.parent / "map.pgm"), dtype=float)
    occ = (255.0 - img) / 255.0
    assert grid.unknown_cells == int(((occ >= 0.196) & (occ <= 0.65)).sum()) > 0
