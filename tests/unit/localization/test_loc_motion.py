"""Odometry motion model (docs/design.md section 6 "MCL"): decomposition and sample statistics.

The sample mean and covariance are checked against closed forms that are exact for this model
(not a linearisation): with phi = theta + rot1_hat ~ N(mu, s^2) independent of trans_hat,
E[cos phi] = cos(mu) e^{-s^2/2}, E[cos^2 phi] = (1 + cos(2 mu) e^{-2 s^2}) / 2, and by Stein's
lemma E[(phi - mu) cos phi] = -s^2 E[sin phi].
"""

import math

import numpy as np
import pytest

from dfcoa_net.localization import (
    apply_odometry_increment,
    odometry_deltas,
    odometry_noise_std,
    sample_odometry_motion,
)

ALPHAS = (0.25, 0.25, 0.2, 0.2)  # paper Algorithm 3 MotionModel.Noise


def test_deltas_decompose_and_recompose():
    prev, cur = np.array([1.0, 2.0, 0.3]), np.array([1.5, 2.4, 1.1])
    rot1, trans, rot2 = odometry_deltas(prev, cur)
    assert trans == pytest.approx(math.hypot(0.5, 0.4))
    assert rot1 == pytest.approx(math.atan2(0.4, 0.5) - 0.3)
    assert rot1 + rot2 == pytest.approx(0.8)


def test_pure_rotation_puts_everything_in_rot2():
    rot1, trans, rot2 = odometry_deltas(np.zeros(3), np.array([0.001, 0.002, 0.5]))
    assert rot1 == 0.0 and rot2 == pytest.approx(0.5) and trans < 0.01


def test_backwards_motion_is_not_a_half_turn_of_noise():
    fwd = odometry_noise_std(*odometry_deltas(np.zeros(3), np.array([0.5, 0.0, 0.0])), ALPHAS)
    back = odometry_noise_std(*odometry_deltas(np.zeros(3), np.array([-0.5, 0.0, 0.0])), ALPHAS)
    assert back == pytest.approx(fwd)


def test_odometry_increment_is_composed_in_the_robot_frame():
    odom_prev, odom = np.array([5.0, 5.0, math.pi / 2]), np.array([5.0, 6.0, math.pi / 2 + 0.2])
    # one metre forward and a 0.2 rad left turn, replayed from a pose facing -x
    out = apply_odometry_increment(np.array([1.0, 2.0, math.pi]), odom_prev, odom)
    assert out.shape == (3,)
    np.testing.assert_allclose(out, [0.0, 2.0, -math.pi + 0.2], atol=1e-12)
    # from the odometry pose itself it reproduces the odometry
    np.testing.assert_allclose(apply_odometry_increment(odom_prev, odom_prev, odom), odom,
                               atol=1e-12)
    # no increment, no motion; the heading is wrapped
    np.testing.assert_allclose(apply_odometry_increment([0.5, -1.0, 3 * math.pi], odom, odom),
                               [0.5, -1.0, math.pi], atol=1e-12)


def test_odometry_increments_chain():
    rng = np.random.default_rng(1)
    pose, a, b, c = (np.array([*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi)])
                     for _ in range(4))
    step = apply_odometry_increment(apply_odometry_increment(pose, a, b), b, c)
    np.testing.assert_allclose(step, apply_odometry_increment(pose, a, c), atol=1e-12)


def test_noise_free_motion_is_applied_in_each_particle_frame():
    rng = np.random.default_rng(0)
    particles = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [-1.0, 0.0, math.pi]])
    out = sample_odometry_motion(particles, np.array([5.0, 5.0, 0.0]), np.array([6.0, 5.0, 0.2]),
                                 (0, 0, 0, 0), rng)
    np.testing.assert_allclose(out, [[1.0, 0.0, 0.2], [1.0, 3.0, math.pi / 2 + 0.2],
                                     [-2.0, 0.0, -math.pi + 0.2]], atol=1e-12)


def test_sample_mean_and_covariance_match_closed_form():
    rng = np.random.default_rng(42)
    n = 200_000
    start = np.array([1.0, 2.0, 0.5])
    prev, cur = np.array([0.0, 0.0, 0.0]), np.array([0.3, 0.1, 0.4])
    out = sample_odometry_motion(np.tile(start, (n, 1)), prev, cur, ALPHAS, rng)

    rot1, trans, rot2 = odometry_deltas(prev, cur)
    s1, st, s2 = odometry_noise_std(rot1, trans, rot2, ALPHAS)
    mu, v = start[2] + rot1, s1 * s1
    e_c, e_s = math.cos(mu) * math.exp(-v / 2), math.sin(mu) * math.exp(-v / 2)
    e_cc = (1 + math.cos(2 * mu) * math.exp(-2 * v)) / 2
    e_ss = (1 - math.cos(2 * mu) * math.exp(-2 * v)) / 2
    e_cs = math.sin(2 * mu) * math.exp(-2 * v) / 2
    e_t2 = trans * trans + st * st
    mean = np.array([trans * e_c, trans * e_s, rot1 + rot2])
    cov = np.array([
        [e_t2 * e_cc - (trans * e_c) ** 2, e_t2 * e_cs - trans * trans * e_c * e_s,
         -trans * v * e_s],
        [0.0, e_t2 * e_ss - (trans * e_s) ** 2, trans * v * e_c],
        [0.0, 0.0, s1 * s1 + s2 * s2],
    ])
    cov = np.triu(cov) + np.triu(cov, 1).T

    d = out - start
    d[:, 2] = np.angle(np.exp(1j * d[:, 2]))  # heading changes are small: no wrap ambiguity
    sample_mean, sample_cov = d.mean(axis=0), np.cov(d.T)
    se = np.sqrt(np.diag(cov) / n)
    assert np.all(np.abs(sample_mean - mean) < 5 * se)
    scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.all(np.abs(sample_cov - cov) < 0.02 * scale)


def test_motion_is_reproducible_from_the_generator():
    p = np.zeros((50, 3))
    a = sample_odometry_motion(p, np.zeros(3), np.array([0.1, 0, 0]), ALPHAS,
                               np.random.default_rng(7))
    b = sample_odometry_motion(p, np.zeros(3), np.array([0.1, 0, 0]), ALPHAS,
                               np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
