"""MCL's compiled kernels against plain numpy references (the expressions they replaced).

Where a kernel feeds a random draw or a discrete choice the agreement must be exact, so a
filter run stays the same run draw for draw; sums that never meet a threshold agree to rounding.
"""

import math

import numpy as np
import pytest

from dfcoa_net.config import MclConfig
from dfcoa_net.geometry import wrap_angle
from dfcoa_net.localization import LikelihoodField, LikelihoodWorkspace, kernels
from dfcoa_net.localization.resampling import (
    KldSampler,
    kld_bin_keys,
    kld_bound,
    kld_z_quantile,
    low_variance_resample,
)
from dfcoa_net.maps import OccupancyGrid


@pytest.fixture(scope="module")
def field():
    grid = OccupancyGrid.from_shapes(12.0, 9.0, 0.1, rects=[(3, 2, 5, 4), (7, 5, 7.3, 9)],
                                     circles=[(9, 2, 0.8)], border_m=0.2)
    return LikelihoodField(grid, MclConfig())


def _particles(rng, n):
    return np.column_stack([rng.uniform(-1, 13, n), rng.uniform(-1, 10, n),
                            rng.uniform(-math.pi, math.pi, n)])


def test_move_particles_is_the_motion_formula():
    rng = np.random.default_rng(0)
    p, z = _particles(rng, 300), rng.standard_normal((3, 300))
    rot1, trans, rot2, sd1, sdt, sd2 = 0.3, 0.12, -0.2, 0.05, 0.02, 0.04
    heading = p[:, 2] + (rot1 - sd1 * z[0])
    ref = np.column_stack([p[:, 0] + (trans - sdt * z[1]) * np.cos(heading),
                           p[:, 1] + (trans - sdt * z[1]) * np.sin(heading),
                           wrap_angle(heading + (rot2 - sd2 * z[2]))])
    got = kernels.move_particles(p, z, rot1, trans, rot2, sd1, sdt, sd2)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def _numpy_log_likelihood(f: LikelihoodField, poses, beams):
    """The vectorised numpy scan score the kernels replaced (float32 throughout)."""
    m_beams = np.ones((3, len(beams)), dtype=np.float32)
    m_beams[0], m_beams[1] = beams[:, 0] * f._inv_res, beams[:, 1] * f._inv_res
    a = np.empty((2 * len(poses), 3), dtype=np.float32)
    n = len(poses)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    a[:n, 0], a[:n, 1], a[:n, 2] = c, -s, poses[:, 0] * f._inv_res + f._off_x
    a[n:, 0], a[n:, 1], a[n:, 2] = s, c, poses[:, 1] * f._inv_res + f._off_y
    g = a @ m_beams
    gx = np.clip(g[:n], 0.0, f._cols_p - 1).astype(np.int32)
    gy = np.clip(g[n:], 0.0, f._rows_p - 1).astype(np.int32)
    vals = np.take(f._flat, gy * f._cols_p + gx, mode="clip")
    return (vals @ np.ones(len(beams), dtype=np.float32)).astype(float)


@pytest.mark.parametrize("n", [1, 40, 600])  # one chunk, a partial chunk, several chunks
def test_scan_score_matches_the_numpy_path(field, n):
    rng = np.random.default_rng(n)
    poses = _particles(rng, n)
    ang = np.linspace(-math.pi, math.pi, 120, endpoint=False)
    r = rng.uniform(0.2, 9.0, 120)
    beams = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    got = field.log_likelihood(poses, beams, LikelihoodWorkspace(chunk_particles=256))
    ref = np.concatenate([_numpy_log_likelihood(field, poses[lo:lo + 256], beams)
                          for lo in range(0, n, 256)])
    np.testing.assert_allclose(got, ref, rtol=1e-6)  # the same cells; float32 BLAS row sums


def test_beam_points_keep_only_valid_ranges():
    r = np.array([1.0, np.inf, np.nan, 0.05, 2.0, 30.0], dtype=np.float32)
    idx = np.arange(6)
    a = np.linspace(0, 1, 6)
    got = kernels.beam_points(r, idx, np.cos(a), np.sin(a), 0.1, 10.0)
    ok = np.array([0, 4])
    np.testing.assert_allclose(got, np.column_stack([r[ok] * np.cos(a[ok]),
                                                     r[ok] * np.sin(a[ok])]), atol=1e-12)


def test_log_weights_shift_and_exp():
    logw, ll = np.array([0.0, -1.0, -3.0]), np.array([-10.0, -8.0, -20.0])
    w = kernels.add_log_weights(logw, ll)
    np.testing.assert_allclose(logw, [-1.0, 0.0, -14.0])
    np.testing.assert_allclose(w, np.exp([-1.0, 0.0, -14.0]), rtol=1e-15)


def test_pose_stats_is_the_weighted_circular_mean_and_covariance():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.normal(2, 0.3, 500), rng.normal(-1, 0.2, 500),
                         wrap_angle(rng.normal(math.pi, 0.2, 500))])  # straddles +-pi
    w = rng.random(500)
    mean, cov = kernels.pose_stats(p, w)
    wn = w / w.sum()
    theta = math.atan2(wn @ np.sin(p[:, 2]), wn @ np.cos(p[:, 2]))
    np.testing.assert_allclose(mean, [wn @ p[:, 0], wn @ p[:, 1], theta], atol=1e-12)
    d = p - mean
    d[:, 2] = wrap_angle(d[:, 2])
    np.testing.assert_allclose(cov, (d * wn[:, None]).T @ d, atol=1e-14)
    assert np.array_equal(cov, cov.T)


