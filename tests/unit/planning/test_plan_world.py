"""World-frame wrapper: inflation, coarsening, snapping, map-frame round trip (row 0 = bottom)."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.config import PlannerConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import WorldPlanner, coarsen, plan_world, snap_to_free
from dfcoa_net.planning.astar import sample_polyline

CFG = PlannerConfig(alpha=-0.25, beta=0.05)


def _walled_field() -> OccupancyGrid:
    # 20 x 10 m; a wall rising from the bottom edge to y = 7.5 at x = 10: the only way past it is
    # near the top, so a path that goes low would reveal a flipped row order.
    return OccupancyGrid.from_shapes(20.0, 10.0, 0.1, rects=[(9.5, 0.0, 10.5, 7.5)],
                                     border_m=0.2)


@pytest.mark.parametrize("method", ["improved", "classic"])
@pytest.mark.parametrize("resolution_m", [None, 0.25, 0.5])
def test_round_trip(method, resolution_m):
    grid = _walled_field()
    cfg = CFG.model_copy(update={"method": method})
    wp = plan_world(grid, (2.0, 2.0), (18.0, 2.0), cfg, inflation_m=0.6,
                    resolution_m=resolution_m)
    assert wp.found and wp.waypoints.shape[1] == 2 and len(wp.waypoints) >= 3
    np.testing.assert_allclose(wp.waypoints[0], [2.0, 2.0])
    np.testing.assert_allclose(wp.waypoints[-1], [18.0, 2.0])
    assert wp.waypoints[:, 1].max() > 7.5 + 0.6  # over the top of the wall, not under it
    assert wp.resolution_m == pytest.approx(resolution_m or 0.1)
    # interior waypoints are planning-cell centres, and they map back to the planned cells
    g = WorldPlanner(grid, 0.6, resolution_m).planning_grid
    cells = g.world_to_cell(wp.waypoints[1:-1])
    np.testing.assert_allclose(g.cell_to_world(cells), wp.waypoints[1:-1])
    assert [tuple(c) for c in cells] == [tuple(c) for c in wp.stats.path[1:-1]]
    # the whole polyline keeps the inflation margin from the real obstacles
    samples = sample_polyline(wp.waypoints, 0.01)
    assert grid.distance_at(samples).min() >= 0.6
    assert wp.min_clearance_m >= 0.6
    seg = np.diff(wp.waypoints, axis=0)
    assert wp.length_m == pytest.approx(np.hypot(seg[:, 0], seg[:, 1]).sum())


def test_snapping_and_errors():
    grid = _walled_field()
    planner = WorldPlanner(grid, 1.0, 0.25)
    # (10, 8.2) is free on the map but within the 1 m inflation of the wall top: snapped
    wp = planner.plan((10.0, 8.2), (18.0, 2.0), CFG)
    assert wp.found
    np.testing.assert_allclose(wp.waypoints[0], [10.0, 8.2])
    assert not planner.planning_grid.blocked[wp.start_cell[1], wp.start_cell[0]]
    with pytest.raises(ValueError, match="inside an obstacle"):
        planner.plan((10.0, 3.0), (18.0, 2.0), CFG)
    with pytest.raises(ValueError, match="outside the map"):
        planner.plan((2.0, 2.0), (25.0, 2.0), CFG)
    with pytest.raises(ValueError, match="no free cell"):
        planner.plan((10.0, 8.2), (18.0, 2.0), CFG, snap_radius_m=0.2)
    with pytest.raises(ValueError, match="finite"):
        snap_to_free(planner.planning_grid, (np.nan, 1.0), 1.0, "start")


def test_unreachable_returns_empty_waypoints():
    grid = OccupancyGrid.from_shapes(10.0, 10.0, 0.1, rects=[(4.5, 0.0, 5.5, 10.0)])
    wp = plan_world(grid, (2.0, 5.0), (8.0, 5.0), CFG, inflation_m=0.3, resolution_m=0.25)
    assert not wp.found and wp.waypoints.shape == (0, 2)


def test_coarsen_blocks_a_coarse_cell_if_any_fine_cell_is_blocked():
    b = np.zeros((5, 6), dtype=bool)
    b[1, 3] = True
    g = coarsen(OccupancyGrid(b, 0.1, (1.0, 2.0)), 0.2)
    assert g.blocked.shape == (3, 3) and g.resolution_m == pytest.approx(0.2)
    assert g.origin_xy == (1.0, 2.0)
    expect = np.zeros((3, 3), dtype=bool)
    expect[0, 1] = True  # the fine cell (col 3, row 1)
    expect[2, :] = True  # the top coarse row reaches past the map edge
    np.testing.assert_array_equal(g.blocked, expect)
    assert coarsen(g, None) is g


def test_planner_reuses_its_prepared_grid():
    grid = _walled_field()
    planner = WorldPlanner(grid, 0.6, 0.25)
    a = planner.plan((2.0, 2.0), (18.0, 2.0), CFG)
    b = planner.plan((18.0, 2.0), (2.0, 2.0), CFG)
    assert a.found and b.found
    assert len(planner.cells._penalties) == 1  # one o(n) field for both plans
    assert abs(a.length_m - b.length_m) < 0.1 * a.length_m


def test_coarsen_by_a_fractional_factor():
    # 0.25 m cells over 0.1 m cells: coarse cell 0 spans fine [0, 2.5), cell 1 spans [2.5, 5)
    b = np.zeros((11, 11), dtype=bool)
    b[0, 2] = True
    g = coarsen(OccupancyGrid(b, 0.1), 0.25)
    assert g.blocked.shape == (5, 5) and g.resolution_m == 0.25
    expect = np.zeros((5, 5), dtype=bool)
    expect[0, 0] = expect[0, 1] = True
    expect[4, :] = expect[:, 4] = True  # [1.0, 1.25) reaches past the 1.1 m edge
    np.testing.assert_array_equal(g.blocked, expect)
    fine = OccupancyGrid(b, 0.1)
    assert coarsen(fine, 0.05) is fine  # never refined
