"""Likelihood-field LiDAR model for MCL (paper Algorithm 3 ``likelihoodFieldSensorModel``;
docs/design.md section 6 "MCL"; Thrun, Burgard & Fox, *Probabilistic Robotics*, section 6.4).

Owns ``LikelihoodField``: the per-cell log-likelihood of a beam end point, precomputed once per
occupancy grid from its distance transform, and the vectorised evaluation of a whole scan for a
whole particle set. A field is read-only after construction, so one instance can be shared by
every ``Mcl`` in a process (several agents on the same map pay for the table once).

Per beam: ``p(z) = z_hit * N(dist; 0, sigma) + z_rand / range_max`` with ``dist`` the distance
(m) from the beam end point to the nearest obstacle, clamped at ``max_distance_m``. A scan scores
``sum_b log p(z_b)``, which cannot underflow the way a product of 120 small numbers does.
End points outside the map score as if ``dist = max_distance_m`` (ROS AMCL's convention: the
outside of a map explains nothing).

The lookup is nearest-cell at the map's resolution, as MATLAB's and AMCL's fields are; that
step-shaped likelihood puts a floor of roughly half a cell under the position error. The
``upsample`` option splits every cell u x u before the distance transform (same map, finer
field, same per-beam cost); on the tracking test u = 2 cuts the error RMS from ~5.5 cm to
~2.3 cm at 0.1 m cells. The default, 1, is the paper's (MATLAB's) model.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import LidarConfig, MclConfig
from dfcoa_net.localization import kernels
from dfcoa_net.maps import OccupancyGrid


def scan_range_limits_m(cfg: MclConfig, lidar: LidarConfig) -> tuple[float, float]:
    """The range window in which a beam counts: the LiDAR's own, capped by the model's limit.

    The paper's ``SensorLimits`` maps to ``MclConfig.sensor_range_max_m`` (MATLAB ignores
    readings beyond it); a sensor cannot report beyond its ``range_max_m`` either, so the tighter
    of the two bounds the window. The ``z_rand / range_max`` term uses the model's limit alone,
    so the field depends on the grid and the ``MclConfig`` only.
    """
    return float(lidar.range_min_m), float(min(lidar.range_max_m, cfg.sensor_range_max_m))


class LikelihoodWorkspace:
    """Reusable scratch arrays for ``LikelihoodField.log_likelihood``.

    Particles are scored in chunks of ``chunk_particles`` rows so the (chunk x beams)
    temporaries stay in cache (measured on the 2-core dev machine: 256 is the sweet spot; 5000
    particles in one piece run ~1.25x slower, chunks of 64 ~1.5x slower from call overhead),
    and allocating them on every update would cost as much as the arithmetic. Each filter
    keeps one workspace, which only grows; the field is shared, its scratch is not.
    """

    def __init__(self, chunk_particles: int = 256) -> None:
        if chunk_particles < 1:
            raise ValueError("chunk_particles must be >= 1")
        self.chunk_particles = int(chunk_particles)
        self._beams = -1

    def views(self, m: int, b: int) -> tuple[np.ndarray, ...]:
        """For m <= chunk rows and b beams: A (2m, 3), G (2m, b) and V (m, b) float32 and
        ones (b,) float32, all views of cached buffers."""
        if b > self._beams:
            c = self.chunk_particles
            self._a = np.empty((2 * c, 3), dtype=np.float32)
            self._g = np.empty(2 * c * b, dtype=np.float32)
            self._v = np.empty(c * b, dtype=np.float32)
            self._ones = np.ones(b, dtype=np.float32)
            self._beams = b
        return (self._a[: 2 * m], self._g[: 2 * m * b].reshape(2 * m, b),
                self._v[: m * b].reshape(m, b), self._ones[:b])


class LikelihoodField:
    """Precomputed ``log p(z)`` per map cell, padded by one out-of-map cell on every side.

    ``log_likelihood(poses, beam_xy_m)`` scores scans; ``log_prob_at`` / ``prob_at`` look single
    world points up (nearest cell, the same quantisation the scan evaluation uses).
    """

    def __init__(self, grid: OccupancyGrid, cfg: MclConfig, *, upsample: int | None = None) -> None:
        up = cfg.likelihood_upsample if upsample is None else upsample
        self._build(grid, upsample=up, **self.config_params(cfg))

    @classmethod
    def from_params(cls, grid: OccupancyGrid, *, sigma_m: float, max_distance_m: float,
                    z_hit: float, z_rand: float, range_max_m: float, upsample: int = 1
                    ) -> LikelihoodField:
        """A field from explicit model parameters (hand-made tests, studies)."""
        field = cls.__new__(cls)
        field._build(grid, sigma_m=sigma_m, max_distance_m=max_distance_m, z_hit=z_hit,
                     z_rand=z_rand, range_max_m=range_max_m, upsample=upsample)
        return field

    @staticmethod
    def config_params(cfg: MclConfig) -> dict[str, float]:
        return dict(sigma_m=float(cfg.measurement_noise_m),
                    max_distance_m=float(cfg.max_likelihood_distance_m), z_hit=float(cfg.z_hit),
                    z_rand=float(cfg.z_rand), range_max_m=float(cfg.sensor_range_max_m))

    def matches(self, cfg: MclConfig) -> bool:
        """True when this field was built with the sensor-model parameters of ``cfg``."""
        mine = dict(sigma_m=self.sigma_m, max_distance_m=self.max_distance_m, z_hit=self.z_hit,
                    z_rand=self.z_rand, range_max_m=self.range_max_m)
        return mine == self.config_params(cfg)

    def _build(self, grid: OccupancyGrid, *, sigma_m: float, max_distance_m: float,
               z_hit: float, z_rand: float, range_max_m: float, upsample: int) -> None:
        if not (sigma_m > 0 and max_distance_m > 0 and range_max_m > 0):
            raise ValueError("sigma_m, max_distance_m and range_max_m must be > 0")
        if z_hit < 0 or z_rand < 0 or z_hit + z_rand <= 0:
            raise ValueError("z_hit and z_rand must be >= 0 and not both 0")
        if int(upsample) != upsample or upsample < 1:
            raise ValueError("upsample must be an integer >= 1")
        self.grid = grid
        grid = grid.occupied()  # unknown cells are no obstacle to a beam (AMCL's field)
        self.upsample = int(upsample)
        if self.upsample > 1:
            # Same obstacles, cells split u x u: the distance transform (and so the field) gets
            # u-times finer steps at the same one-lookup-per-beam cost; 4x the table memory.
            u = self.upsample
            grid = OccupancyGrid(np.repeat(np.repeat(grid.blocked, u, axis=0), u, axis=1),
                                 grid.resolution_m / u, grid.origin_xy,
                                 source=f"{grid.source}+upsample({u})")
        self.sigma_m = float(sigma_m)
        self.max_distance_m = float(max_distance_m)
        self.z_hit = float(z_hit)
        self.z_rand = float(z_rand)
        self.range_max_m = float(range_max_m)

        dist_m = np.minimum(grid.distance_m, self.max_distance_m)
        logp = self._log_p(dist_m)
        self.log_p_outside = float(self._log_p(np.array(self.max_distance_m)))
        padded = np.pad(logp, 1, constant_values=self.log_p_outside).astype(np.float32)
        if padded.size >= 2**31:
            raise ValueError("grid too large for int32 flat indices")
        padded.setflags(write=False)
        self._padded = padded
        self._flat = padded.ravel()
        self._cols_p = int(padded.shape[1])
        self._rows_p = int(padded.shape[0])
        self._inv_res = 1.0 / grid.resolution_m
        # padded cell coordinate = world * inv_res + offset (the +1 is the padding ring)
        self._off_x = 1.0 - grid.origin_xy[0] * self._inv_res
        self._off_y = 1.0 - grid.origin_xy[1] * self._inv_res

    def _log_p(self, dist_m: np.ndarray) -> np.ndarray:
        # log of a sum via logaddexp, so z_hit = 0 or z_rand = 0 stay exact (-inf terms) and a
        # tiny sigma cannot underflow the Gaussian to log(0).
        with np.errstate(divide="ignore"):
            log_hit = (math.log(self.z_hit) if self.z_hit > 0 else -np.inf) - 0.5 * (
                dist_m / self.sigma_m) ** 2 - math.log(self.sigma_m * math.sqrt(2 * math.pi))
            log_rand = math.log(self.z_rand / self.range_max_m) if self.z_rand > 0 else -np.inf
        return np.logaddexp(log_hit, log_rand)

    # ----------------------------------------------------------------- point lookups
    def log_prob_at(self, xy: np.ndarray) -> np.ndarray:
        """``log p(z)`` for beam end points at world ``xy`` (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        u = np.clip(np.floor(xy[..., 0] * self._inv_res + self._off_x), 0, self._cols_p - 1)
        v = np.clip(np.floor(xy[..., 1] * self._inv_res + self._off_y), 0, self._rows_p - 1)
        return self._padded[v.astype(np.int64), u.astype(np.int64)].astype(float)

    def prob_at(self, xy: np.ndarray) -> np.ndarray:
        return np.exp(self.log_prob_at(xy))

    # ------------------------------------------------------------------ scan scoring
    def log_likelihood(
        self,
        poses: np.ndarray,
        beam_xy_m: np.ndarray,
        workspace: LikelihoodWorkspace | None = None,
    ) -> np.ndarray:
        """Sum over beams of ``log p(z)`` for each pose: (n, 3) poses -> (n,) float64.

        ``beam_xy_m`` (b, 2) are the valid beams' end points in the robot frame (sensor at the
        robot centre). Per chunk of particles: one float32 matrix product rotates and translates
        every end point straight into padded-cell units (rows [c, -s, x] and [s, c, y] times
        columns [bx, by, 1]), a compiled loop clips each into the padded table, truncates it to
        its cell and looks the cell up, and one row sum (a matrix-vector product) adds the beams.
        The two products stay with BLAS so the float32 sums are the ones the filter always had.
        """
        poses = np.ascontiguousarray(poses, dtype=float)
        beams = np.ascontiguousarray(beam_xy_m, dtype=float).reshape(-1, 2)
        n, b = poses.shape[0], beams.shape[0]
        out = np.zeros(n)
        if n == 0 or b == 0:
            return out
        ws = workspace if workspace is not None else LikelihoodWorkspace()
        m_beams = kernels.beam_matrix(beams, self._inv_res)
        for lo in range(0, n, ws.chunk_particles):
            hi = min(n, lo + ws.chunk_particles)
            m = hi - lo
            a, g, vals, ones = ws.views(m, b)
            kernels.pose_rows(poses, lo, hi, self._inv_res, self._off_x, self._off_y, a)
            np.matmul(a, m_beams, out=g)  # rows 0..m-1: x, rows m..2m-1: y (padded cells)
            kernels.cell_values(g, m, self._cols_p, self._rows_p, self._flat, vals)
            out[lo:hi] = vals @ ones
        return out
