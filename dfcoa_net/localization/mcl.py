"""Monte Carlo localisation of one UGV (paper Algorithm 3, MATLAB ``monteCarloLocalization``
semantics; docs/design.md section 6 "MCL").

Owns ``Mcl`` (the particle filter an agent steps once per sensor frame), ``MclEstimate`` (what a
step reports) and ``weighted_pose_stats`` (weighted mean with a circular mean for theta, and the
weighted covariance with wrapped heading deviations). The per-particle loops are compiled
(``kernels.py``).

One step, as MATLAB and ROS AMCL do it:
1. The first step after construction or ``reset`` anchors the odometry and weighs the initial
   particles with the scan (no motion). Later steps update only when |dx|, |dy| or |dtheta| of
   the odometry since the last update (odometry frame) exceeds ``update_thresholds``.
2. An update moves every particle with the odometry motion model (``motion.py``), adds the scan
   log-likelihood (``likelihood_field.py``, ``num_beams`` beams evenly subsampled, invalid ones
   dropped) to the log-weights, and takes the weighted estimate.
3. Every ``resampling_interval`` updates the set is resampled: KLD-sampling picks the count in
   [particle_min, particle_max], low-variance resampling draws it (``resampling.py``).
4. Lose and recover (AMCL's, off unless ``recovery_alpha_slow`` and ``_fast`` are set): the
   mean per-beam likelihood of the particles feeds a slow and a fast average; while the fast
   one is below the slow one (the scans suddenly fit worse: a kidnapped or lost robot), a share
   1 - fast / slow of the resampled set is drawn uniformly over the map's free cells.
Global localisation is off (Algorithm 3: ``GlobalLocalization = false``): particles start around
the given pose.

Between updates MATLAB returns the last update's estimate. Here that estimate is carried
forward by the odometry increment since the update, so a controller running every tick never
acts on a pose that lags by up to the update thresholds; ``updated`` still says whether the
filter itself ran.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.geometry import wrap_angle, wrap_angle_scalar
from dfcoa_net.localization import kernels
from dfcoa_net.localization.likelihood_field import (
    LikelihoodField,
    LikelihoodWorkspace,
    scan_range_limits_m,
)
from dfcoa_net.localization.motion import apply_odometry_increment, sample_odometry_motion
from dfcoa_net.localization.resampling import (
    KldSampler,
    kld_z_quantile,
    low_variance_resample,
)
from dfcoa_net.maps import OccupancyGrid


@dataclass(frozen=True)
class MclEstimate:
    pose: np.ndarray  # (3,) map frame [x, y, theta]
    cov: np.ndarray  # (3, 3), theta deviations wrapped
    n_particles: int
    updated: bool  # True when this step ran a filter update


def weighted_pose_stats(particles: np.ndarray, weights: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean pose (circular mean for theta) and weighted covariance (3, 3)."""
    return kernels.pose_stats(np.ascontiguousarray(particles, dtype=float),
                              np.ascontiguousarray(weights, dtype=float))


def _as_cov(cov, what: str) -> np.ndarray:
    """(3,) variances or a (3, 3) symmetric positive semi-definite matrix -> (3, 3)."""
    c = np.asarray(cov, dtype=float)
    if c.shape == (3,):
        c = np.diag(c)
    if c.shape != (3, 3) or not np.all(np.isfinite(c)):
        raise ValueError(f"{what} must be (3,) variances or a finite (3, 3) matrix")
    if not np.allclose(c, c.T, atol=1e-12) or np.linalg.eigvalsh(c).min() < -1e-12:
        raise ValueError(f"{what} must be symmetric positive semi-definite")
    return c


def _as_pose(pose, what: str) -> np.ndarray:
    p = np.asarray(pose, dtype=float).reshape(-1)
    if p.shape != (3,) or not all(map(math.isfinite, p.tolist())):
        raise ValueError(f"{what} must be a finite (3,) [x, y, theta]")
    return p


