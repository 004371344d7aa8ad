"""Resampling for MCL: low-variance (systematic) resampling and KLD-sampling of the particle count
(paper Algorithm 3 ``ParticleLimits`` / ``ResamplingInterval``; docs/design.md section 6 "MCL";
Thrun et al. table 4.4; Fox, "Adapting the sample size in particle filters through
KLD-sampling", IJRR 2003).

Owns ``low_variance_resample``, the KLD bound ``kld_bound`` and ``KldSampler`` /
``kld_sample_count``, which pick how many particles the next set needs (their loops are in
``kernels.py``).

KLD-sampling, made vectorised: Fox draws particles one by one from the weighted set, counts the
histogram bins k they fall into, and stops at the first n with ``n >= n_chi(k)`` (and
``n >= n_min``). Here a block of i.i.d. draws is taken at once and one compiled pass counts the
distinct bins of every prefix and finds the first prefix satisfying the test (blocks grow x4
until one suffices or ``n_max`` is reached). The set itself is then drawn by low-variance
resampling with that count, which has lower variance than keeping the i.i.d. draws.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from dfcoa_net.localization import kernels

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
    cum = kernels.cumulative(np.ascontiguousarray(weights, dtype=float))
    total = cum[-1]
    if not (total > 0 and np.isfinite(total)):
        raise ValueError("weights must have a positive finite sum")
    return kernels.systematic_indices(cum, int(n), rng.random())


def kld_bin_keys(particles: np.ndarray, bin_m: float, bin_rad: float) -> np.ndarray:
    """One int64 key per particle naming its (x, y, theta) histogram bin."""
    return kernels.bin_keys(np.ascontiguousarray(particles, dtype=float), float(bin_m),
                            float(bin_rad), _KEY_BITS)


class KldSampler:
    """KLD-sampling's particle count (module docstring) for fixed limits and bins.

    Holds the bound n_chi(k) (at least ``n_min``) tabulated once per occupied-bin count k, so a
    resampling step only draws and counts. ``z`` is the normal quantile (``kld_z_quantile``),
    not the confidence probability.
    """

    def __init__(self, *, n_min: int, n_max: int, epsilon: float, z: float, bin_m: float,
                 bin_rad: float) -> None:
        self.n_min, self.n_max = int(n_min), int(n_max)
        self.epsilon, self.z = float(epsilon), float(z)
        self.bin_m, self.bin_rad = float(bin_m), float(bin_rad)
        self._need_of_k = self._bound_table(self.n_max)

    def _bound_table(self, k_max: int) -> np.ndarray:
        return np.maximum(kld_bound(np.arange(k_max + 1), self.epsilon, self.z), self.n_min)

    def count(self, particles: np.ndarray, weights: np.ndarray, rng: np.random.Generator) -> int:
        """Particle count for the next set, in [n_min, n_max]."""
        if self.n_min >= self.n_max:
            return self.n_max
        w = np.ascontiguousarray(weights, dtype=float)
        mass = kernels.bin_masses(kld_bin_keys(particles, self.bin_m, self.bin_rad), w)
        n_bins = len(mass)
        if n_bins >= len(self._need_of_k):  # k can never exceed the bins the source set has
            self._need_of_k = self._bound_table(n_bins)
        # Only the bin of each draw matters, so draw bins from their weight masses. A block of
        # m i.i.d. draws = multinomial counts in a uniformly random order (much cheaper than m
        # binary searches).
        bins = np.arange(n_bins)
        drawn = np.empty(0, dtype=np.int64)
        block = min(self.n_max, max(2 * self.n_min, 2 * len(w)))
        while True:
            extra = rng.permutation(np.repeat(bins, rng.multinomial(block - len(drawn), mass)))
            drawn = np.concatenate([drawn, extra]) if len(drawn) else extra
            m = len(drawn)
            enough = kernels.kld_stop(drawn, n_bins, self._need_of_k)
            if enough:
                return int(min(enough, self.n_max))
            if m >= self.n_max:
                return self.n_max
            block = min(self.n_max, 4 * m)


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

    ``z`` is the normal quantile (``kld_z_quantile``), not the confidence probability. A filter
    keeps a ``KldSampler`` instead, which tabulates the bound once.
    """
    return KldSampler(n_min=n_min, n_max=n_max, epsilon=epsilon, z=z, bin_m=bin_m,
                      bin_rad=bin_rad).count(particles, weights, rng)
