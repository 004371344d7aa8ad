"""Compiled inner loops of MCL (paper Algorithm 3; docs/design.md section 6 "MCL").

Owns the numba kernels and nothing else: the odometry-motion update of a particle set (Thrun et
al. table 5.6), the per-cell part of the likelihood-field scan score (section 6.4), the
weighted pose statistics, KLD-sampling's bin labels and stopping rule (Fox 2003) and
low-variance resampling (Thrun et al. table 4.4). ``warmup`` compiles (or loads from numba's
cache) every kernel so no timing includes compilation.

Each kernel performs the same floating-point operations in the same order as the numpy
expressions it replaced wherever the result feeds a random draw or a discrete choice (cell
indices, bin keys, the cumulative weights behind resampling): a filter run is then the same run,
draw for draw. The float32 matrix products of the scan score stay with BLAS for that reason.
Only sums that never meet a threshold (means, covariances) are accumulated in plain order,
which changes them at the level of float64 rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dfcoa_net.control.kernels import wrap_angle_kernel as _wrap


@njit(cache=True)
def move_particles(particles, z, rot1, trans, rot2, sd_rot1, sd_trans, sd_rot2):
    """Every particle (n, 3) moved by its own noisy (rot1, trans, rot2); ``z`` (3, n) are the
    standard normal draws. Returns a new (n, 3) array."""
    n = particles.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        heading = particles[i, 2] + (rot1 - sd_rot1 * z[0, i])
        trans_hat = trans - sd_trans * z[1, i]
        out[i, 0] = particles[i, 0] + trans_hat * math.cos(heading)
        out[i, 1] = particles[i, 1] + trans_hat * math.sin(heading)
        out[i, 2] = _wrap(heading + (rot2 - sd_rot2 * z[2, i]))
    return out


@njit(cache=True)
def pose_rows(poses, lo, hi, inv_res, off_x, off_y, a):
    """Fill ``a`` (2m, 3) float32, m = hi - lo, with the rows [c, -s, px] and [s, c, py] that
    rotate and translate robot-frame beam end points into padded-cell units."""
    m = hi - lo
    for i in range(m):
        p = lo + i
        c = math.cos(poses[p, 2])
        s = math.sin(poses[p, 2])
        a[i, 0] = c
        a[i, 1] = -s
        a[i, 2] = poses[p, 0] * inv_res + off_x
        a[m + i, 0] = s
        a[m + i, 1] = c
        a[m + i, 2] = poses[p, 1] * inv_res + off_y


@njit(cache=True)
def cell_values(g, m, cols, rows, table, vals):
    """``vals`` (m, b) = the padded table at the cells of ``g`` (2m, b): rows 0..m-1 are x and
    m..2m-1 y, in float32 cell units. Clipped into the table first, so truncation is floor and
    the padding ring scores everything that left the map."""
    b = g.shape[1]
    x_max = np.float32(cols - 1)
    y_max = np.float32(rows - 1)
    zero = np.float32(0.0)
    last = table.shape[0] - 1
    for i in range(m):
        for j in range(b):
            x = min(max(g[i, j], zero), x_max)
            y = min(max(g[m + i, j], zero), y_max)
            k = np.int32(y) * np.int32(cols) + np.int32(x)
            vals[i, j] = table[min(max(k, 0), last)]


@njit(cache=True)
def beam_points(ranges, idx, cos_b, sin_b, range_min, range_max):
    """(b, 2) robot-frame end points (m) of the subsampled beams ``idx`` whose range is finite
    and inside [range_min, range_max]."""
    k = idx.shape[0]
    xy = np.empty((k, 2))
    b = 0
    for j in range(k):
        r = np.float64(ranges[idx[j]])
        if math.isfinite(r) and r >= range_min and r <= range_max:
            xy[b, 0] = r * cos_b[j]
            xy[b, 1] = r * sin_b[j]
            b += 1
    return xy[:b].copy()


@njit(cache=True)
def beam_matrix(beams, inv_res):
    """The (3, b) float32 matrix [x / res; y / res; 1] of robot-frame end points (b, 2)."""
    b = beams.shape[0]
    m = np.ones((3, b), dtype=np.float32)
    for j in range(b):
        m[0, j] = beams[j, 0] * inv_res
        m[1, j] = beams[j, 1] * inv_res
    return m


@njit(cache=True)
def add_log_weights(logw, ll):
    """logw += ll, then shifted so its maximum is 0 (in place); returns exp(logw)."""
    n = logw.shape[0]
    top = -np.inf
    for i in range(n):
        logw[i] += ll[i]
        if logw[i] > top:
            top = logw[i]
    w = np.empty(n)
    for i in range(n):
        logw[i] -= top
        w[i] = math.exp(logw[i])
    return w


@njit(cache=True)
def shift_log_weights(logw):
    """``add_log_weights`` without a scan: shift to a maximum of 0 and return exp(logw)."""
    return add_log_weights(logw, np.zeros(logw.shape[0]))


@njit(cache=True)
def pose_stats(p, w):
    """Weighted mean (circular mean for theta) and weighted covariance (3, 3) with wrapped
    heading deviations; ``w`` need not be normalised."""
    n = p.shape[0]
    total = 0.0
    for i in range(n):
        total += w[i]
    sx = sy = ss = sc = 0.0
    for i in range(n):
        wi = w[i] / total
        sx += wi * p[i, 0]
        sy += wi * p[i, 1]
        ss += wi * math.sin(p[i, 2])
        sc += wi * math.cos(p[i, 2])
    mean = np.array([sx, sy, math.atan2(ss, sc)])
    cov = np.zeros((3, 3))
    d = np.empty(3)
    for i in range(n):
        wi = w[i] / total
        d[0] = p[i, 0] - mean[0]
        d[1] = p[i, 1] - mean[1]
        d[2] = _wrap(p[i, 2] - mean[2])
        for r in range(3):
            for c in range(r, 3):
                cov[r, c] += wi * d[r] * d[c]
    for r in range(3):
        for c in range(r):
            cov[r, c] = cov[c, r]
    return mean, cov


@njit(cache=True)
def bin_keys(p, bin_m, bin_rad, key_bits):
    """One int64 key per particle naming its (x, y, theta) histogram bin; each field clipped so
    a runaway particle cannot overflow into its neighbour."""
    n = p.shape[0]
    half = float(1 << (key_bits - 1))
    top = float((1 << key_bits) - 1)
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        bx = np.int64(min(max(np.floor(p[i, 0] / bin_m) + half, 0.0), top))
        by = np.int64(min(max(np.floor(p[i, 1] / bin_m) + half, 0.0), top))
        bt = np.int64(min(max(np.floor(_wrap(p[i, 2]) / bin_rad) + half, 0.0), top))
        keys[i] = (bx << (2 * key_bits)) | (by << key_bits) | bt
    return keys


@njit(cache=True)
def bin_masses(keys, w):
    """Probability mass per occupied bin, bins in increasing key order (``np.unique``'s)."""
    n = keys.shape[0]
    order = np.argsort(keys)
    label = np.empty(n, dtype=np.int64)
    n_bins = 0
    for j in range(n):
        if j > 0 and keys[order[j]] != keys[order[j - 1]]:
            n_bins += 1
        label[order[j]] = n_bins
    n_bins += 1
    mass = np.zeros(n_bins)
    for i in range(n):  # in particle order, as np.bincount adds
        mass[label[i]] += w[i]
    total = 0.0
    for j in range(n_bins):
        total += mass[j]
    for j in range(n_bins):
        mass[j] /= total
    return mass


@njit(cache=True)
def kld_stop(drawn, n_bins, need_of_k):
    """Smallest prefix length i of ``drawn`` (bin labels) with i >= need_of_k[bins occupied by
    the first i draws]; 0 when no prefix qualifies."""
    seen = np.zeros(n_bins, dtype=np.bool_)
    k = 0
    for i in range(drawn.shape[0]):
        if not seen[drawn[i]]:
            seen[drawn[i]] = True
            k += 1
        if i + 1 >= need_of_k[k]:
            return i + 1
    return 0


@njit(cache=True)
def cumulative(w):
    """Running sum of ``w``, in order (np.cumsum's)."""
    cum = np.empty(w.shape[0])
    acc = 0.0
    for i in range(w.shape[0]):
        acc += w[i]
        cum[i] = acc
    return cum


@njit(cache=True)
def systematic_indices(cum, n, u):
    """Low-variance resampling for the offset ``u`` in [0, 1): the indices that the n pointers
    (u + i) * total / n hit in the cumulative weights ``cum`` (the first entry above each)."""
    m = cum.shape[0]
    step = cum[m - 1] / n
    idx = np.empty(n, dtype=np.int64)
    j = 0
    for i in range(n):
        ptr = (u + i) * step
        # the pointers increase, so each search resumes where the last one ended
        while j < m and cum[j] <= ptr:
            j += 1
        idx[i] = min(j, m - 1)  # guards pointers hitting total by rounding
    return idx


def warmup() -> None:
    """Compile (or load from numba's cache) every kernel with the argument types MCL passes: a
    scan arrives writable or read-only, the likelihood table is read-only."""
    p = np.array([[0.0, 0.0, 0.1], [0.2, 0.1, -3.0]])
    w = np.array([0.5, 1.0])
    move_particles(p, np.zeros((3, 2)), 0.1, 0.2, 0.0, 0.01, 0.01, 0.01)
    a = np.zeros((4, 3), dtype=np.float32)
    pose_rows(p, 0, 2, 10.0, 1.0, 1.0, a)
    table, scan, read_only = (np.ones(9, dtype=np.float32) for _ in range(3))
    for x in (table, read_only):
        x.setflags(write=False)  # numba compiles read-only arrays as a type of their own
    cell_values(np.zeros((4, 3), dtype=np.float32), 2, 3, 3, table,
                np.zeros((2, 3), dtype=np.float32))
    for ranges in (scan, read_only):
        beam_points(ranges, np.arange(2), np.ones(2), np.zeros(2), 0.1, 5.0)
    beam_matrix(np.ones((2, 2)), 10.0)
    add_log_weights(np.zeros(2), np.zeros(2))
    shift_log_weights(np.zeros(2))
    pose_stats(p, w)
    kld_stop(np.zeros(3, dtype=np.int64), 1, np.arange(3, dtype=np.int64))
    bin_masses(bin_keys(p, 0.2, 0.2, 21), w)
    systematic_indices(cumulative(w), 3, 0.5)

