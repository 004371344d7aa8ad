"""MCL tracks a robot on a small map with drifting odometry (docs/design.md section 6 "MCL").

The robot drives a rounded rectangle loop around boxes; its wheel odometry over-reads distance
by 3 % and turns by 2 % plus a constant yaw bias, so dead reckoning ends far off. The scan is
ray-cast here (marching in half-cell steps, then bisection to ~1 mm) with light range noise.
Work is bounded by the number of ticks, never by wall time.
"""

import math

import numpy as np
import pytest

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.geometry import wrap_angle
from dfcoa_net.localization import Mcl
from dfcoa_net.maps import OccupancyGrid

DT_S, V_MPS, TURN_TICKS = 0.1, 0.3, 30
N_BEAMS = 360
ANGLE_MIN, ANGLE_INC = -math.pi, 2 * math.pi / N_BEAMS


def raycast(grid: OccupancyGrid, pose: np.ndarray, range_max_m: float) -> np.ndarray:
    """Ranges (float32, +inf no return) of N_BEAMS beams from ``pose`` against ``grid``."""
    a = pose[2] + ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    step = grid.resolution_m / 2
    t = np.arange(step, range_max_m + step / 2, step)
    hit = grid.is_blocked_world(pose[:2] + t[None, :, None] * u[:, None, :])
    any_hit = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    lo, hi = np.maximum(t[first] - step, 0.0), t[first]
    for _ in range(6):
        mid = 0.5 * (lo + hi)
        blocked = grid.is_blocked_world(pose[:2] + mid[:, None] * u)
        hi, lo = np.where(blocked, mid, hi), np.where(blocked, lo, mid)
    return np.where(any_hit, hi, np.inf).astype(np.float32)


def loop_commands(straight_x: int, straight_y: int) -> list[tuple[float, float]]:
    turn = (V_MPS, (math.pi / 2) / (TURN_TICKS * DT_S))
    leg = [(V_MPS, 0.0)] * straight_x + [turn] * TURN_TICKS + [(V_MPS, 0.0)] * straight_y + [
        turn] * TURN_TICKS
    return leg * 2


def advance(pose: np.ndarray, ds: float, dth: float) -> np.ndarray:
    th = pose[2] + dth / 2  # midpoint heading: exact enough for 3 cm steps
    return np.array([pose[0] + ds * math.cos(th), pose[1] + ds * math.sin(th),
                     wrap_angle(pose[2] + dth)])


@pytest.fixture(scope="module")
def run():
    grid = OccupancyGrid.from_shapes(
        9.0, 7.0, 0.1,
        rects=[(3.0, 2.8, 4.5, 3.6), (5.5, 4.0, 6.2, 4.6), (0.2, 4.0, 0.7, 4.6),
               (8.3, 1.0, 8.8, 1.6)],
        circles=[(5.8, 2.6, 0.3), (3.0, 6.3, 0.25)], border_m=0.2)
    lidar = LidarConfig(num_beams=N_BEAMS, range_max_m=10.0)
    cfg = MclConfig()  # the paper's Algorithm 3 values
    rng = np.random.default_rng(2024)
    truth = np.array([1.5, 1.3, 0.0])
    odom = np.array([0.0, 0.0, 0.0])  # odometry frame differs from the map frame
    mcl = Mcl(grid, cfg, lidar, truth + [0.08, -0.06, 0.05], rng)  # a slightly wrong start
    errs, counts, odom_err = [], [], []
    dead_reckoning = truth.copy()
    for v, w in loop_commands(straight_x=170, straight_y=100):
        truth = advance(truth, v * DT_S, w * DT_S)
        assert not grid.is_blocked_world(truth[:2]), "test path runs into an obstacle"
        ds = v * DT_S * 1.03 + rng.normal(0.0, 0.002)
        dth = w * DT_S * 1.02 + 0.002 + rng.normal(0.0, 0.002)
        odom = advance(odom, ds, dth)
        dead_reckoning = advance(dead_reckoning, ds, dth)
        ranges = raycast(grid, truth, lidar.range_max_m)
        ranges += rng.normal(0.0, 0.01, N_BEAMS).astype(np.float32)
        est = mcl.step(odom, ranges, ANGLE_MIN, ANGLE_INC)
        errs.append(math.hypot(est.pose[0] - truth[0], est.pose[1] - truth[1]))
        counts.append(est.n_particles)
        odom_err.append(math.hypot(*(dead_reckoning[:2] - truth[:2])))
    return dict(errs=np.array(errs), counts=np.array(counts), odom_err=np.array(odom_err),
                cfg=cfg, final_cov=est.cov, final_heading_err=wrap_angle(est.pose[2] - truth[2]))


def test_position_error_rms_below_10_cm(run):
    assert np.sqrt(np.mean(run["errs"] ** 2)) < 0.1
    assert run["errs"][20:].max() < 0.2
    assert run["odom_err"].max() > 0.5  # dead reckoning alone would have failed
    assert abs(run["final_heading_err"]) < 0.05


def test_particle_count_shrinks_toward_the_minimum(run):
    counts, cfg = run["counts"], run["cfg"]
    assert counts.max() <= cfg.particle_max
    tail = counts[len(counts) // 2:]
    assert np.median(tail) <= 2 * cfg.particle_min
    assert tail.min() == cfg.particle_min


def test_reported_covariance_is_confident(run):
    cov = run["final_cov"]
    assert np.all(np.linalg.eigvalsh(cov) >= -1e-12)
    assert math.sqrt(cov[0, 0] + cov[1, 1]) < 0.1
