"""The mission's stop rule (``dfcoa_net.fleet.StopRule``): the VL's goal, or the formation's."""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.fleet import StopRule
from dfcoa_net.state import VLState


def _vl(goal: bool) -> VLState:
    return VLState(0, 0.0, np.zeros(3), np.zeros(2), goal, 1.0 if goal else 0.0)


def _sc(**kw) -> Scenario:  # goal at (10, 0); radius 0.5 + tau_c 0.5; dt 0.1 s, settle 3 s
    return Scenario(name="t", start=(0.0, 0.0), goal=(10.0, 0.0), duration_s=100.0, **kw)


def _end(rule: StopRule, centroid_x) -> tuple[int, str]:
    """Run ticks with the VL at its goal from tick 0 and every robot at ``centroid_x(k)``."""
    for k in range(rule.n_ticks):
        poses = np.array([[centroid_x(k) - 0.5, 0.5, 0.0], [centroid_x(k) + 0.5, -0.5, 0.0]])
        if rule.done_after(k, _vl(True), poses, np.array([True, True])):
            return k, rule.reason
    raise AssertionError("never ended")


def test_the_paper_run_ends_settle_s_after_the_vl_whatever_the_formation_does():
    assert _end(StopRule(_sc()), lambda k: 0.0) == (30, "goal")


def test_with_goal_wait_the_run_waits_for_the_formations_centroid():
    arrives = lambda k: min(5.0 + 0.05 * k, 10.0)  # noqa: E731 - at 9.0 m (1 m off) on tick 80
    assert _end(StopRule(_sc(goal_wait_s=60.0)), arrives) == (110, "goal")
    # one that never arrives: the wait is capped, then settle_s as before
    assert _end(StopRule(_sc(goal_wait_s=20.0)), lambda k: 0.0) == (230, "goal")
    # a dead robot is no part of the centroid: the live one at the goal ends the wait
    rule = StopRule(_sc(goal_wait_s=60.0))
    poses = np.array([[10.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    ends = [rule.done_after(k, _vl(True), poses, np.array([True, False])) for k in range(31)]
    assert ends.index(True) == 30 and rule.reason == "goal"


def test_a_formation_that_drifts_out_while_settling_is_waited_for_again():
    """In at tick 10, out again at 20 (inside the settle time), back for good at 50: the run
    ends settle_s after 50, not after 10."""
    inside = lambda k: 10.0 if 10 <= k < 20 or k >= 50 else 8.0  # noqa: E731
    assert _end(StopRule(_sc(goal_wait_s=60.0)), inside) == (80, "goal")
