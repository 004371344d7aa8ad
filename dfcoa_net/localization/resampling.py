"""Resampling for MCL: low-variance (systematic) resampling and KLD-sampling of the particle count
(paper Algorithm 3 ``ParticleLimits`` / ``ResamplingInterval``; DESIGN.md section 6 "MCL";
Thrun et al. table 4.4; Fox, "Adapting the sample size in particle filters through
KLD-sampling", IJRR 2003).

Owns ``low_variance_resample``, the KLD bound ``kld_bound`` and ``kld_sample_count``, which picks
how many particles the next set needs.

KLD-sampling, made vectorised: Fox draws particles one by one from the weighted set, counts the
histogram bins k they fall into, and stops at the first n with ``n >= n_chi(k)`` (and
``n >= n_min``). Here a block of i.i.d. draws is taken at once; the number of distinct bins in
every prefix comes from a first-occurrence table and one cumulative sum, so the first prefix
satisfying the test is found without a Python loop (blocks grow x4 until one suffices or
``n_max`` is reached). The set itself is then drawn by low-variance resampling with that count,
which has lower variance than keeping the i.i.d. draws.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from dfcoa_net.state import wrap_angle

_KEY_BITS = 21  # bits per axis in a bin key: +-2^20 bins of 0.2 m is +-200 km


def kld_z_quantile(kld_z: float) -> float:
    """Upper standard-normal quantile z_{1-delta} for the confidence ``kld_z = 1 - delta``.

    (ROS AMCL feeds its ``kld_z`` straight into the bound as if it were the quantile; the config
    here states a probability, so it is converted: 0.99 -> 2.326.)
    """
    return float(ndtri(kld_z))


def kld_bound(k, epsilon: float, z: float):
    """Fox's sample count for k occupied bins (Wilson-Hilferty approximation of chi^2_{k-1}).

    ``n = (k-1)/(2 eps) * (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) z)^3``, rounded up; 0 for k <= 1.
    Works on scalars (returns int) and arrays (returns int64 array).
    """
    k_arr = np.asarray(k, dtype=float)
    km1 = np.maximum(k_arr - 1.0, 1.0)
    a = 2.0 / (9.0 * km1)
    n = np.ceil(km1 / (2.0 * epsilon) * (1.0 - a + np.sqrt(a) * z) ** 3)
    n = np.where(k_arr > 1, n, 0).astype(np.int64)
    return int(n) if n.ndim == 0 else n


def low_variance_resample(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` draws by systematic resampling: one uniform offset, n evenly spaced
    pointers into the cumulative weights. Particle i is drawn floor(n w_i) or ceil(n w_i) times.
    """
    w = np.asarray(weights, dtype=float)
    cum = np.cumsum(w)
    total = cum[-1]
    if not (total > 0 and np.isfinite(total)):
        raise ValueError("weights must have a positive finite sum")
    pointers = (rng.random() + np.arange(n)) * (total / n)
    idx = np.searchsorted(cum, pointers, side="right")
    return np.minimum(idx, len(w) - 1)  # guards pointers hitting total by rounding


def kld_bin_keys(particles: np.ndarray, bin_m: float, bin_rad: float) -> np.ndarray:
    """One int64 key per particle naming its (x, y, theta) histogram bin."""
    p = np.asarray(particles, dtype=float)
    half, top = float(1 << (_KEY_BITS - 1)), float((1 << _KEY_BITS) - 1)

    def field(v: np.ndarray) -> np.ndarray:  # clipped, so a runaway particle cannot overflow
        return np.clip(np.floor(v) + half, 0.0, top).astype(np.int64)

    bx, by = field(p[:, 0] / bin_m), field(p[:, 1] / bin_m)
    bt = field(wrap_angle(p[:, 2]) / bin_rad)
    return (bx << (2 * _KEY_BITS)) | (by << _KEY_BITS) | bt


def kld_sample_count(
    particles: np.ndarray,
    weights: np.ndarray,
    rng: np.random.Generator,
    *,
    n_min: int,
    n_max: int,
    epsilon: float,
    z: float,
    bin_m: float,
    bin_rad: float,
) -> int:
    """Particle count for the next set, in [n_min, n_max], by KLD-sampling (module docstring).

    ``z`` is the normal quantile (``kld_z_quantile``), not the confidence probability.
    """
    if n_min >= n_max:
        return int(n_max)
    w = np.asarray(weights, dtype=float)
    _, labels = np.unique(kld_bin_keys(particles, bin_m, bin_rad), return_inverse=True)
    n_bins = int(labels.max()) + 1
    # Only the bin of each draw matters, so draw bins from their weight masses. A block of m
    # i.i.d. draws = multinomial counts in a uniformly random order (much cheaper than m
    # binary searches).
    mass = np.bincount(labels, weights=w, minlength=n_bins)
    mass /= mass.sum()
    # k can never exceed the bins the source set occupies: tabulate the bound once per k
    need_of_k = np.maximum(kld_bound(np.arange(n_bins + 1), epsilon, z), n_min)
    bins = np.arange(n_bins)
    drawn = np.empty(0, dtype=np.int64)
    block = min(n_max, max(2 * n_min, 2 * len(w)))
    while True:
        extra = rng.permutation(np.repeat(bins, rng.multinomial(block - len(drawn), mass)))
        drawn = np.concatenate([drawn, extra])
        m = len(drawn)
        # first[j] = index of the first draw landing in bin j (m if none)
        first = np.full(n_bins, m, dtype=np.int64)
        np.minimum.at(first, drawn, np.arange(m))
        new_bin = np.zeros(m, dtype=np.int64)
        new_bin[first[first < m]] = 1
        k = np.cumsum(new_bin)  # k[i] = occupied bins after draws 0..i
        ok = np.flatnonzero(np.arange(1, m + 1) >= need_of_k[k])
        if ok.size:
            return int(min(ok[0] + 1, n_max))
        if m >= n_max:
            return int(n_max)
        block = min(n_max, 4 * m)
