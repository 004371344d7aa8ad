"""Classic A*: exactly optimal on the MovingAI benchmarks, valid paths, clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plan_reference import dijkstra_length, grid_path_valid

from dfcoa_net.maps import load_movingai_blocked, load_movingai_scen
from dfcoa_net.planning import GridPlanner, plan


def _scen_files(shared_data, *patterns):
    files = sorted({p for pat in patterns for p in (shared_data / "movingai").glob(pat)})
    assert files, f"no .scen files matching {patterns}"
    return files


def _check_map(scen, step: int) -> int:
    rows = load_movingai_scen(scen)
    blocked = load_movingai_blocked(scen.with_name(rows[0]["map"]))
    gp = GridPlanner(blocked)
    for i, row in enumerate(rows[::step]):
        res = gp.plan(row["start"], row["goal"], "classic")
        where = f"{scen.name} row {i * step}"
        assert res.found, where
        assert abs(res.length - row["optimal_length"]) < 1e-6, (where, res.length, row)
        assert res.path[0] == row["start"] and res.path[-1] == row["goal"], where
        assert grid_path_valid(blocked, res.path), where
        assert res.expanded >= len(res.path) - 1
    return len(rows[::step])


def test_optimal_on_every_row_of_small_maps(shared_data):
    files = _scen_files(shared_data, "*-32-32-*.scen", "*-8-8-*.scen")
    assert len(files) >= 4
    checked = sum(_check_map(f, 1) for f in files)
    assert checked > 1000


@pytest.mark.parametrize("name", ["den312d", "Berlin_1_256"])
def test_optimal_on_sampled_rows_of_large_maps(shared_data, name):
    assert _check_map(shared_data / "movingai" / f"{name}-random-1.scen", 10) >= 100


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.45))
def test_matches_dijkstra_on_random_grids(seed, density):
    rng = np.random.default_rng(seed)
    blocked = rng.random((9, 13)) < density
    free = np.argwhere(~blocked)
    if len(free) < 2:
        return
    (r0, c0), (r1, c1) = free[rng.choice(len(free), 2, replace=False)]
    ref = dijkstra_length(blocked, (c0, r0), (c1, r1))
    res = plan(blocked, (c0, r0), (c1, r1), "classic")
    assert res.found == math.isfinite(ref)
    if res.found:
        assert abs(res.length - ref) < 1e-9
        assert grid_path_valid(blocked, res.path)
        # the improved planner finds a path exactly when one exists
        assert plan(blocked, (c0, r0), (c1, r1), "improved").found
    else:
        assert res.path == [] and math.isnan(res.min_clearance_cells)
        assert not plan(blocked, (c0, r0), (c1, r1), "improved").found


def test_no_corner_cutting():
    # Two blocked cells touching at a corner: the diagonal between the free ones is closed.
    blocked = np.array([[False, True], [True, False]])
    assert not plan(blocked, (0, 0), (1, 1)).found
    assert not plan(blocked, (0, 0), (1, 1), "improved").found


@pytest.mark.parametrize("method", ["classic", "improved"])
def test_unreachable_goal(method):
    blocked = np.zeros((20, 20), dtype=bool)
    blocked[5:10, 5] = blocked[5:10, 9] = blocked[5, 5:10] = blocked[9, 5:10] = True
    res = plan(blocked, (1, 1), (7, 7), method)
    assert not res.found and res.path == [] and res.expanded > 0
    assert res.length == 0.0 and math.isnan(res.min_clearance_cells)


def test_start_equals_goal():
    res = plan(np.zeros((3, 3), dtype=bool), (1, 1), (1, 1))
    assert res.found and res.path == [(1, 1)] and res.length == 0.0


@pytest.mark.parametrize("start, goal, match", [
    ((0, 0), (3, 3), "start .* blocked"),
    ((1, 0), (9, 3), "goal .* outside"),
    ((1, 0), (3, -1), "goal .* outside"),
    ("ab", (3, 3), "start must be"),
    ((1, 0, 2), (3, 3), "start must be"),
])
def test_bad_cells_raise(start, goal, match):
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[0, 0] = True
    with pytest.raises(ValueError, match=match):
        plan(blocked, start, goal)


def test_bad_arguments_raise():
    blocked = np.zeros((4, 4), dtype=bool)
    with pytest.raises(ValueError, match="method"):
        plan(blocked, (0, 0), (3, 3), "dijkstra")
    with pytest.raises(ValueError, match="unknown parameter"):
        plan(blocked, (0, 0), (3, 3), "classic", alpha=1.0)
    with pytest.raises(ValueError, match="unknown parameter"):
        plan(blocked, (0, 0), (3, 3), "improved", alpah=1.0)
    with pytest.raises(ValueError, match="not both"):
        plan(blocked, (0, 0), (3, 3), "improved", eps_m=0.1, eps_cells=0.1)
    with pytest.raises(ValueError, match="2-D"):
        plan(np.zeros(4, dtype=bool), (0, 0), (3, 3))


def test_clearance_of_a_known_path():
    blocked = np.zeros((5, 10), dtype=bool)
    blocked[0, :] = True
    res = plan(blocked, (1, 3), (8, 3))
    assert res.path == [(c, 3) for c in range(1, 9)]
    # row 0 is 3 cells away; the map edge above row 4 is 2 cells away and counts as blocked
    assert res.min_clearance_cells == pytest.approx(2.0)
