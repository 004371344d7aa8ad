"""The virtual leader's core: plan, pursue, stop in the goal radius, resume from a state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from smallworld import small_grid, small_scenario

from dfcoa_net.leader.core import PlanningError, VirtualLeader, make_plan


def test_leader_starts_along_its_plan_and_stops_inside_the_goal_radius():
    sc = small_scenario()
    grid = small_grid(sc)
    vl = VirtualLeader(sc, make_plan(sc, grid))
    first = vl.step(0)
    assert first.tick == 0 and first.twist[0] == pytest.approx(sc.leader.desired_speed_mps)
    d = vl.plan.waypoints[1] - vl.plan.waypoints[0]
    assert first.pose[2] == pytest.approx(math.atan2(d[1], d[0]))
    states = [vl.step(k) for k in range(1, 700)]
    done = [s for s in states if s.goal_reached]
    assert done, "the leader never reached the goal"
    assert np.hypot(*(done[0].pose[:2] - np.array(sc.goal))) <= sc.leader.goal_radius_m
    assert all(s.twist[0] == 0.0 and s.twist[1] == 0.0 for s in done)
    assert done[-1].progress == 1.0


def test_a_resumed_leader_carries_on_where_the_primary_stopped():
    # the hot standby's takeover: from the last published VL(k) it must produce what the
    # primary would have produced from VL(k+1) on (same plan, pose and progress)
    sc = small_scenario()
    plan = make_plan(sc, small_grid(sc))
    primary = VirtualLeader(sc, plan)
    states = [primary.step(k) for k in range(120)]
    standby = VirtualLeader.resume(sc, plan, states[79])
    for k in range(80, 120):
        s = standby.step(k)
        assert np.allclose(s.pose, states[k].pose, atol=1e-9)
        assert np.allclose(s.twist, states[k].twist, atol=1e-9)
        assert s.progress == pytest.approx(states[k].progress, abs=1e-9)


def test_unplannable_start_is_a_planning_error_naming_the_field():
    sc = small_scenario(start=(9.5, 1.0))  # inside the block
    with pytest.raises(PlanningError, match="'start'"):
        make_plan(sc, small_grid(sc))


