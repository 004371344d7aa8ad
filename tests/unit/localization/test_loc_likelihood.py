"""Likelihood field (docs/design.md section 6 "MCL") on a hand-made grid."""

import math

import numpy as np
import pytest

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.localization import LikelihoodField, LikelihoodWorkspace, scan_range_limits_m
from dfcoa_net.maps import OccupancyGrid

SIGMA, ZH, ZR, RMAX, DMAX = 1.0, 0.9, 0.1, 10.0, 3.5


def p_of(d):
    """Hand formula: z_hit N(d; 0, sigma) + z_rand / range_max, d clamped at DMAX."""
    d = min(d, DMAX)
    return ZH * math.exp(-d * d / (2 * SIGMA**2)) / (SIGMA * math.sqrt(2 * math.pi)) + ZR / RMAX


@pytest.fixture
def grid():
    blocked = np.zeros((30, 30), dtype=bool)
    blocked[10, 12] = True  # row 10 (y), col 12 (x)
    return OccupancyGrid(blocked, 0.5, (1.0, 2.0))


@pytest.fixture
def field(grid):
    return LikelihoodField.from_params(grid, sigma_m=SIGMA, max_distance_m=DMAX, z_hit=ZH,
                                       z_rand=ZR, range_max_m=RMAX)


def centre(col, row):
    return np.array([1.0 + (col + 0.5) * 0.5, 2.0 + (row + 0.5) * 0.5])


@pytest.mark.parametrize(("col", "row", "dist_m"), [
    (12, 10, 0.0),  # the obstacle itself
    (13, 10, 0.5),
    (12, 13, 1.5),
    (15, 14, 2.5),  # 3-4-5 triangle in cells
    (20, 10, 3.5),  # exactly at the clamp
    (12, 19, 4.5),  # beyond the clamp
])
def test_cell_values_follow_the_formula(field, col, row, dist_m):
    assert field.prob_at(centre(col, row)) == pytest.approx(p_of(dist_m), rel=1e-5)
    # anywhere inside the same cell reads the same value (nearest-cell lookup)
    assert field.prob_at(centre(col, row) + 0.24) == pytest.approx(p_of(dist_m), rel=1e-5)


def test_outside_the_map_scores_as_the_clamp(field):
    for xy in ([0.9, 5.0], [-100.0, -100.0], [16.1, 5.0], [5.0, 17.01]):
        assert field.prob_at(np.array(xy)) == pytest.approx(p_of(DMAX), rel=1e-5)


def test_map_border_counts_as_obstacle(field):
    # OccupancyGrid.distance_m treats the map edge as blocked: first cell is one cell away
    assert field.prob_at(centre(0, 25)) == pytest.approx(p_of(0.5), rel=1e-5)


def test_zero_random_weight_stays_finite():
    blocked = np.zeros((200, 200), dtype=bool)
    blocked[100, 100] = True
    g = OccupancyGrid(blocked, 0.1)
    f = LikelihoodField.from_params(g, sigma_m=0.01, max_distance_m=3.5, z_hit=1.0, z_rand=0.0,
                        range_max_m=10.0)
    log_peak = -math.log(0.01 * math.sqrt(2 * math.pi))
    assert f.log_prob_at(np.array([10.05, 10.05])) == pytest.approx(log_peak, rel=1e-6)
    far = f.log_prob_at(np.array([10.05, 14.55]))  # clamped 3.5 m = 350 sigma: no underflow
    assert far == pytest.approx(log_peak - 0.5 * 350.0**2, rel=1e-6)
    with pytest.raises(ValueError):
        LikelihoodField.from_params(g, sigma_m=0.1, max_distance_m=3.5, z_hit=0.0, z_rand=0.0,
                        range_max_m=10.0)


