"""The formation's shape along the plan (leader.shaper): scale across the path where the space
narrows, a column where even the scale will not do, back to nominal after, at a limited rate;
agents adapt their own slots from the VL state (control.formation.adapted_offsets)."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.config import Scenario
from dfcoa_net.control.formation import adapted_offsets, column_offsets, slot_offsets
from dfcoa_net.leader.core import VirtualLeader, make_plan
from dfcoa_net.leader.shaper import FormationShaper, shaper_for
from dfcoa_net.maps import OccupancyGrid


def _corridor(width_m: float) -> tuple[Scenario, OccupancyGrid]:
    """A 40 m room crossed by a wall at x = 18-22 with a gap ``width_m`` wide at y = 10."""
    half = width_m / 2
    grid = OccupancyGrid.from_shapes(40.0, 20.0, 0.1, rects=[
        (18.0, 0.0, 22.0, 10.0 - half), (18.0, 10.0 + half, 22.0, 20.0)])
    sc = Scenario(name="c", start=(4.0, 10.0), goal=(36.0, 10.0),
                  formation={"adapt": True}, leader={"plan_inflation_m": 0.45})
    return sc, grid


def _shapes(sc, grid):
    plan = make_plan(sc, grid)
    vl = VirtualLeader(sc, plan, shaper=shaper_for(sc, grid, plan))
    out = []
    for k in range(int(120 / sc.dt_s)):
        st = vl.step(k)
        out.append((st.pose[0], st.lateral_scale, st.column))
        if st.goal_reached:
            break
    return np.array(out)


def test_a_narrowing_scales_the_formation_across_and_restores_it_after():
    sc, grid = _corridor(2.2)  # 2.2 m: the 2 m rectangle (2.5 m with its bodies) must narrow
    x, k, b = _shapes(sc, grid).T
    in_gap = (x > 18.5) & (x < 21.5)
    assert k[in_gap].max() < 1.0 and b.max() == 0.0  # narrower, never a column
    # the space needs (2.2 - 0.5 - 0.6) / 2 = 0.55 at most across
    assert k[in_gap].max() <= (2.2 - 0.5 - 2 * sc.formation.adapt_margin_m) / 2.0 + 1e-9
    assert k[0] == 1.0 and k[-1] == pytest.approx(1.0)  # nominal before and after
    step = sc.formation.adapt_rate_per_s * sc.dt_s
    assert np.abs(np.diff(k)).max() <= step + 1e-12  # smoothly


def test_a_door_too_narrow_for_a_scaled_formation_files_it_into_a_column():
    sc, grid = _corridor(1.3)
    x, k, b = _shapes(sc, grid).T
    assert b[(x > 18.5) & (x < 21.5)].min() == pytest.approx(1.0)  # all in a column
    assert b[-1] == pytest.approx(0.0)  # and out again after
    assert np.abs(np.diff(b)).max() <= sc.formation.adapt_rate_per_s * sc.dt_s + 1e-12


def test_off_by_default_and_the_slots_an_agent_adapts():
    sc, grid = _corridor(1.3)
    assert shaper_for(sc.with_overrides(**{"formation.adapt": False}), grid,
                      make_plan(sc, grid)) is None
    offs = slot_offsets(sc.formation, 4)
    col = column_offsets(offs, 1.5)
    assert np.allclose(col[:, 1], 0.0) and np.allclose(np.sort(col[:, 0]), [-2.25, -0.75,
                                                                            0.75, 2.25])
    assert np.allclose(adapted_offsets(offs, col, 1.0, 0.0), offs)
    assert np.allclose(adapted_offsets(offs, col, 0.5, 0.0)[:, 1], offs[:, 1] * 0.5)
    assert np.allclose(adapted_offsets(offs, col, 1.0, 1.0), col)
    assert FormationShaper(sc, grid, make_plan(sc, grid)).target((4.0, 10.0)) == (1.0, 0.0)
