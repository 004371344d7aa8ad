"""Improved A* with ``weight_from="start"`` (Pohl's dynamic weighting: r(n) = |n - start|):
valid paths, reproducible, fewer expansions than classic; the default ("goal") is untouched.
Work is bounded by node counts, never by wall time."""

from __future__ import annotations

import numpy as np
import pytest
from plan_reference import segment_free

from dfcoa_net.bench.plan import BenchCase, format_plan_bench, run_plan_bench
from dfcoa_net.config import PlannerConfig
from dfcoa_net.maps import OccupancyGrid, load_movingai_blocked, load_movingai_scen
from dfcoa_net.planning import GridPlanner, plan, plan_world

# Explicit parameters, so the tests do not move when PlannerConfig's defaults are tuned.
POHL = dict(alpha=-1.0, c2=1.0, beta=0.0, weight_from="start")


def _rows(shared_data, name, step):
    rows = load_movingai_scen(shared_data / "movingai" / f"{name}-random-1.scen")
    blocked = load_movingai_blocked(shared_data / "movingai" / f"{name}.map")
    return blocked, rows[::step]


def test_config_default_is_pohl_start_ramp():
    # the leader's default: start-referenced ramp, alpha < 0 (what the claimed savings need)
    assert PlannerConfig().weight_from == "start" and PlannerConfig().alpha < 0
    with pytest.raises(ValueError):
        PlannerConfig(weight_from="middle")
    with pytest.raises(ValueError, match="weight_from"):
        plan(np.zeros((4, 4), dtype=bool), (0, 0), (3, 3), "improved", weight_from="middle")
    with pytest.raises(ValueError, match="unknown parameter"):
        plan(np.zeros((4, 4), dtype=bool), (0, 0), (3, 3), "classic", weight_from="start")


@pytest.mark.parametrize("name, step", [
    ("empty-8-8", 1), ("maze-32-32-2", 7), ("random-32-32-20", 7), ("room-32-32-4", 7),
    ("den312d", 25), ("Berlin_1_256", 50),
])
@pytest.mark.parametrize("alpha", [-0.5, -1.0, -2.0])
def test_start_weighting_paths_are_collision_free(shared_data, name, step, alpha):
    blocked, rows = _rows(shared_data, name, step)
    gp = GridPlanner(blocked)
    for row in rows:
        res = gp.plan(row["start"], row["goal"], "improved", **{**POHL, "alpha": alpha})
        assert res.found
        assert res.path[0] == row["start"] and res.path[-1] == row["goal"]
        for a, b in zip(res.path, res.path[1:], strict=False):
            assert segment_free(blocked, a, b), (name, row, a, b)
        assert gp.path_visible(res.path)
        # the weight never exceeds 1 - alpha/c2: weighted-A* style suboptimality bound
        assert res.length <= (1.0 - alpha) * row["optimal_length"] + 1e-9
        assert res.min_clearance_cells >= 0.5 - 1e-9


def test_start_weighting_is_reproducible(shared_data):
    blocked, rows = _rows(shared_data, "Berlin_1_256", 100)
    for row in rows:
        a = GridPlanner(blocked).plan(row["start"], row["goal"], "improved", **POHL)
        gp = GridPlanner(blocked)
        gp.plan(row["goal"], row["start"], "improved", **POHL)  # unrelated plan in between
        b = gp.plan(row["start"], row["goal"], "improved", **POHL)
        assert a.path == b.path and a.expanded == b.expanded and a.length == b.length


def test_alpha_zero_ignores_weight_from(shared_data):
    blocked, rows = _rows(shared_data, "den312d", 50)
    gp = GridPlanner(blocked)
    for r in rows:
        c = gp.plan(r["start"], r["goal"], "classic")
        i = gp.plan(r["start"], r["goal"], "improved", alpha=0.0, beta=0.0,
                    weight_from="start", los_early_exit=False, shorten=False)
        assert i.path == c.path and i.expanded == c.expanded


