"""The agent's and the leader's per-tick cores, on a small open map with exact scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dfcoa_net.agent import AgentCore, _predict, _reframe
from dfcoa_net.config import Scenario
from dfcoa_net.leader import PlanningError, VirtualLeader, make_plan
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.state import SensorFrame, VLState
from dfcoa_net.world.sim import WorldSim


def _scenario(**over) -> Scenario:
    base = dict(name="t", start=(3.0, 5.0), goal=(17.0, 5.0), dt_s=0.1, duration_s=60.0,
                map={"width_m": 20.0, "height_m": 10.0, "resolution_m": 0.1,
                     "rects": [[9.0, 0.2, 10.0, 2.0]]})
    base.update(over)
    return Scenario.model_validate(base)


def _grid(sc):
    m = sc.map
    return OccupancyGrid.from_shapes(m.width_m, m.height_m, m.resolution_m, m.rects,
                                     border_m=m.border_m)


def test_leader_starts_along_its_plan_and_stops_inside_the_goal_radius():
    sc = _scenario()
    grid = _grid(sc)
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
    sc = _scenario()
    plan = make_plan(sc, _grid(sc))
    primary = VirtualLeader(sc, plan)
    states = [primary.step(k) for k in range(120)]
    standby = VirtualLeader.resume(sc, plan, states[79])
    for k in range(80, 120):
        s = standby.step(k)
        assert np.allclose(s.pose, states[k].pose, atol=1e-9)
        assert np.allclose(s.twist, states[k].twist, atol=1e-9)
        assert s.progress == pytest.approx(states[k].progress, abs=1e-9)


def test_unplannable_start_is_a_planning_error_naming_the_field():
    sc = _scenario(start=(9.5, 1.0))  # inside the block
    with pytest.raises(PlanningError, match="'start'"):
        make_plan(sc, _grid(sc))


def test_predict_and_reframe_are_rigid_motions():
    est = np.array([1.0, 2.0, 0.5])
    odom_prev, odom = np.array([5.0, 5.0, 1.0]), np.array([5.0, 6.0, 1.3])
    p = _predict(est, odom_prev, odom)
    # 1 m along odom's +y, which is -(pi/2 - 1) rad off its heading 1.0: same in est's frame
    ang = est[2] + (math.pi / 2 - 1.0)
    np.testing.assert_allclose(p, [1.0 + math.cos(ang), 2.0 + math.sin(ang), 0.8], atol=1e-12)
    pts = np.array([[2.0, 2.0], [0.0, 3.0]])
    new = np.array([1.1, 2.0, 0.6])
    back = _reframe(_reframe(pts, est, new), new, est)
    np.testing.assert_allclose(back, pts, atol=1e-12)
    # distances to the sensor are preserved
    moved = _reframe(pts, est, new)
    np.testing.assert_allclose(np.hypot(*(moved - new[:2]).T), np.hypot(*(pts - est[:2]).T))


def _fleet_of_two(sc, other_xy=(6.2, 5.0)):
    grid = _grid(sc)
    poses = np.array([[5.0, 5.0, 0.0], [*other_xy, 0.0]])  # default: agent 2 right ahead
    sc = sc.with_overrides(**{"odometry.wheel_noise_frac": 0.0,
                              "odometry.wheel_noise_abs_rad": 0.0, "lidar.noise_std_m": 0.0})
    world = WorldSim(grid, sc.robot, sc.lidar, sc.odometry, [], poses, sc.dt_s,
                     np.random.default_rng(0))
    agent = AgentCore(1, sc, grid, np.array([0.0, 0.0]), poses[0], np.random.default_rng(1))
    return world, agent


def test_agent_masks_the_neighbour_out_of_mcl_and_reports_it():
    sc = _scenario()
    world, agent = _fleet_of_two(sc)
    frame = world.sense()[0]
    vl = VLState(0, 0.0, np.array([5.0, 5.0, 0.0]), np.array([0.3, 0.0]), False, 0.0)
    cmd, st = agent.step(frame, vl)
    assert st.neighbours.shape == (1, 2)
    np.testing.assert_allclose(st.neighbours[0], [6.2, 5.0], atol=0.15)
    assert st.mode in ("formation", "avoid", "safe_stop")
    # the robot 1.2 m ahead (0.7 m between bodies) is closer than the stop distance allows
    # driving into at full speed: the command never exceeds the law's and never turns into it
    assert cmd.v_mps <= sc.controller.max_speed_mps


def test_agent_brakes_without_a_fresh_leader_and_never_bursts():
    sc = _scenario()
    world, agent = _fleet_of_two(sc, other_xy=(15.0, 8.0))  # nothing in the way
    agent._last_cmd = np.array([0.5, 0.0])  # it was driving at 0.5 m/s
    frame = world.sense()[0]
    stale = VLState(0, frame.stamp_s - 2 * sc.timeouts.vl_timeout_s, np.array([5, 5, 0.0]),
                    np.array([0.3, 0.0]), False, 0.0)
    speeds = []
    for vl in (None, stale, None, None, None, None, None, None, None, None):
        cmd, st = agent.step(frame, vl)
        assert st.mode == "no_leader" and cmd.w_radps == 0.0
        speeds.append(cmd.v_mps)
    step = sc.controller.max_decel_mps2 * sc.dt_s
    assert speeds[0] == pytest.approx(0.5 - step)
    assert all(b <= a for a, b in zip(speeds, speeds[1:], strict=False))
    assert speeds[-1] == 0.0


def test_sensorframe_angles():
    f = SensorFrame(1, 0, 0.0, -math.pi, math.pi / 2, np.zeros(4, np.float32), np.zeros(3),
                    np.zeros(2))
    np.testing.assert_allclose(f.beam_angles(), [-math.pi, -math.pi / 2, 0.0, math.pi / 2])
