"""The corrected formation law (docs/design.md section 6, paper Eq. 15-28)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dfcoa_net.config import ControllerConfig
from dfcoa_net.control.law import (
    formation_law,
    l_dot,
    lyapunov,
    relative_position,
    saturate,
    tracking_point,
)
from dfcoa_net.geometry import integrate_unicycle

UNSAT = ControllerConfig(max_speed_mps=1e3, max_angular_speed_radps=1e3, allow_reverse=True)


def _simulate(cfg, start, slot, vl_twist_fn, dt, t_end, vl0=(0.0, 0.0, 0.3)):
    """Exact unicycle integration of follower and VL under zero-order hold; returns a log."""
    p, vl = np.array(start, float), np.array(vl0, float)
    log = {"V": [], "sat": [], "e": []}
    for k in range(int(round(t_end / dt))):
        tw = np.asarray(vl_twist_fn(k * dt), float)
        o = formation_law(p, vl, tw, slot, cfg)
        log["V"].append(lyapunov([o.e_x, o.e_y]))
        log["sat"].append(o.saturated)
        log["e"].append((o.e_x, o.e_y))
        p = integrate_unicycle(p, (o.v, o.w), dt)
        vl = integrate_unicycle(vl, tw, dt)
    return {k: np.array(v) for k, v in log.items()}


def test_l_dot_matches_finite_differences_along_trajectory():
    d = 0.98
    dt = 2e-4
    p, vl = np.array([1.0, -2.0, 0.4]), np.array([0.5, 0.5, -0.7])
    ts = np.arange(0.0, 2.0, dt)
    tw_f = np.column_stack([0.4 + 0.3 * np.sin(ts), 0.8 * np.cos(1.3 * ts)])
    tw_l = np.column_stack([0.3 + 0.1 * ts, -0.5 + 0.4 * np.sin(2 * ts)])
    poses, vls = [], []
    for k in range(len(ts)):
        poses.append(p)
        vls.append(vl)
        p = integrate_unicycle(p, tw_f[k], dt)
        vl = integrate_unicycle(vl, tw_l[k], dt)
    poses, vls = np.array(poses), np.array(vls)
    ls = relative_position(poses, vls, d)
    closed = l_dot(poses, vls, tw_f, tw_l, d)
    fd = (ls[2:] - ls[:-2]) / (2 * dt)
    # the closed form at sample k vs the central difference around it (ZOH: one-sided kinks are
    # O(dt), so compare with a tolerance well above that)
    np.testing.assert_allclose(fd, closed[1:-1], atol=1e-3)
    assert np.abs(closed).max() > 0.1  # a non-trivial trajectory


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=7, max_size=7))
def test_law_imposes_error_dynamics(vals):
    """With the raw command, l_dot = (k1 e_x, k2 e_y), i.e. e_dot = -K e exactly."""
    x, y, th, thl, vl, wl, sx = vals
    pose, vl_pose, vl_tw = np.array([x, y, th]), np.array([0.2, -0.1, thl]), np.array([vl, wl])
    slot = np.array([sx, -0.5])
    o = formation_law(pose, vl_pose, vl_tw, slot, UNSAT)
    ld = l_dot(pose, vl_pose, np.array([o.v_raw, o.w_raw]), vl_tw, UNSAT.tracking_offset_m)
    np.testing.assert_allclose(ld, [UNSAT.k1 * o.e_x, UNSAT.k2 * o.e_y], atol=1e-9)
    l = relative_position(pose, vl_pose, UNSAT.tracking_offset_m)
    np.testing.assert_allclose([o.e_x, o.e_y], slot + [UNSAT.tracking_offset_m, 0] - l, atol=1e-12)


def test_zero_error_at_slot_with_vl_heading():
    cfg = ControllerConfig()
    vl_pose = np.array([3.0, 4.0, 0.7])
    slot = np.array([-1.0, 1.0])
    c, s = math.cos(0.7), math.sin(0.7)
    pose = np.array([3.0 + c * -1.0 - s * 1.0, 4.0 + s * -1.0 + c * 1.0, 0.7])
    o = formation_law(pose, vl_pose, np.array([0.3, 0.0]), slot, cfg)
    assert abs(o.e_x) < 1e-12 and abs(o.e_y) < 1e-12
    assert o.v == pytest.approx(0.3) and o.w == pytest.approx(0.0, abs=1e-12)


def test_the_paper_law_as_printed_rests_d_behind_the_slot():
    """``law = "paper"`` drives the tracking point (not the centre) onto the slot: at the slot
    it sees an error of -d along the VL's axis, and it rests where the centre is d behind."""
    cfg = ControllerConfig(law="paper")
    d, th = cfg.tracking_offset_m, 0.7
    vl_pose, slot = np.array([3.0, 4.0, th]), np.array([-1.0, 1.0])
    c, s = math.cos(th), math.sin(th)
    at_slot = np.array([3.0 + c * -1.0 - s * 1.0, 4.0 + s * -1.0 + c * 1.0, th])
    o = formation_law(at_slot, vl_pose, np.array([0.3, 0.0]), slot, cfg)
    assert o.e_x == pytest.approx(-d) and abs(o.e_y) < 1e-12
    behind = at_slot - np.array([d * c, d * s, 0.0])
    o = formation_law(behind, vl_pose, np.array([0.3, 0.0]), slot, cfg)
    assert abs(o.e_x) < 1e-12 and abs(o.e_y) < 1e-12 and o.v == pytest.approx(0.3)
    # and in closed loop it converges there: the centre's error is d, the law's is 0
    log = _simulate(cfg, [-2.0, 1.5, 1.0], np.array([-1.0, -1.0]), lambda t: (0.3, 0.0), 0.1,
                    60.0)
    assert np.linalg.norm(log["e"][-1]) < 1e-3


