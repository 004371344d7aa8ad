"""Simulated 2-D LiDAR of every UGV (docs/design.md section 4; the sensor behind paper
Algorithms 1, 3).

Owns ``LidarModel``: ranges of all beams of all robots in one compiled pass, seeing the static
map and every *other* robot's disk body (dead robots included: they stay obstacles). Also owns
``march_map_ranges``, a plain fixed-step ray march used as the accuracy reference in the tests
and as the speed baseline in ``dfcoa_net.bench.lidar``.

Beam layout: ``angle_min = -fov/2``, ``increment = fov / num_beams`` (robot frame, CCW from the
heading), so with an even beam count beam ``num_beams // 2`` looks straight ahead, and a 360 deg
scan covers ``[-pi, pi)`` without a duplicated beam. The sensor sits at the body centre.

Map rays are walked cell by cell in order (Amanatides-Woo, compiled: ``world.lidar_kernels``),
and the range is the exact ray parameter where the ray enters the first blocked cell. Cells
outside the map are blocked (as in ``OccupancyGrid.is_blocked_world``), so every ray ends at the
map edge at worst; a sensor off the map or inside a blocked cell reads 0 (then no return, see
below). Where a ray passes exactly through a grid corner, the walk visits the side cell across
the horizontal boundary first. Far from obstacles the walk jumps instead of stepping, using a
distance field that holds, per cell, a lower bound on the distance from any point of the cell to
the nearest blocked cell *boundary*: the Euclidean distance transform between cell centres, minus
half a cell diagonal (centre of the blocked cell to its boundary), minus another half diagonal
(any point of this cell to its centre). A jump never enters an obstacle, so the jumps change the
cost, not the result.

Robot bodies use analytic ray-circle intersection, evaluated only for the few beams that can hit
each nearby disk. The reported range is the minimum of both. Then, in order: Gaussian noise
(``noise_std_m``) on returns, returns beyond ``range_max_m`` or below ``range_min_m`` become
``+inf`` (no usable return; ``SensorFrame`` has no other code for "too close"), and each beam is
dropped to ``nan`` with probability ``dropout_prob``. Ranges are float32.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from dfcoa_net.config import LidarConfig
from dfcoa_net.maps import OccupancyGrid

from . import lidar_kernels


def beam_layout(lidar: LidarConfig) -> tuple[float, float]:
    """(angle_min_rad, angle_increment_rad) of the scan; see the module docstring."""
    return -0.5 * lidar.fov_rad, lidar.fov_rad / lidar.num_beams


def _step_field(blocked: np.ndarray) -> np.ndarray:
    """The padded, flattened step field the map kernel walks (see the module docstring): one
    ring of blocked cells around ``blocked`` (rows, cols), -1 on blocked cells, else the
    free-space bound in cells. float64, so rounding cannot push a jump measurably into a cell."""
    padded = np.pad(np.asarray(blocked, dtype=bool), 1, constant_values=True)
    edt = ndimage.distance_transform_edt(~padded)
    field = np.where(padded, -1.0, np.maximum(edt - math.sqrt(2.0), 0.0))
    return np.ascontiguousarray(field, dtype=np.float64).ravel()


class LidarModel:
    """All robots' scans against one static map.

    ``jump_min_cells`` is the shortest distance-field jump the map walk takes (below it the walk
    goes cell by cell; ``math.inf`` makes it a pure cell walk). It only trades jumps against
    cell steps: the result does not depend on it. Construction compiles the kernels (or loads
    them from numba's cache), so no scan pays for compilation.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        lidar: LidarConfig,
        body_radius_m: float,
        *,
        jump_min_cells: float = 3.0,
    ) -> None:
        if not jump_min_cells > 0:
            raise ValueError("need jump_min_cells > 0")
        self.grid = grid
        self.lidar = lidar
        self.body_radius_m = float(body_radius_m)
        self.angle_min_rad, self.angle_increment_rad = beam_layout(lidar)
        self.jump_min_cells = float(jump_min_cells)
        self._field = _step_field(grid.blocked)
        self._rows_padded, self._cols_padded = grid.rows + 2, grid.cols + 2
        self._beam_offsets = self.angle_min_rad + self.angle_increment_rad * np.arange(
            lidar.num_beams
        )
        self._cos_off = np.cos(self._beam_offsets)
        self._sin_off = np.sin(self._beam_offsets)
        self._full_circle = math.isclose(lidar.fov_rad, 2 * math.pi, rel_tol=1e-12)
        # Compile the kernels (or load them from numba's cache) now rather than in the first scan.
        self.true_ranges(np.zeros((2, 3)), np.zeros(0, dtype=np.int64))

    # ------------------------------------------------------------------------ public
    def beam_angles(self) -> np.ndarray:
        """(B,) beam angles in the robot frame."""
        return self._beam_offsets.copy()

    def scan(
        self, poses: np.ndarray, alive: np.ndarray | None, rng: np.random.Generator,
        disks: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Ranges float32 (N, B) for the robots at ``poses`` (N, 3).

        Rows of robots with ``alive[i]`` False are not simulated and hold ``nan``; their bodies
        are still seen by the others. ``disks``: (centres (M, 2), radii (M,)) of obstacles in
        no map. ``rng`` draws the noise and the dropouts.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        n = len(poses)
        alive = np.ones(n, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
        scanners = np.flatnonzero(alive)
        out = np.full((n, self.lidar.num_beams), np.nan, dtype=np.float32)
        if len(scanners) == 0:
            return out
        true_m = self.true_ranges(poses, scanners, disks)
        out[scanners] = self._corrupt(true_m, rng)
        return out

    def true_ranges(self, poses: np.ndarray, scanners: np.ndarray,
                    disks: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Noise-free float64 ranges (S, B) of robots ``scanners``; ``inf`` where nothing is hit
        within ``range_max_m`` (``range_min_m`` applies later, after noise)."""
        # Fresh C-ordered, writable copies: the kernels are compiled for exactly that array type
        # (a read-only input would otherwise trigger a second compilation).
        poses = np.array(poses, dtype=np.float64, order="C").reshape(-1, 3)
        scanners = np.array(scanners, dtype=np.int64, order="C").ravel()
        cfg = self.lidar
        ranges = np.empty((len(scanners), cfg.num_beams))
        ox, oy = self.grid.origin_xy
        lidar_kernels.map_ranges(
            ranges, self._field, self._cols_padded, self._rows_padded, float(ox), float(oy),
            float(self.grid.resolution_m), poses, scanners, self._cos_off, self._sin_off,
            float(cfg.range_max_m), self.jump_min_cells,
        )
        # the other robots' bodies, then the obstacles in no map: disks the beams may meet
        centres, radii = poses[:, :2].copy(), np.full(len(poses), self.body_radius_m)
        owner = np.arange(len(poses), dtype=np.int64)
        if disks is not None and len(disks[0]):
            centres = np.vstack([centres, np.asarray(disks[0], dtype=float).reshape(-1, 2)])
            radii = np.concatenate([radii, np.asarray(disks[1], dtype=float)])
            owner = np.concatenate([owner, np.full(len(disks[1]), -1, dtype=np.int64)])
        lidar_kernels.disk_ranges(
            ranges, poses, scanners, self._cos_off, self._sin_off, np.ascontiguousarray(centres),
            np.ascontiguousarray(radii), owner, cfg.range_max_m, self.angle_min_rad,
            self.angle_increment_rad, self._full_circle,
        )
        ranges[ranges > cfg.range_max_m] = np.inf
        return ranges

    # ------------------------------------------------------------------------ sensor errors
    def _corrupt(self, true_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        cfg = self.lidar
        ranges = true_m
        if cfg.noise_std_m > 0 or cfg.noise_per_m > 0:
            # Drawn for every beam so the random stream does not depend on what was hit.
            std = cfg.noise_std_m if cfg.noise_per_m == 0 else (
                cfg.noise_std_m + cfg.noise_per_m * np.where(np.isfinite(ranges), ranges, 0.0))
            ranges = ranges + std * rng.standard_normal(ranges.shape)
        ranges = np.where((ranges < cfg.range_min_m) | (ranges > cfg.range_max_m), np.inf, ranges)
        out = ranges.astype(np.float32)
        if cfg.dropout_prob > 0:
            out[rng.random(out.shape) < cfg.dropout_prob] = np.nan
        if cfg.no_return_prob > 0:  # a dark or glancing surface: the beam reports nothing
            out[rng.random(out.shape) < cfg.no_return_prob] = np.inf
        return out


def warmup() -> None:
    """Compile (or load from numba's cache) the LiDAR kernels, so no timing includes compilation
    (constructing any ``LidarModel`` does the same)."""
    LidarModel(OccupancyGrid(np.zeros((4, 4), dtype=bool), 1.0), LidarConfig(), 0.5)


def march_map_ranges(
    grid: OccupancyGrid,
    origins_xy: np.ndarray,
    angles_rad: np.ndarray,
    range_max_m: float,
    step_m: float,
) -> np.ndarray:
    """Reference map ranges: sample each ray every ``step_m`` and report the first sample that
    lies in a blocked cell (outside the map counts as blocked); ``inf`` past ``range_max_m``.

    Plain numpy, vectorised over rays; the cost grows as range / step, which is what makes it a
    baseline and not the simulator.
    """
    origins_xy = np.asarray(origins_xy, dtype=float).reshape(-1, 2)
    angles_rad = np.asarray(angles_rad, dtype=float).ravel()
    c, s = np.cos(angles_rad), np.sin(angles_rad)
    ox, oy = origins_xy[:, 0], origins_xy[:, 1]
    out = np.full(len(angles_rad), np.inf)
    idx = np.arange(len(angles_rad))
    n_steps = int(math.ceil(range_max_m / step_m))
    for i in range(n_steps + 1):
        t = min(i * step_m, range_max_m)
        pts = np.stack([ox + t * c, oy + t * s], axis=-1)
        hit = grid.is_blocked_world(pts)
        out[idx[hit]] = t
        keep = ~hit
        idx, c, s, ox, oy = idx[keep], c[keep], s[keep], ox[keep], oy[keep]
        if len(idx) == 0:
            break
    return out