def test_unset_weight_from_takes_the_config_default(shared_data):
    blocked, rows = _rows(shared_data, "room-32-32-4", 25)
    gp = GridPlanner(blocked)
    default = PlannerConfig().weight_from
    for r in rows:
        d = gp.plan(r["start"], r["goal"], "improved", alpha=-0.5)
        g = gp.plan(r["start"], r["goal"], "improved", alpha=-0.5, weight_from=default)
        assert d.path == g.path and d.expanded == g.expanded


@pytest.mark.parametrize("name, row_index", [
    ("Berlin_1_256", 160), ("Berlin_1_256", 800), ("den312d", 120),
])
def test_start_weighting_expands_fewer_nodes(shared_data, name, row_index):
    # Fixed open-ish MovingAI queries. Measured: classic 1209 / 3638 / 527 expansions, start
    # weighting (alpha -1) 118 / 824 / 111, the goal weighting of docs/design.md about as many as
    # classic. The early exit alone (alpha 0) saves almost nothing on these.
    blocked, rows = _rows(shared_data, name, 1)
    row = rows[row_index]
    gp = GridPlanner(blocked)
    c = gp.plan(row["start"], row["goal"], "classic")
    s = gp.plan(row["start"], row["goal"], "improved", **POHL)
    g = gp.plan(row["start"], row["goal"], "improved", **{**POHL, "weight_from": "goal"})
    e = gp.plan(row["start"], row["goal"], "improved", **{**POHL, "alpha": 0.0})
    assert s.expanded < 0.3 * c.expanded, (s.expanded, c.expanded)
    assert s.expanded < 0.3 * min(g.expanded, e.expanded), (s.expanded, g.expanded, e.expanded)
    assert s.length <= 1.02 * c.length
    # the weighting alone (no early exit, no shortening) already saves most of it
    w = gp.plan(row["start"], row["goal"], "improved", **POHL, los_early_exit=False,
                shorten=False)
    assert w.expanded < 0.35 * c.expanded and w.length <= 1.1 * c.length


def test_plan_world_threads_weight_from():
    grid = OccupancyGrid.from_shapes(20.0, 10.0, 0.1, rects=[(9.5, 0.0, 10.5, 7.5)],
                                     border_m=0.2)
    cfg = PlannerConfig(alpha=-1.0, beta=0.0, weight_from="start", los_early_exit=False,
                        shorten=False)
    a = plan_world(grid, (2.0, 2.0), (18.0, 2.0), cfg, inflation_m=0.6, resolution_m=0.25)
    b = plan_world(grid, (2.0, 2.0), (18.0, 2.0), cfg, inflation_m=0.6, resolution_m=0.25)
    goal = plan_world(grid, (2.0, 2.0), (18.0, 2.0), cfg.model_copy(update={"weight_from": "goal"}),
                      inflation_m=0.6, resolution_m=0.25)
    assert a.found and a.min_clearance_m > 0.0
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert a.stats.expanded == b.stats.expanded
    assert a.stats.expanded != goal.stats.expanded  # the setting reaches the kernel


def test_bench_shows_the_setting(shared_data):
    grid = OccupancyGrid.from_shapes(12.0, 8.0, 0.1, rects=[(5.5, 0.0, 6.5, 5.5)], border_m=0.2)
    case = BenchCase("walled", grid, [((2.0, 2.0), (10.0, 2.0))], inflation_m=0.4,
                     resolution_m=0.25)
    rows = run_plan_bench(maps=[shared_data / "movingai" / "room-32-32-4.map"], rows_per_map=3,
                          scenarios=[case], planner=PlannerConfig(**POHL), repeats=1,
                          use_pyastar=False)
    assert all(r["weight_from"] == "start" and r["alpha"] == -1.0 for r in rows)
    table = format_plan_bench(rows)
    assert "| r from |" in table and "| start |" in table
    assert "α=-1, r from start" in table
