"""A patrol: legs planned with improved A*, a cycle driven round forever, laps counted."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.config import LeaderConfig
from dfcoa_net.leader.core import PlanningError, VirtualLeader, make_plan, patrol_of
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config


def _patrol(name: str):
    sc, base = load_scenario(resolve_scenario(name))
    sc = sc.with_overrides(**{"leader.waypoints": [list(p) for p in sc.leader.patrol],
                              "leader.loop": True})
    return sc, grid_from_config(sc.map, base)


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "open40"])
def test_every_bundled_patrol_plans_and_closes_its_cycle(name):
    sc, grid = _patrol(name)
    plan = make_plan(sc, grid)
    cycle = patrol_of(sc, plan).cycle(plan)
    w1 = np.array(sc.leader.waypoints[0])
    assert np.allclose(plan.waypoints[0], sc.start)
    assert np.allclose(cycle[0], w1) and np.allclose(cycle[-1], w1)  # a closed loop
    for w in sc.leader.waypoints:  # the cycle passes every patrol point
        assert np.min(np.hypot(*(cycle - np.array(w)).T)) < 1e-9
    assert plan.length_m > np.sum(np.hypot(*np.diff(cycle, axis=0).T)) - 1e-6


def test_a_looping_leader_counts_laps_and_never_reaches_a_goal():
    sc, grid = _patrol("scenario1")
    plan = make_plan(sc, grid)
    cycle = patrol_of(sc, plan).cycle(plan)
    lap_m = float(np.sum(np.hypot(*np.diff(cycle, axis=0).T)))
    vl = VirtualLeader(sc, plan)
    starts: dict[int, int] = {}
    states = []
    for k in range(int(3.5 * plan.length_m / sc.leader.desired_speed_mps / sc.dt_s)):
        s = vl.step(k, due_s=100.0 + k)
        states.append(s)
        starts.setdefault(s.lap, k)
    assert not any(s.goal_reached for s in states)
    assert all(s.twist[0] > 0 for s in states)  # it never stops
    assert sorted(starts)[:3] == [0, 1, 2]
    lap_s = (starts[2] - starts[1]) * sc.dt_s
    # round the cycle at the desired speed (pure pursuit cuts the corners a little)
    assert 0.85 * lap_m / sc.leader.desired_speed_mps < lap_s < 1.1 * lap_m / 0.3
    assert states[5].due_s == 105.0 and 0.0 <= min(s.progress for s in states)
    # a standby that resumes from a lap-2 state carries on round the cycle, on lap 2
    last = next(s for s in states if s.lap == 2)
    twin = VirtualLeader.resume(sc, plan, last)
    assert twin.lap == 2 and twin.step(last.tick + 1).lap == 2


def test_a_patrol_point_inside_an_obstacle_names_the_field():
    sc, grid = _patrol("scenario1")
    bad = sc.with_overrides(**{"leader.waypoints": [[30.0, 12.0], [16.0, 8.0]]})  # a block
    with pytest.raises(PlanningError, match=r"leader\.waypoints\[0\.\.1\]"):
        make_plan(bad, grid)


def test_loop_needs_a_cycle():
    with pytest.raises(ValueError, match="at least 2 leader.waypoints"):
        LeaderConfig(waypoints=[(1.0, 2.0)], loop=True)