class Mcl:
    """Particle filter for one robot; see the module docstring for one step's semantics.

    ``field_or_grid``: a shared ``LikelihoodField`` (built from the same ``cfg``) or an
    ``OccupancyGrid`` to build a private one from. ``initial_cov``: (3,) variances or (3, 3);
    default ``diag(cfg.initial_cov_diag)`` (MATLAB's InitialCovariance holds variances).
    All randomness comes from ``rng``.
    """

    def __init__(
        self,
        field_or_grid: LikelihoodField | OccupancyGrid,
        cfg: MclConfig,
        lidar: LidarConfig,
        initial_pose,
        rng: np.random.Generator,
        initial_cov=None,
    ) -> None:
        if isinstance(field_or_grid, OccupancyGrid):
            field = LikelihoodField(field_or_grid, cfg)
        elif isinstance(field_or_grid, LikelihoodField):
            field = field_or_grid
            if not field.matches(cfg):
                raise ValueError("the shared LikelihoodField was built with other sensor-model "
                                 "parameters than this MclConfig")
        else:
            raise TypeError("field_or_grid must be a LikelihoodField or an OccupancyGrid")
        self.field = field
        self.cfg = cfg
        self.lidar = lidar
        self._rng = rng
        self._range_min_m, self._range_max_m = scan_range_limits_m(cfg, lidar)
        self._kld = KldSampler(n_min=cfg.particle_min, n_max=cfg.particle_max,
                               epsilon=cfg.kld_epsilon, z=kld_z_quantile(cfg.kld_z),
                               bin_m=cfg.kld_bin_m, bin_rad=cfg.kld_bin_rad)
        self._thresholds = tuple(float(t) for t in cfg.update_thresholds)
        self._workspace = LikelihoodWorkspace()
        self._w_slow = self._w_fast = 0.0  # the likelihood averages of lose-and-recover
        self._free_cells: np.ndarray | None = None
        self._beam_key: tuple | None = None
        self._beam_idx = np.zeros(0, dtype=np.int64)
        self._beam_cos = self._beam_sin = np.zeros(0)
        self.reset(initial_pose, initial_cov)

    # ------------------------------------------------------------------ state access
    @property
    def particles(self) -> np.ndarray:
        """(n, 3) current particles (a read-only view)."""
        v = self._particles.view()
        v.setflags(write=False)
        return v

    @property
    def weights(self) -> np.ndarray:
        """(n,) normalised weights of the current particles."""
        w = np.exp(self._logw - self._logw.max())
        return w / w.sum()

    @property
    def n_particles(self) -> int:
        return int(self._particles.shape[0])

    @property
    def update_count(self) -> int:
        return self._updates

    def estimate(self) -> MclEstimate:
        """The last estimate (as of the last update or reset), without stepping."""
        return MclEstimate(self._est_pose.copy(), self._est_cov.copy(), self.n_particles, False)

    def reset(self, pose, cov=None) -> None:
        """Restart around ``pose`` (e.g. from a checkpoint): ``cfg.initial_particles`` particles
        drawn from N(pose, cov); the next step re-anchors odometry and weighs the scan."""
        pose = _as_pose(pose, "pose")
        c = _as_cov(self.cfg.initial_cov_diag if cov is None else cov, "cov")
        p = self._rng.multivariate_normal(pose, c, size=self.cfg.initial_particles,
                                          method="eigh")
        p[:, 2] = wrap_angle(p[:, 2])
        self._particles = p
        self._logw = np.zeros(len(p))
        self._odom_ref: np.ndarray | None = None
        self._updates = 0
        self._w_slow = self._w_fast = 0.0
        self._est_pose, self._est_cov = weighted_pose_stats(p, np.ones(len(p)))

    # ------------------------------------------------------------------------ stepping
    def step(self, odom_pose, ranges_m, angle_min_rad: float, angle_increment_rad: float
             ) -> MclEstimate:
        """One sensor frame: odometry pose (odom frame) and a LiDAR scan (float32 ranges,
        +inf no return, nan dropout). Returns the estimate after this frame."""
        odom = _as_pose(odom_pose, "odom_pose")
        if self._odom_ref is not None:
            dx, dy = odom[0] - self._odom_ref[0], odom[1] - self._odom_ref[1]
            dth = wrap_angle_scalar(odom[2] - self._odom_ref[2])
            tx, ty, tth = self._thresholds
            if not (abs(dx) > tx or abs(dy) > ty or abs(dth) > tth):
                pose = apply_odometry_increment(self._est_pose, self._odom_ref, odom)
                return MclEstimate(pose, self._est_cov.copy(), self.n_particles, False)
            self._particles = sample_odometry_motion(
                self._particles, self._odom_ref, odom, self.cfg.motion_noise, self._rng)
        self._odom_ref = odom

        beams = self.beam_endpoints(ranges_m, angle_min_rad, angle_increment_rad)
        if len(beams):
            ll = self.field.log_likelihood(self._particles, beams, self._workspace)
            self._track_likelihood(ll, len(beams))
            w = kernels.add_log_weights(self._logw, ll)  # logw near 0 at its maximum
        else:
            w = kernels.shift_log_weights(self._logw)
        self._est_pose, self._est_cov = kernels.pose_stats(self._particles, w)
        self._updates += 1
        if self._updates % self.cfg.resampling_interval == 0:
            self._resample(w)
        return MclEstimate(self._est_pose.copy(), self._est_cov.copy(), self.n_particles, True)

    def _resample(self, w: np.ndarray) -> None:
        n = self._kld.count(self._particles, w, self._rng)
        idx = low_variance_resample(w, n, self._rng)
        self._particles = self._particles[idx]
        self._logw = np.zeros(n)
        share = self.recovery_share
        if share > 0:
            k = int(self._rng.binomial(n, share))
            if k:
                self._particles[self._rng.choice(n, k, replace=False)] = self._random_poses(k)

    @property
    def recovery_share(self) -> float:
        """The share of particles the next resampling draws at random (lose and recover)."""
        if not (self.cfg.recovery_alpha_slow > 0 and self.cfg.recovery_alpha_fast > 0):
            return 0.0
        return max(0.0, 1.0 - self._w_fast / self._w_slow) if self._w_slow > 0 else 0.0

    def _track_likelihood(self, ll: np.ndarray, n_beams: int) -> None:
        a_s, a_f = self.cfg.recovery_alpha_slow, self.cfg.recovery_alpha_fast
        if not (a_s > 0 and a_f > 0):
            return
        # the average likelihood of the set, per beam (a product over hundreds of beams
        # underflows): log-mean-exp of the scan log-likelihoods, divided by the beams
        m = float(np.max(ll))
        w_avg = math.exp((m + math.log(float(np.mean(np.exp(ll - m))))) / n_beams)
        if self._w_slow == 0.0:
            self._w_slow = self._w_fast = w_avg
        self._w_slow += a_s * (w_avg - self._w_slow)
        self._w_fast += a_f * (w_avg - self._w_fast)

    def _random_poses(self, k: int) -> np.ndarray:
        """``k`` poses uniform over the map's free cells, any heading."""
        grid = self.field.grid
        if self._free_cells is None:
            self._free_cells = np.flatnonzero(~grid.blocked.ravel())
        cells = self._rng.choice(self._free_cells, k)
        rows, cols = np.divmod(cells, grid.cols)
        xy = grid.cell_to_world(np.column_stack([cols, rows]))
        xy = xy + self._rng.uniform(-0.5, 0.5, (k, 2)) * grid.resolution_m
        return np.column_stack([xy, self._rng.uniform(-np.pi, np.pi, k)])

    def beam_endpoints(self, ranges_m, angle_min_rad: float, angle_increment_rad: float
                        ) -> np.ndarray:
        """(b, 2) robot-frame end points of the valid beams among ``num_beams`` subsampled."""
        r_all = np.ascontiguousarray(ranges_m).reshape(-1)
        if r_all.dtype not in (np.float32, np.float64):
            r_all = r_all.astype(float)
        key = (r_all.shape[0], float(angle_min_rad), float(angle_increment_rad))
        if key != self._beam_key:
            # Evenly spaced over the whole scan (i*n//k), so a 360-degree scan keeps its
            # symmetry; the trigonometry is redone only when the scan geometry changes.
            n, k = key[0], min(self.cfg.num_beams, key[0])
            self._beam_idx = (np.arange(k) * n) // k if k else np.zeros(0, dtype=np.int64)
            ang = angle_min_rad + angle_increment_rad * self._beam_idx
            self._beam_cos, self._beam_sin = np.cos(ang), np.sin(ang)
            self._beam_key = key
        return kernels.beam_points(r_all, self._beam_idx, self._beam_cos, self._beam_sin,
                                   self._range_min_m, self._range_max_m)