@pytest.mark.parametrize("dt", [0.01, 0.05, 0.1])
@pytest.mark.parametrize("w_l", [0.0, 0.25])
def test_closed_loop_converges_unsaturated(dt, w_l):
    log = _simulate(UNSAT, [-2.0, 1.5, 1.0], np.array([-1.0, -1.0]),
                    lambda t: (0.5, w_l), dt, 25.0)
    assert np.linalg.norm(log["e"][-1]) < 1e-3
    V = log["V"]
    # monotone decrease until numerical noise (no saturation is possible with these limits)
    above = V[:-1] > 1e-12
    assert np.all(np.diff(V)[above] < 0)


@pytest.mark.parametrize("start", [[-2.0, 1.5, 1.0], [3.0, 3.0, 3.0], [1.0, -2.0, -2.0]])
@pytest.mark.parametrize("w_l", [0.0, 0.2])
def test_closed_loop_converges_with_paper_limits(start, w_l):
    cfg = ControllerConfig()  # paper gains, 0.6 m/s, 1.5 rad/s, no reverse
    log = _simulate(cfg, start, np.array([-1.0, -1.0]), lambda t: (0.3, w_l), 0.1, 60.0)
    assert np.linalg.norm(log["e"][-1]) < 1e-3
    assert log["sat"].any()  # the start is far enough to saturate
    V, sat = log["V"], log["sat"]
    last_sat = np.where(sat)[0].max()
    tail = V[last_sat + 1 :]
    # monotone once saturation is over, down to the zero-order hold's O(dt^2) floor (a turning VL
    # with the robot's heading still settling leaves a residual of order 1e-4 m at dt = 0.1)
    tail = tail[: np.argmax(tail < 1e-6)] if (tail < 1e-6).any() else tail
    assert len(tail) > 10 and np.all(np.diff(tail) < 0)


def test_v_dot_matches_lyapunov_derivative():
    cfg = UNSAT
    pose, vl, tw = np.array([0.3, 1.2, -0.4]), np.array([0.0, 0.0, 0.2]), np.array([0.4, 0.3])
    slot = np.array([-1.0, 1.0])
    h = 1e-5
    o = formation_law(pose, vl, tw, slot, cfg)
    o2 = formation_law(integrate_unicycle(pose, (o.v, o.w), h), integrate_unicycle(vl, tw, h),
                       tw, slot, cfg)
    v_dot = (lyapunov([o2.e_x, o2.e_y]) - lyapunov([o.e_x, o.e_y])) / h
    expected = -cfg.k1 * o.e_x**2 - cfg.k2 * o.e_y**2
    assert v_dot == pytest.approx(expected, rel=1e-3)


def test_saturation_keeps_turning_direction_and_ratio():
    cfg = ControllerConfig(max_speed_mps=0.6, max_angular_speed_radps=1.5)
    v, w = saturate(2.0, -3.0, cfg)
    assert v <= 0.6 + 1e-12 and abs(w) <= 1.5 + 1e-12 and w < 0
    assert v / w == pytest.approx(2.0 / -3.0)
    v, w = saturate(-1.0, 0.5, cfg)  # no reverse: wait and turn as asked
    assert v == 0.0 and w == pytest.approx(0.5)
    v, w = saturate(-1.0, 0.5, cfg.model_copy(update={"allow_reverse": True}))
    assert v == pytest.approx(-0.6) and w == pytest.approx(0.3)
    v, w = saturate(0.2, 0.1, cfg)
    assert (v, w) == (0.2, 0.1)


def test_tracking_point_geometry():
    np.testing.assert_allclose(tracking_point(np.array([1.0, 2.0, math.pi / 2]), 0.5), [1.0, 2.5],
                               atol=1e-12)
    assert lyapunov([3.0, 4.0]) == pytest.approx(12.5)
