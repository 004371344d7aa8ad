"""Improved A* (Eq. 12-13): collision-free any-angle paths, the o(n) field, early exit, sign of
alpha. Work is bounded by node counts, never by wall time."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from plan_reference import segment_free

from dfcoa_net.config import PlannerConfig
from dfcoa_net.maps import load_movingai_blocked, load_movingai_scen
from dfcoa_net.planning import GridPlanner, obstacle_penalty, plan

# Explicit parameters, so the tests do not move when PlannerConfig's defaults are tuned.
TUNED = dict(alpha=-0.25, c2=1.0, beta=0.05, c1=1.0, influence_radius_cells=2.0, eps_cells=0.1)


def _rows(shared_data, name, step):
    rows = load_movingai_scen(shared_data / "movingai" / f"{name}-random-1.scen")
    blocked = load_movingai_blocked(shared_data / "movingai" / f"{name}.map")
    return blocked, rows[::step]


@pytest.mark.parametrize("name, step", [
    ("empty-8-8", 1), ("maze-32-32-2", 7), ("random-32-32-20", 7), ("room-32-32-4", 7),
    ("den312d", 25), ("Berlin_1_256", 50),
])
@pytest.mark.parametrize("params", [TUNED, {}], ids=["tuned", "config-defaults"])
def test_paths_are_collision_free(shared_data, name, step, params):
    blocked, rows = _rows(shared_data, name, step)
    gp = GridPlanner(blocked)
    for row in rows:
        res = gp.plan(row["start"], row["goal"], "improved", **params)
        assert res.found
        assert res.path[0] == row["start"] and res.path[-1] == row["goal"]
        for a, b in zip(res.path, res.path[1:], strict=False):
            assert segment_free(blocked, a, b), (name, row, a, b)
        assert gp.path_visible(res.path)
        # any-angle shortening can beat the grid optimum; a heuristic weight w <= 1 - alpha/c2
        # bounds the loss (weighted A*: length <= w * optimal)
        alpha = params.get("alpha", PlannerConfig().alpha)
        assert res.length <= max(1.1, 1.0 - alpha) * row["optimal_length"] + 1e-9
        # a segment through free cells stays at least half a cell from any blocked centre
        assert res.min_clearance_cells >= 0.5 - 1e-9


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.5))
def test_line_of_sight_matches_exact_geometry(seed, density):
    rng = np.random.default_rng(seed)
    blocked = rng.random((11, 14)) < density
    free = np.argwhere(~blocked)
    if len(free) < 2:
        return
    gp = GridPlanner(blocked)
    for _ in range(10):
        (r0, c0), (r1, c1) = free[rng.choice(len(free), 2, replace=False)]
        a, b = (int(c0), int(r0)), (int(c1), int(r1))
        expect = segment_free(blocked, a, b)
        assert gp.visible(a, b) == expect, (a, b)
        assert gp.visible(b, a) == expect  # symmetric


def test_fewer_nodes_than_classic_on_fixed_cases(shared_data):
    # Open field: the goal is in sight from the start, one expansion instead of the whole line.
    blocked = np.zeros((64, 64), dtype=bool)
    c = plan(blocked, (5, 30), (60, 40), "classic")
    i = plan(blocked, (5, 30), (60, 40), "improved", **TUNED)
    assert i.saw_goal and i.expanded == 1 and c.expanded >= 55
    assert i.path == [(5, 30), (60, 40)] and i.length < c.length
    # Fixed MovingAI queries (.scen rows 120 of den312d and 160 of Berlin_1_256).
    for name, row_index, bound in (("den312d", 120, 0.7), ("Berlin_1_256", 160, 0.6)):
        blocked, rows = _rows(shared_data, name, 1)
        row = rows[row_index]
        gp = GridPlanner(blocked)
        c = gp.plan(row["start"], row["goal"], "classic")
        i = gp.plan(row["start"], row["goal"], "improved", **TUNED)
        assert i.expanded < bound * c.expanded, (name, i.expanded, c.expanded)
        assert i.length <= 1.02 * c.length


def test_sign_of_alpha(shared_data):
    # Measured: a positive alpha (heuristic weight below 1 near the goal) expands clearly more
    # than a small negative one (weight above 1). Early exit and shortening off to isolate it.
    for name in ("den312d", "Berlin_1_256"):
        blocked, rows = _rows(shared_data, name, 20)
        gp = GridPlanner(blocked)

        def total(alpha, rows=rows, gp=gp):
            return sum(gp.plan(r["start"], r["goal"], "improved", alpha=alpha, beta=0.0,
                               los_early_exit=False, shorten=False).expanded for r in rows)

        assert total(0.5) > 1.2 * total(-0.25)


def test_alpha_zero_without_extras_is_classic(shared_data):
    blocked, rows = _rows(shared_data, "den312d", 50)
    gp = GridPlanner(blocked)
    for r in rows:
        c = gp.plan(r["start"], r["goal"], "classic")
        i = gp.plan(r["start"], r["goal"], "improved", alpha=0.0, beta=0.0,
                    los_early_exit=False, shorten=False)
        assert i.path == c.path and i.expanded == c.expanded


def test_unshortened_path_is_a_grid_path_up_to_the_sighting():
    blocked = np.zeros((30, 30), dtype=bool)
    blocked[5:25, 15] = True
    res = plan(blocked, (2, 15), (28, 15), "improved", shorten=False, **TUNED)
    steps = [max(abs(b[0] - a[0]), abs(b[1] - a[1])) for a, b in
             zip(res.path, res.path[1:], strict=False)]
    assert all(s == 1 for s in steps[:-1])  # only the last leg is the line of sight
    assert res.saw_goal


def _brute_penalty(blocked, beta, c1, radius, eps, res_m):
    from scipy import ndimage
    labels, n = ndimage.label(blocked, structure=np.ones((3, 3), dtype=int))
    out = np.zeros(blocked.shape)
    rows, cols = blocked.shape
    for r in range(rows):
        for c in range(cols):
            for k in range(1, n + 1):
                cells = np.argwhere(labels == k)
                d = np.hypot(cells[:, 0] - r, cells[:, 1] - c).min()
                if d <= radius:
                    out[r, c] += 1.0 / max(d * res_m, eps * res_m)
    return out * beta / c1 / res_m


@pytest.mark.parametrize("radius", [1.5, 3.0, 20.0])
def test_penalty_field_matches_brute_force(radius):
    rng = np.random.default_rng(3)
    blocked = rng.random((12, 15)) < 0.12
    got = obstacle_penalty(blocked, 0.7, 2.0, radius, 0.1, resolution_m=0.25)
    want = _brute_penalty(blocked, 0.7, 2.0, radius, 0.1, 0.25)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_penalty_field_is_cached_per_grid():
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[4, 4] = True
    gp = GridPlanner(blocked)
    a = gp.penalty_field(1.0, 1.0, 2.0, 0.1)
    b = gp.penalty_field(1.0, 1.0, 2.0, 0.1)
    assert np.shares_memory(a, b)
    assert a[4, 6] == pytest.approx(0.5) and a[4, 7] == 0.0  # radius 2 cells
    # a field passed in is used as given
    field = np.zeros((10, 10))
    field[:, 5] = 100.0
    with_field = gp.plan((0, 0), (9, 0), "improved", penalty=field, penalty_in_g=True)
    assert with_field.found


def test_penalty_in_g_keeps_away_from_obstacles():
    blocked = np.zeros((21, 40), dtype=bool)
    blocked[8:13, 18:22] = True  # a pillar on the straight line
    base = plan(blocked, (2, 10), (37, 10), "classic")
    # Unshortened: line-of-sight pruning ignores o(n) and would pull the path back to the corner.
    far = plan(blocked, (2, 10), (37, 10), "improved", alpha=0.0, beta=5.0,
               influence_radius_cells=4.0, penalty_in_g=True, los_early_exit=False,
               shorten=False)
    assert far.found and far.min_clearance_cells >= 3.0 > base.min_clearance_cells + 1.5
    assert far.length < 1.2 * base.length
