"""The bundled scenarios keep the issue's promises about their maps (paper section 5.2)."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.leader.core import make_plan
from dfcoa_net.loader import load_scenario
from dfcoa_net.maps import grid_from_config


def _load(configs_dir, name):
    sc, base = load_scenario(configs_dir / f"{name}.toml")
    grid = grid_from_config(sc.map, base)
    return sc, grid, make_plan(sc, grid)


def _free_run(grid, p, u, max_m=6.0, step_m=0.05):
    """Distance from p along unit vector u to the first blocked cell."""
    s = np.arange(step_m, max_m, step_m)
    blocked = grid.is_blocked_world(p[None, :] + s[:, None] * u[None, :])
    return float(s[np.argmax(blocked)]) if blocked.any() else max_m


def narrow_gaps(grid, waypoints, limit_m, step_m=0.1):
    """Count the stretches of the path where the free width across it is under ``limit_m``."""
    narrow = []
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        d = b - a
        n = max(int(np.hypot(*d) / step_m), 1)
        u = d / np.hypot(*d)
        left = np.array([-u[1], u[0]])
        for t in np.linspace(0, 1, n, endpoint=False):
            p = a + t * d
            narrow.append(_free_run(grid, p, left) + _free_run(grid, p, -left) < limit_m)
    runs = np.diff(np.concatenate([[0], np.array(narrow, int), [0]]))
    return int((runs == 1).sum())


@pytest.mark.parametrize("name", ["scenario1", "scenario2"])
def test_two_narrow_gaps_on_the_leaders_path(configs_dir, name):
    sc, grid, plan = _load(configs_dir, name)
    assert plan.stats.found
    limit = 1.5 * sc.formation.width_m
    assert narrow_gaps(grid, plan.waypoints, limit) >= 2


def test_scenario1_is_dense_around_the_start_and_blocks_the_straight_line(configs_dir):
    sc, grid, _ = _load(configs_dir, "scenario1")
    assert grid.components[1] - 1 >= 10  # minus the border walls
    start = np.array(sc.start)
    sides = [_free_run(grid, start, np.array(u, float), max_m=3.01)
             for u in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    assert sum(d <= 3.0 for d in sides) >= 2
    line = start + np.linspace(0, 1, 500)[:, None] * (np.array(sc.goal) - start)
    assert grid.is_blocked_world(line).any()


def test_scenario2_has_six_obstacles_and_the_disturbance(configs_dir):
    sc, grid, _ = _load(configs_dir, "scenario2")
    assert grid.components[1] - 1 == 6
    assert (grid.width_m, grid.height_m) == (35.0, 30.0)
    d = sc.disturbances[0]
    assert d.agent == 1 and (d.t_start_s, d.t_end_s) == (0.0, 18.0)
