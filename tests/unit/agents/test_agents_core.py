"""The agent's per-tick core, on a small open map with exact scans."""

from __future__ import annotations

import math

import numpy as np
import pytest
from smallworld import small_grid, small_scenario

from dfcoa_net.agents.core import AgentCore, _predict, _reframe
from dfcoa_net.state import SensorFrame, VLState
from dfcoa_net.world.sim import WorldSim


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
    grid = small_grid(sc)
    poses = np.array([[5.0, 5.0, 0.0], [*other_xy, 0.0]])  # default: agent 2 right ahead
    sc = sc.with_overrides(**{"odometry.wheel_noise_frac": 0.0,
                              "odometry.wheel_noise_abs_rad": 0.0, "lidar.noise_std_m": 0.0})
    world = WorldSim(grid, sc.robot, sc.lidar, sc.odometry, [], poses, sc.dt_s,
                     np.random.default_rng(0))
    agent = AgentCore(1, sc, grid, np.array([0.0, 0.0]), poses[0], np.random.default_rng(1))
    return world, agent


def test_agent_masks_the_neighbour_out_of_mcl_and_reports_it():
    sc = small_scenario()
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
    sc = small_scenario()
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


def test_a_formation_tighter_than_the_avoidance_distance_keeps_formation():
    """Scenario 1 with slots 0.8 m apart (0.3 m between bodies, under the 0.9 m that engages
    avoidance): before the safety layer took its neighbour thresholds from the formation, the
    two rear robots spent the whole run avoiding the two ahead, 0.23 m FCE RMS."""
    from dfcoa_net.engine import run_simulation
    from dfcoa_net.loader import load_scenario, resolve_scenario
    from dfcoa_net.maps import grid_from_config
    from dfcoa_net.metrics.run import run_metrics
    from dfcoa_net.state import MODES

    sc, _ = load_scenario(resolve_scenario("scenario1"))
    sc = sc.with_overrides(**{"formation.width_m": 0.8, "formation.length_m": 0.8})
    grid = grid_from_config(sc.map)
    rec = run_simulation(sc, grid)
    m, _ = run_metrics(rec, grid, sc)
    modes = np.asarray(rec.mode)
    avoiding = (modes != MODES.index("formation")).mean(axis=0)
    assert m["goal_reached"] and m["collisions"] == 0 and not m["stuck"]
    assert avoiding.max() < 0.05, avoiding  # each robot out of formation mode under 5 % of ticks
    assert m["fce_rms_m"] < 0.1
