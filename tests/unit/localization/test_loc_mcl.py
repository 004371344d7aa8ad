"""``Mcl`` step semantics (docs/design.md section 6 "MCL", MATLAB monteCarloLocalization)."""

import math

import numpy as np
import pytest

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.localization import LikelihoodField, Mcl, weighted_pose_stats
from dfcoa_net.maps import OccupancyGrid

LIDAR = LidarConfig(num_beams=360)
INC = 2 * math.pi / 360


@pytest.fixture(scope="module")
def grid():
    return OccupancyGrid.from_shapes(8.0, 6.0, 0.1, rects=[(3, 2, 4, 3)], border_m=0.2)


def scan(value=3.0, n=360):
    return np.full(n, value, dtype=np.float32)


def make(grid, seed=0, **cfg):
    return Mcl(grid, MclConfig(**cfg), LIDAR, [1.5, 1.5, 0.2], np.random.default_rng(seed))


def test_initial_particles_follow_the_initial_covariance(grid):
    m = Mcl(grid, MclConfig(initial_particles=4000, particle_max=5000), LIDAR, [2.0, 1.0, 3.1],
            np.random.default_rng(1))
    assert m.n_particles == 4000
    mean, cov = weighted_pose_stats(m.particles, m.weights)
    np.testing.assert_allclose(mean, [2.0, 1.0, 3.1], atol=0.02)
    np.testing.assert_allclose(cov, np.diag([0.05, 0.05, 0.05]), atol=0.006)  # variances


def test_first_step_always_updates_then_thresholds_gate(grid):
    m = make(grid)
    odom = np.array([10.0, -3.0, 1.0])
    assert m.step(odom, scan(), -math.pi, INC).updated
    small = odom + [0.009, -0.009, 0.09]
    est = m.step(small, scan(), -math.pi, INC)
    assert not est.updated and m.update_count == 1
    # the estimate is carried by the odometry increment (rotated into the estimate's frame)
    last = m.estimate().pose
    dth = last[2] - odom[2]
    d = np.array([0.009, -0.009])
    c, s = math.cos(dth), math.sin(dth)
    np.testing.assert_allclose(est.pose[:2], last[:2] + [c * d[0] - s * d[1],
                                                         s * d[0] + c * d[1]], atol=1e-12)
    assert est.pose[2] == pytest.approx(last[2] + 0.09)
    for delta in ([0.011, 0, 0], [0, -0.011, 0], [0, 0, -0.11]):
        odom = odom + delta
        assert m.step(odom, scan(), -math.pi, INC).updated


def test_heading_threshold_uses_the_wrapped_difference(grid):
    m = make(grid)
    m.step([0, 0, math.pi - 0.02], scan(), -math.pi, INC)
    assert not m.step([0, 0, -math.pi + 0.02], scan(), -math.pi, INC).updated


def test_invalid_beams_carry_no_weight(grid):
    m = make(grid, resampling_interval=1000)
    r = np.full(360, np.inf, dtype=np.float32)
    r[::2] = np.nan
    r[5] = 0.05  # under range_min
    r[7] = 25.0  # over range_max
    m.step([0, 0, 0], r, -math.pi, INC)
    np.testing.assert_allclose(m.weights, 1.0 / m.n_particles)
    assert m.beam_endpoints(r, -math.pi, INC).shape == (0, 2)


def test_beams_are_evenly_subsampled_to_num_beams(grid):
    m = make(grid)
    r = np.arange(360, dtype=np.float32) * 0.01 + 1.0
    b = m.beam_endpoints(r, -math.pi, INC)
    assert b.shape == (120, 2)
    idx = np.arange(0, 360, 3)
    ang = -math.pi + INC * idx
    np.testing.assert_allclose(b, np.column_stack([r[idx] * np.cos(ang), r[idx] * np.sin(ang)]),
                               rtol=1e-6)
    assert m.beam_endpoints(r[:50], 0.0, 0.01).shape == (50, 2)  # fewer beams than NumBeams


