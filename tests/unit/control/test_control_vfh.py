"""Improved VFH* (Algorithm 1, Eq. 29, Table 2) and the safety filter around the formation law."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dfcoa_net.config import ControllerConfig, RobotConfig, VfhConfig
from dfcoa_net.control.neighbours import scan_to_map
from dfcoa_net.control.vfh import (
    SafetyFilter,
    VfhStar,
    add_repulsion,
    corridor_clearance,
    polar_histogram,
    sector_centres,
    sector_of,
    select_direction,
    swept_mask,
)
from dfcoa_net.geometry import integrate_unicycle, wrap_angle

ROBOT = RobotConfig()
CTL = ControllerConfig()
EMPTY = np.zeros((0, 2))


def _scan_points(raycast, pose, **shapes):
    r, amin, inc = raycast(pose, **shapes)
    pts, valid = scan_to_map(r, amin, inc, pose)
    return pts[valid]


def test_sectors_follow_algorithm1_rounding():
    n = 8
    np.testing.assert_allclose(sector_centres(n)[:3], [0, math.pi / 4, math.pi / 2])
    assert sector_of(0.0, n) == 0
    assert sector_of(math.pi / 4 + 0.3, n) == 1
    assert sector_of(-math.pi / 2, n) == 6
    assert sector_of(math.pi, n) == sector_of(-math.pi, n) == 4


def test_histogram_values_on_hand_made_points():
    pts = np.array([[2.0, 0.0], [0.0, 1.0], [0.0, 0.5], [-1.0, -1.0], [5.0, 0.0]])
    h = polar_histogram(pts, 8, distance_limit_m=3.0)
    expected = np.zeros(8)
    expected[0] = 1 / 4  # (2, 0); (5, 0) is beyond the distance limit
    expected[2] = 1 / 1 + 1 / 0.25  # two points at bearing 90 deg
    expected[5] = 1 / 2  # (-1, -1) at -135 deg
    np.testing.assert_allclose(h, expected)


def test_repulsion_added_at_neighbour_sector():
    h0 = np.zeros(72)
    nb = np.array([[1.0, 1.0], [0.0, -3.0]])  # at 45 deg inside d_safe; at -90 deg outside
    h = add_repulsion(h0, nb, d_safe_m=1.6, gain=3.5)
    k = sector_of(math.pi / 4, 72)
    assert h[k] == pytest.approx(3.5 * (1.6 - math.sqrt(2)))
    assert np.count_nonzero(h) == 1
    assert np.all(h0 == 0)  # input untouched


def test_binary_histogram_hysteresis():
    cfg = VfhConfig(profile="tuned", num_sectors=4, threshold_low=3.0, threshold_high=8.0)
    v = VfhStar(cfg, 0.25)
    seq = [(10.0, True), (5.0, True), (2.0, False), (5.0, False), (8.5, True), (3.0, True)]
    for value, blocked in seq:
        b = v.update_binary(np.array([value, 0.0, 0.0, 0.0]))
        assert bool(b[0]) is blocked, value
        assert not b[1:].any()


def test_swept_mask_masks_only_directions_that_lead_into_something():
    n = 72  # 5 deg sectors
    centres = sector_centres(n)
    # a point 1 m ahead, body radius 0.35 m, reach 0.9 m: directions whose swept disk reaches it
    # within 0.9 m of travel are those with |y| = sin(a) < 0.35 and x - sqrt(r^2 - y^2) < 0.9
    m = swept_mask(np.array([[1.0, 0.0]]), n, radius_m=0.35, reach_m=0.9)
    expect = (np.abs(np.sin(centres)) < 0.35) & (np.cos(centres) > 0)
    np.testing.assert_array_equal(m, expect)
    # beyond the reach nothing is masked
    assert not swept_mask(np.array([[1.5, 0.0]]), n, 0.35, 0.9).any()
    # a point behind masks nothing forward, but its own direction
    m = swept_mask(np.array([[-0.8, 0.0]]), n, 0.35, 0.9)
    assert m[36] and not m[0]
    # a point already inside the radius masks the directions toward it, never those away
    m = swept_mask(np.array([[0.3, 0.0]]), n, 0.35, 0.9)
    assert m[0] and m[10] and not m[36] and not m[20]
    # a parallel wall 0.55 m to the left: straight ahead and 10 deg toward it stay free,
    # 15 deg toward it is masked (contact after 0.2 / sin(15 deg) = 0.77 m < 0.9 m)
    wall = np.column_stack([np.linspace(-2, 3, 200), np.full(200, 0.55)])
    m = swept_mask(wall, n, 0.35, 0.9)
    assert not m[0] and not m[2] and m[3] and not m[-3]
    # a gap: two posts 0.5 m ahead, 1.0 m apart -> the robot (0.7 m wide with margin) fits
    posts = np.array([[0.5, 0.5], [0.5, -0.5]])
    assert not swept_mask(posts, n, 0.35, 0.9)[0]
    posts = np.array([[0.5, 0.3], [0.5, -0.3]])  # 0.6 m apart: it does not
    assert swept_mask(posts, n, 0.35, 0.9)[0]


def test_cost_j_selection():
    n = 8
    c = sector_centres(n)
    free = np.ones(n, dtype=bool)
    h = np.zeros(n)
    # goal term dominates: the sector nearest the goal bearing
    th, k = select_direction(h, free, theta_goal=1.7, theta_r=0.0, alpha=1, beta=5, gamma=0.1)
    assert k == 2 and th == pytest.approx(c[2])
    # turn term dominates: stay near the heading
    _, k = select_direction(h, free, theta_goal=1.7, theta_r=-0.8, alpha=1, beta=0.1, gamma=5)
    assert k == 7
    # obstacle density: a dense but free goal sector loses against a clean neighbour sector
    h[2] = 10.0
    _, k = select_direction(h, free, theta_goal=math.pi / 2, theta_r=0.0, alpha=1, beta=5,
                            gamma=0)
    assert k in (1, 3)
    # blocked sectors are never chosen; none free -> nan
    free[:] = False
    free[6] = True
    _, k = select_direction(h, free, theta_goal=math.pi / 2, theta_r=0.0, alpha=1, beta=5,
                            gamma=2)
    assert k == 6
    th, k = select_direction(h, np.zeros(n, bool), 0.0, 0.0, 1, 1, 1)
    assert math.isnan(th) and k == -1


def test_corridor_clearance_geometry():
    pts = np.array([[1.0, 0.0], [0.6, 0.5], [-0.5, 0.0], [0.4, 0.2]])
    # along +x, body r = 0.25, corridor half width 0.25: (1,0) -> 0.75; (0.4,0.2) -> 0.4-0.15
    expected = 0.4 - math.sqrt(0.25**2 - 0.2**2)
    assert corridor_clearance(pts, 0.0, 0.25, 0.25) == pytest.approx(expected)
    assert corridor_clearance(pts[:1], 0.0, 0.25, 0.25) == pytest.approx(0.75)
    assert corridor_clearance(pts, math.pi, 0.25, 0.25) == pytest.approx(0.25)
    assert corridor_clearance(EMPTY, 0.0, 0.25, 0.25) == math.inf


@pytest.mark.parametrize("profile", ["paper", "tuned"])
def test_filter_passes_formation_command_when_clear(profile, raycast):
    f = SafetyFilter(VfhConfig(profile=profile), ROBOT, CTL)
    pose = np.array([5.0, 5.0, 0.3])
    # far walls, neighbours abreast 2 m left and right (their bodies in the scan too)
    nb = np.array([[5.0 - 2 * math.sin(0.3), 5.0 + 2 * math.cos(0.3)],
                   [5.0 + 2 * math.sin(0.3), 5.0 - 2 * math.cos(0.3)]])
    pts = _scan_points(raycast, pose, circles=[(*p, 0.25) for p in nb],
                       boxes=[(0, 0, 10, 0.1), (0, 9.9, 10, 10), (0, 0, 0.1, 10), (9.9, 0, 10, 10)])
    for v, w in [(0.3, 0.0), (0.6, 0.4), (0.45, -0.7), (0.0, 0.0)]:
        out = f.step(pose, pts, nb, EMPTY, v, w, np.array([8.0, 6.0]))
        assert out.mode == "formation"
        assert (out.v, out.w) == (v, w)
        assert out.min_clearance_m == pytest.approx(2.0 - 0.5, abs=0.02)


@pytest.mark.parametrize("profile", ["paper", "tuned"])
def test_wall_dead_ahead_never_driven_into(profile, raycast):
    wall = (3.0, -5.0, 3.2, 5.0)
    f = SafetyFilter(VfhConfig(profile=profile), ROBOT, CTL)
    pose = np.array([0.0, 0.0, 0.0])
    target = np.array([6.0, 0.0])  # behind the wall: the formation keeps pushing into it
    modes = set()
    for _ in range(200):
        pts = _scan_points(raycast, pose, boxes=[wall])
        v_cmd, w_cmd = 0.6, 0.0
        out = f.step(pose, pts, EMPTY, EMPTY, v_cmd, w_cmd, target)
        modes.add(out.mode)
        gap_before = 3.0 - pose[0] - ROBOT.body_radius_m
        if out.mode != "formation":
            ahead = corridor_clearance(pts - pose[:2], pose[2], ROBOT.body_radius_m,
                                       ROBOT.body_radius_m)
            if ahead < f.cfg.stop_distance_m:
                assert out.v <= 0.0
        pose = integrate_unicycle(pose, (out.v, out.w), 0.1)
        assert 3.0 - pose[0] > ROBOT.body_radius_m, "touched the wall"
        assert gap_before > 0
    assert modes & {"avoid", "safe_stop"}


def test_wall_too_close_is_safe_stop():
    f = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL)
    ys = np.linspace(-3, 3, 121)
    wall = np.column_stack([np.full_like(ys, 0.5), ys])  # 0.25 m free travel < stop 0.35
    out = f.step(np.zeros(3), wall, EMPTY, EMPTY, 0.5, 0.0, np.array([5.0, 0.0]))
    assert out.mode == "safe_stop" and out.v == 0.0
    assert out.forward_clearance_m == pytest.approx(0.25)
    # unmapped points alone (not in points_map) still stop the robot
    f.reset()
    out = f.step(np.zeros(3), EMPTY, EMPTY, wall, 0.5, 0.0, np.array([5.0, 0.0]))
    assert out.v == 0.0 and out.mode == "safe_stop"


def test_a_robot_that_brakes_slowly_keeps_its_stopping_distance():
    """With an acceleration limit the filter holds |v| <= sqrt(2 a (gap - stop)): the robot can
    always stop short of the stop distance; the ideal robot is only ramped down."""
    target, ahead = np.array([5.0, 0.0]), np.array([[1.2, 0.0]])  # a neighbour 0.7 m ahead
    ideal = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL)
    slow = SafetyFilter(VfhConfig(profile="tuned"), RobotConfig(max_accel_mps2=0.1), CTL)
    v_ideal = ideal.step(np.zeros(3), EMPTY, ahead, EMPTY, 0.5, 0.0, target).v
    v_slow = slow.step(np.zeros(3), EMPTY, ahead, EMPTY, 0.5, 0.0, target).v
    gap = 1.2 - 2 * ROBOT.body_radius_m
    assert v_ideal == pytest.approx(0.5 * (gap - 0.35) / (0.9 - 0.35))
    assert v_slow == pytest.approx(math.sqrt(2 * 0.1 * (gap - 0.35))) and v_slow < v_ideal


def test_slows_down_behind_close_neighbour():
    f = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL)
    target = np.array([5.0, 0.0])
    # centres only (no scan points), straight ahead: gap = d - 2r
    out = f.step(np.zeros(3), EMPTY, np.array([[1.2, 0.0]]), EMPTY, 0.5, 0.0, target)
    gap = 1.2 - 0.5
    expected = 0.5 * (gap - 0.35) / (0.9 - 0.35)
    assert out.v == pytest.approx(expected)
    out = f.step(np.zeros(3), EMPTY, np.array([[0.8, 0.0]]), EMPTY, 0.5, 0.0, target)
    assert out.v == 0.0 and out.mode == "safe_stop"
    out = f.step(np.zeros(3), EMPTY, np.array([[0.8, 1.5]]), EMPTY, 0.5, 0.0, target)
    assert out.v == 0.5  # beside, not ahead


def test_avoid_releases_with_hysteresis():
    cfg = VfhConfig(profile="tuned")
    f = SafetyFilter(cfg, ROBOT, CTL)
    pose, target = np.zeros(3), np.array([5.0, 0.0])
    post = lambda x: np.array([[x, 0.0]])  # noqa: E731
    # free travel 1.0 >= avoid 0.9: formation; 0.8: avoid
    assert f.step(pose, post(0.25 + 1.0), EMPTY, EMPTY, 0.5, 0.0, target).mode == "formation"
    assert f.step(pose, post(0.25 + 0.8), EMPTY, EMPTY, 0.5, 0.0, target).mode == "avoid"
    # back at 1.0, between avoid (0.9) and clear (1.2): stays in avoid
    assert f.step(pose, post(0.25 + 1.0), EMPTY, EMPTY, 0.5, 0.0, target).mode == "avoid"
    # at 1.3 >= clear 1.2 the swept body meets nothing within the avoid distance: released
    assert f.step(pose, post(0.25 + 1.3), EMPTY, EMPTY, 0.5, 0.0, target).mode == "formation"
    f.step(pose, post(0.25 + 0.8), EMPTY, EMPTY, 0.5, 0.0, target)
    assert f.avoiding
    # off the formation's path: released, the command passes untouched
    out = f.step(pose, np.array([[1.55, 0.8]]), EMPTY, EMPTY, 0.5, 0.0, target)
    assert out.mode == "formation" and out.v == 0.5
    # a detected neighbour dead ahead does not hold avoidance (its points are not static)
    f.step(pose, post(0.25 + 0.8), EMPTY, EMPTY, 0.5, 0.0, target)
    assert f.avoiding
    body = np.array([[1.6, 0.0], [1.62, 0.1], [1.62, -0.1]])  # a robot's near side
    out = f.step(pose, body, np.array([[1.85, 0.0]]), EMPTY, 0.5, 0.0, target)
    assert out.mode == "formation"
    # the formation command standing still releases at once
    f.step(pose, post(0.25 + 0.8), EMPTY, EMPTY, 0.5, 0.0, target)
    assert f.step(pose, post(0.25 + 0.8), EMPTY, EMPTY, 0.0, 0.0, target).mode == "formation"


def test_density_or_repulsion_alone_do_not_engage_avoid():
    """Avoid engages only when the swept body meets something within the avoid distance."""
    cfg = VfhConfig(profile="paper")  # d_safe 8.5 m: repulsion blocks every close neighbour
    f = SafetyFilter(cfg, ROBOT, CTL)
    pose, target = np.zeros(3), np.array([5.0, 0.0])
    ahead = np.array([[2.0, 0.0]])  # a robot 2 m ahead (2 x 2 rectangle, rear agent)
    out = f.step(pose, EMPTY, ahead, EMPTY, 0.3, 0.0, target)
    assert f.last.blocked[0] and not f.last.obstacle_blocked[0]
    assert out.mode == "formation" and out.v == 0.3
    # a dense cluster 1.5 m ahead blocks the sector by density, but is beyond the avoid distance
    f = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL)
    ys = np.linspace(-0.06, 0.06, 30)  # 30 x 1/1.5^2 = 13 > threshold_high 8
    dense = np.column_stack([np.full_like(ys, 1.5), ys])
    out = f.step(pose, dense, EMPTY, EMPTY, 0.3, 0.0, target)
    assert out.forward_clearance_m > f.cfg.avoid_distance_m
    assert f.last.obstacle_blocked[0] and out.mode == "formation"
    # a wall 0.55 m beside the robot (a squeezed agent): a command leaning 10 deg toward it
    # stays in formation; one leaning 30 deg toward it (contact after 0.4 m) avoids
    wall = np.column_stack([np.linspace(-2, 3, 200), np.full(200, 0.55)])
    f = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL)
    w10 = 0.3 * math.tan(math.radians(10)) / CTL.tracking_offset_m
    assert f.step(pose, wall, EMPTY, EMPTY, 0.3, w10, target).mode == "formation"
    w30 = 0.3 * math.tan(math.radians(30)) / CTL.tracking_offset_m
    assert f.step(pose, wall, EMPTY, EMPTY, 0.3, w30, target).mode == "avoid"


def _box_distance(p, box):
    cx, cy = np.clip(p[0], box[0], box[2]), np.clip(p[1], box[1], box[3])
    return math.hypot(p[0] - cx, p[1] - cy)


@pytest.mark.parametrize("profile", ["paper", "tuned"])
@pytest.mark.parametrize("y0", [0.0, 0.4, -0.7])
def test_closed_loop_around_box(profile, y0, raycast):
    """A unicycle driven by a go-to-target command plus the filter passes a box on its way."""
    box = (4.0, -1.0, 5.0, 1.0)
    f = SafetyFilter(VfhConfig(profile=profile), ROBOT, CTL)
    pose, target = np.array([0.0, y0, 0.0]), np.array([9.0, 0.0])
    min_gap, reached = math.inf, False
    modes = []
    for _ in range(600):
        pts = _scan_points(raycast, pose, boxes=[box])
        bearing = math.atan2(target[1] - pose[1], target[0] - pose[0])
        w_cmd = float(np.clip(1.5 * wrap_angle(bearing - pose[2]), -1.5, 1.5))
        out = f.step(pose, pts, EMPTY, EMPTY, 0.5, w_cmd, target)
        modes.append(out.mode)
        pose = integrate_unicycle(pose, (out.v, out.w), 0.1)
        min_gap = min(min_gap, _box_distance(pose, box) - ROBOT.body_radius_m)
        if np.hypot(*(pose[:2] - target)) < 0.3:
            reached = True
            break
    assert min_gap > 0.0
    assert reached
    assert "avoid" in modes and modes[-1] == "formation"


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.6), st.floats(-1.5, 1.5),
       st.sampled_from(["paper", "tuned"]))
def test_never_forward_into_close_obstacle(seed, v_cmd, w_cmd, profile):
    rng = np.random.default_rng(seed)
    f = SafetyFilter(VfhConfig(profile=profile), ROBOT, CTL)
    pts = rng.uniform(-2.0, 2.0, (rng.integers(1, 200), 2))
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > ROBOT.body_radius_m]  # nothing inside the body
    nb = rng.uniform(-2.0, 2.0, (rng.integers(0, 3), 2))
    pose = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
    for _ in range(3):  # a few ticks so the hysteresis state is exercised
        out = f.step(pose, pts, nb, EMPTY, v_cmd, w_cmd, rng.uniform(-5, 5, 2))
        ahead = corridor_clearance(pts, pose[2], ROBOT.body_radius_m, ROBOT.body_radius_m)
        if ahead < f.cfg.stop_distance_m:
            assert out.v <= 0.0
        assert 0.0 <= out.v <= CTL.max_speed_mps + 1e-12
        assert abs(out.w) <= CTL.max_angular_speed_radps + 1e-12
        assert out.mode in ("formation", "avoid", "safe_stop")


def test_a_tight_formation_keeps_its_neighbour_at_the_formations_own_gap():
    """Slots 0.8 m apart leave 0.3 m between two bodies, under the 0.9 m that engages
    avoidance: a neighbour where the formation puts it (scan points on its body, centre 0.8 m
    ahead) neither stops nor diverts the robot behind; one closer than half the gap does stop
    it, and a wall at the same place still engages avoidance as before."""
    target = np.array([5.0, 0.0])
    ahead = np.array([[0.8, 0.0]])
    body = ahead + ROBOT.body_radius_m * np.array(
        [[-math.cos(a), math.sin(a)] for a in np.linspace(-1.0, 1.0, 9)])  # its near face
    wide = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL)
    tight = SafetyFilter(VfhConfig(profile="tuned"), ROBOT, CTL, formation_gap_m=0.3)
    assert tight.tight and not wide.tight
    held = wide.step(np.zeros(3), body, ahead, EMPTY, 0.5, 0.0, target)
    assert held.v == 0.0  # the paper's thresholds: 0.3 m to a neighbour is under the stop rule
    out = tight.step(np.zeros(3), body, ahead, EMPTY, 0.5, 0.0, target)
    assert (out.mode, out.v, out.w) == ("formation", 0.5, 0.0)
    close = np.array([[0.6, 0.0]])  # 0.1 m between the bodies, under half the formation gap
    out = tight.step(np.zeros(3), EMPTY, close, EMPTY, 0.5, 0.0, target)
    assert out.v == 0.0 and out.mode == "safe_stop"
    out = tight.step(np.zeros(3), body, EMPTY, EMPTY, 0.5, 0.0, target)  # no robot: a wall
    assert out.v < 0.5 and out.mode != "formation"