def test_scan_log_likelihood_is_the_sum_over_beams(field):
    # poses at cell quarter-points and axis-aligned headings: every end point is exact, so the
    # float32 vectorised path must agree with per-point float64 lookups.
    poses = np.array([[3.125, 5.125, 0.0], [7.375, 7.125, math.pi / 2], [15.875, 16.875, math.pi],
                      [1.125, 2.125, -math.pi / 2]])
    beams = np.array([[1.0, 0.0], [0.0, 2.5], [-4.0, 0.5], [20.0, 0.0], [0.5, -3.0]])
    got = field.log_likelihood(poses, beams)
    for p, g in zip(poses, got, strict=True):
        c, s = math.cos(p[2]), math.sin(p[2])
        world = np.stack([p[0] + c * beams[:, 0] - s * beams[:, 1],
                          p[1] + s * beams[:, 0] + c * beams[:, 1]], axis=1)
        assert g == pytest.approx(field.log_prob_at(world).sum(), abs=1e-4)


def test_random_poses_agree_with_per_point_lookup(field):
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-2, 18, 300), rng.uniform(-1, 19, 300),
                             rng.uniform(-math.pi, math.pi, 300)])
    angles = np.linspace(-math.pi, math.pi, 40, endpoint=False)
    r = rng.uniform(0.2, 8.0, 40)
    beams = np.column_stack([r * np.cos(angles), r * np.sin(angles)])
    ws = LikelihoodWorkspace()
    got = field.log_likelihood(poses, beams, ws)
    again = field.log_likelihood(poses[:10], beams[:7], ws)  # reuse of a larger workspace
    ref = np.empty(len(poses))
    for i, p in enumerate(poses):
        a = p[2] + angles
        ref[i] = field.log_prob_at(np.column_stack([p[0] + r * np.cos(a),
                                                    p[1] + r * np.sin(a)])).sum()
    # float32 end points may land in the neighbour cell when within ~1e-5 cells of a boundary
    assert np.mean(np.abs(got - ref) > 1e-3) < 0.02
    assert np.median(np.abs(got - ref)) < 1e-4
    assert again.shape == (10,)
    assert field.log_likelihood(poses, np.zeros((0, 2))).tolist() == [0.0] * 300


def test_config_wiring_and_matching(grid):
    cfg, lidar = MclConfig(sensor_range_max_m=12.0), LidarConfig(range_max_m=8.0)
    f = LikelihoodField(grid, cfg)
    assert scan_range_limits_m(cfg, lidar) == (lidar.range_min_m, 8.0)  # the tighter limit
    assert f.range_max_m == 12.0  # z_rand / SensorLimits(2), as MATLAB
    assert f.sigma_m == cfg.measurement_noise_m and f.max_distance_m == 3.5
    assert f.matches(cfg)
    assert not f.matches(cfg.model_copy(update={"measurement_noise_m": 0.3}))
    assert f.prob_at(np.array([5.0, 5.0])) > 0


def test_upsampled_field_keeps_the_obstacles_and_refines_the_steps(grid):
    kw = dict(sigma_m=SIGMA, max_distance_m=DMAX, z_hit=ZH, z_rand=ZR, range_max_m=RMAX)
    f1 = LikelihoodField.from_params(grid, **kw)
    f2 = LikelihoodField.from_params(grid, upsample=2, **kw)
    inside = centre(12, 10) + [0.2, -0.2]  # inside the obstacle cell: distance 0 at both
    assert f2.prob_at(inside) == pytest.approx(f1.prob_at(inside), rel=1e-6)
    # 0.3 m right of the obstacle cell's centre: coarse cell centre is 0.5 m away, fine 0.25 m
    probe = centre(12, 10) + [0.3, 0.0]
    assert f1.prob_at(probe) == pytest.approx(p_of(0.5), rel=1e-5)
    assert f2.prob_at(probe) == pytest.approx(p_of(0.25), rel=1e-5)
    with pytest.raises(ValueError):
        LikelihoodField.from_params(grid, upsample=0, **kw)