def test_bin_keys_and_masses_match_unique_and_bincount():
    rng = np.random.default_rng(2)
    p = np.column_stack([rng.normal(0, 0.4, 400), rng.normal(0, 0.4, 400),
                         rng.normal(0, 0.5, 400)])
    p[0] = (1e12, -1e12, 7.0)  # a runaway particle: clipped, no overflow into other fields
    half, top = float(1 << 20), float((1 << 21) - 1)

    def field(v):
        return np.clip(np.floor(v) + half, 0.0, top).astype(np.int64)

    ref = (field(p[:, 0] / 0.2) << 42) | (field(p[:, 1] / 0.2) << 21) | field(
        wrap_angle(p[:, 2]) / 0.17)
    keys = kld_bin_keys(p, 0.2, 0.17)
    np.testing.assert_array_equal(keys, ref)
    w = rng.random(400)
    _, labels = np.unique(keys, return_inverse=True)
    mass = np.bincount(labels, weights=w)
    np.testing.assert_allclose(kernels.bin_masses(keys, w), mass / mass.sum(), rtol=1e-14)


def test_kld_stop_is_the_first_prefix_meeting_the_bound():
    rng = np.random.default_rng(3)
    need = np.maximum(kld_bound(np.arange(41), 0.05, kld_z_quantile(0.99)), 20)
    for _ in range(50):
        drawn = rng.integers(0, 40, rng.integers(1, 400))
        seen, ref = set(), 0
        for i, b in enumerate(drawn):
            seen.add(int(b))
            if i + 1 >= need[len(seen)]:
                ref = i + 1
                break
        assert kernels.kld_stop(drawn, 40, need) == ref


def test_systematic_indices_match_cumsum_and_searchsorted():
    rng = np.random.default_rng(4)
    for n_src, n in [(1, 5), (7, 7), (300, 120), (50, 900)]:
        w = rng.random(n_src) ** 3
        u = rng.random()
        cum = kernels.cumulative(w)
        np.testing.assert_array_equal(cum, np.cumsum(w))
        ref = np.minimum(np.searchsorted(np.cumsum(w), (u + np.arange(n)) * (cum[-1] / n),
                                         side="right"), n_src - 1)
        np.testing.assert_array_equal(kernels.systematic_indices(cum, n, u), ref)
    with pytest.raises(ValueError):
        low_variance_resample(np.zeros(3), 3, np.random.default_rng(0))


def _numpy_kld_count(particles, w, rng, n_min, n_max, eps, z, bin_m, bin_rad):
    """The vectorised numpy KLD-sampling count the kernels replaced (same rng calls)."""
    _, labels = np.unique(kld_bin_keys(particles, bin_m, bin_rad), return_inverse=True)
    n_bins = int(labels.max()) + 1
    mass = np.bincount(labels, weights=w, minlength=n_bins)
    mass /= mass.sum()
    need_of_k = np.maximum(kld_bound(np.arange(n_bins + 1), eps, z), n_min)
    drawn = np.empty(0, dtype=np.int64)
    block = min(n_max, max(2 * n_min, 2 * len(w)))
    while True:
        extra = rng.permutation(np.repeat(np.arange(n_bins),
                                          rng.multinomial(block - len(drawn), mass)))
        drawn = np.concatenate([drawn, extra])
        m = len(drawn)
        first = np.full(n_bins, m, dtype=np.int64)
        np.minimum.at(first, drawn, np.arange(m))
        new_bin = np.zeros(m, dtype=np.int64)
        new_bin[first[first < m]] = 1
        ok = np.flatnonzero(np.arange(1, m + 1) >= need_of_k[np.cumsum(new_bin)])
        if ok.size:
            return int(min(ok[0] + 1, n_max))
        if m >= n_max:
            return n_max
        block = min(n_max, 4 * m)


@pytest.mark.parametrize("spread", [0.05, 0.5, 3.0])
def test_kld_sampler_draws_the_same_count_from_the_same_stream(spread):
    z = kld_z_quantile(0.99)
    sampler = KldSampler(n_min=50, n_max=5000, epsilon=0.05, z=z, bin_m=0.2,
                         bin_rad=math.radians(10))
    for seed in range(5):
        p = np.random.default_rng(seed).normal(0, spread, (300, 3))
        w = np.random.default_rng(seed + 100).random(300)
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        got = sampler.count(p, w, a)
        assert got == _numpy_kld_count(p, w, b, 50, 5000, 0.05, z, 0.2, math.radians(10))
        assert a.random() == b.random()  # and left the stream at the same place


def test_warmup_compiles_every_kernel():
    kernels.warmup()
    jitted = {name: k for name, k in vars(kernels).items() if hasattr(k, "signatures")
              and k.py_func.__module__ == kernels.__name__}  # not the imported _wrap
    assert len(jitted) == 13  # move_particles ... systematic_indices
    assert [name for name, k in jitted.items() if not k.signatures] == []