def test_forced_particle_count(grid):
    m = make(grid, particle_min=200, particle_max=200, initial_particles=200)
    for i in range(5):
        assert m.step([0.05 * i, 0, 0], scan(), -math.pi, INC).n_particles == 200


def test_resampling_interval(grid):
    m = make(grid, resampling_interval=3)
    counts = [m.step([0.05 * i, 0, 0], scan(), -math.pi, INC).n_particles for i in range(6)]
    assert counts[0] == counts[1] == 500 and counts[2] != 500  # first resample at update 3


def test_same_seed_same_run_and_shared_field(grid):
    cfg = MclConfig()
    field = LikelihoodField(grid, cfg)
    a = Mcl(field, cfg, LIDAR, [1.5, 1.5, 0.2], np.random.default_rng(9))
    b = Mcl(grid, cfg, LIDAR, [1.5, 1.5, 0.2], np.random.default_rng(9))
    for i in range(4):
        ea = a.step([0.03 * i, 0.01 * i, 0], scan(2.0), -math.pi, INC)
        eb = b.step([0.03 * i, 0.01 * i, 0], scan(2.0), -math.pi, INC)
        np.testing.assert_array_equal(ea.pose, eb.pose)
        np.testing.assert_array_equal(ea.cov, eb.cov)
        assert ea.n_particles == eb.n_particles
    with pytest.raises(ValueError, match="LikelihoodField"):
        Mcl(field, MclConfig(measurement_noise_m=0.1), LIDAR, [0, 0, 0], np.random.default_rng())


def test_reset_redraws_around_a_checkpoint(grid):
    m = make(grid)
    for i in range(3):
        m.step([0.05 * i, 0, 0], scan(), -math.pi, INC)
    m.reset([4.0, 4.5, -2.0], np.diag([1e-4, 1e-4, 1e-4]))
    assert m.n_particles == 500 and m.update_count == 0
    np.testing.assert_allclose(m.estimate().pose, [4.0, 4.5, -2.0], atol=0.003)
    est = m.step([100.0, 100.0, 0.0], scan(), -math.pi, INC)  # odometry re-anchors: no jump
    assert est.updated
    assert np.hypot(*(est.pose[:2] - [4.0, 4.5])) < 0.05
    m.reset([1.0, 1.0, 0.0], [0.0, 0.0, 0.0])  # a known pose: singular covariance is fine
    np.testing.assert_array_equal(m.particles, np.tile([1.0, 1.0, 0.0], (500, 1)))


def test_bad_inputs_are_rejected(grid):
    m = make(grid)
    with pytest.raises(ValueError):
        m.step([0.0, np.nan, 0.0], scan(), -math.pi, INC)
    with pytest.raises(ValueError):
        m.reset([0, 0, 0], np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(TypeError):
        Mcl("map.pgm", MclConfig(), LIDAR, [0, 0, 0], np.random.default_rng())


def test_weighted_stats_use_a_circular_mean():
    p = np.array([[0.0, 0.0, math.pi - 0.1], [2.0, 0.0, -math.pi + 0.1]])
    mean, cov = weighted_pose_stats(p, np.array([1.0, 1.0]))
    assert abs(abs(mean[2]) - math.pi) < 1e-12
    np.testing.assert_allclose(cov, [[1.0, 0.0, 0.1], [0.0, 0.0, 0.0], [0.1, 0.0, 0.01]],
                               atol=1e-12)
    mean, _ = weighted_pose_stats(p, np.array([3.0, 1.0]))
    assert mean[0] == pytest.approx(0.5)


def test_kld_grows_the_set_when_uncertain_and_shrinks_it_when_confident(grid):
    m = make(grid, seed=4)
    m.reset([4.0, 3.0, 0.0], np.diag([1.0, 1.0, 1.0]))
    blind = np.full(360, np.inf, dtype=np.float32)  # no information: the spread stays
    assert m.step([0, 0, 0], blind, -math.pi, INC).n_particles > 1500
    m.reset([4.1, 3.1, 0.05], np.diag([1e-6, 1e-6, 1e-6]))  # well inside one KLD bin
    assert m.step([0, 0, 0], blind, -math.pi, INC).n_particles == 50
