"""Low-variance resampling and KLD-sampling (docs/design.md section 6 "MCL"; Fox 2003)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from dfcoa_net.localization import (
    kld_bin_keys,
    kld_bound,
    kld_sample_count,
    kld_z_quantile,
    low_variance_resample,
)

Z99 = 2.3263478740  # upper 1% point of N(0, 1)


def test_z_quantile_of_the_paper_confidence():
    assert kld_z_quantile(0.99) == pytest.approx(Z99, abs=1e-9)


@pytest.mark.parametrize(("k", "expected"), [
    (0, 0), (1, 0),
    # k=2: 10 * (1 - 0.222222 + 0.471405*2.326348)^3 = 10 * 1.874431^3 = 65.86 -> 66
    (2, 66),
    # k=3: 20 * (1 - 0.111111 + 0.333333*2.326348)^3 = 20 * 1.664338^3 = 92.20 -> 93
    (3, 93),
    # k=11: 100 * (1 - 0.022222 + 0.149071*2.326348)^3 = 100 * 1.324569^3 = 232.39 -> 233
    (11, 233),
])
def test_kld_bound_hand_values(k, expected):
    assert kld_bound(k, 0.05, Z99) == expected


def test_kld_bound_tracks_the_exact_chi_square_quantile():
    ks = np.array([2, 5, 10, 50, 200, 1000])
    exact = chi2.ppf(0.99, ks - 1) / (2 * 0.05)
    approx = kld_bound(ks, 0.05, Z99)
    assert np.all(np.abs(approx - exact) / exact < 0.02)
    assert np.all(np.diff(approx) > 0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=40).filter(lambda w: sum(w) > 1e-6),
       st.integers(1, 300), st.integers(0, 2**32 - 1))
def test_low_variance_counts_are_floor_or_ceil_of_expected(w, n, seed):
    w = np.asarray(w) / np.sum(w)
    idx = low_variance_resample(w, n, np.random.default_rng(seed))
    counts = np.bincount(idx, minlength=len(w))
    expected = n * w
    assert len(idx) == n
    assert np.all(counts >= np.floor(expected - 1e-9))
    assert np.all(counts <= np.ceil(expected + 1e-9))
    assert np.all(counts[w == 0] == 0)


def test_low_variance_is_unbiased_over_offsets():
    w = np.array([0.05, 0.3, 0.0, 0.125, 0.525])
    rng = np.random.default_rng(5)
    mean_counts = np.mean([np.bincount(low_variance_resample(w, 7, rng), minlength=5)
                           for _ in range(4000)], axis=0)
    np.testing.assert_allclose(mean_counts, 7 * w, atol=0.05)


def test_bin_keys_separate_bins_and_wrap_heading():
    p = np.array([[0.05, 0.05, 0.0], [0.15, 0.05, 0.0], [0.25, 0.05, 0.0], [0.05, 0.05, 0.2],
                  [0.05, 0.05, math.pi + 0.01], [0.05, 0.05, -math.pi + 0.01], [-0.05, 0.0, 0.0]])
    keys = kld_bin_keys(p, 0.2, math.radians(10))
    assert keys[0] == keys[1]  # same 0.2 m cell
    assert len({keys[0], keys[2], keys[3], keys[6]}) == 4
    assert keys[4] == keys[5]  # pi + 0.01 wraps to -pi + 0.01


KLD = dict(epsilon=0.05, z=Z99, bin_m=0.2, bin_rad=math.radians(10))


def test_one_bin_needs_only_the_minimum():
    p = np.tile([1.0, 1.0, 0.1], (500, 1))
    n = kld_sample_count(p, np.ones(500), np.random.default_rng(0), n_min=50, n_max=5000, **KLD)
    assert n == 50


def test_count_is_the_bound_for_the_bins_seen():
    # 20 equally weighted bins: all are seen long before n reaches the bound for k = 20
    centres = np.column_stack([0.1 + 0.4 * np.arange(20), np.full(20, 0.1), np.zeros(20)])
    p = np.repeat(centres, 25, axis=0)
    n = kld_sample_count(p, np.ones(len(p)), np.random.default_rng(1), n_min=50, n_max=5000,
                         **KLD)
    assert n == kld_bound(20, 0.05, Z99) == 363


def test_weight_concentrated_in_one_bin_ignores_the_rest():
    p = np.column_stack([0.1 + 0.4 * np.arange(100), np.zeros(100), np.zeros(100)])
    w = np.full(100, 1e-12)
    w[3] = 1.0
    n = kld_sample_count(p, w, np.random.default_rng(2), n_min=50, n_max=5000, **KLD)
    assert n == 50


def test_count_is_capped_and_forced():
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(0, 30, 4000), rng.uniform(0, 30, 4000),
                         rng.uniform(-3, 3, 4000)])
    assert kld_sample_count(p, np.ones(4000), rng, n_min=50, n_max=800, **KLD) == 800
    assert kld_sample_count(p, np.ones(4000), rng, n_min=300, n_max=300, **KLD) == 300
