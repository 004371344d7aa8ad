"""Simulated 2-D LiDAR of every UGV (DESIGN.md section 4; the sensor behind paper Algorithms 1, 3).

Owns ``LidarModel``: ranges of all beams of all robots in one vectorised pass, seeing the static
map and every *other* robot's disk body (dead robots included: they stay obstacles). Also owns
``march_map_ranges``, a plain fixed-step ray march used as the accuracy reference in the tests
and as the speed baseline in ``dfcoa_net.bench.lidar``.

Beam layout: ``angle_min = -fov/2``, ``increment = fov / num_beams`` (robot frame, CCW from the
heading), so with an even beam count beam ``num_beams // 2`` looks straight ahead, and a 360 deg
scan covers ``[-pi, pi)`` without a duplicated beam. The sensor sits at the body centre.

Map rays use sphere tracing on a distance field, made exact by a cell walk. The field holds, per
cell, a lower bound on the distance from any point of the cell to the nearest blocked cell
*boundary*: the Euclidean distance transform between cell centres, minus half a cell diagonal
(centre of the blocked cell to its boundary), minus another half diagonal (any point of this cell
to its centre). Each step is the larger of that bound and the distance to the next cell boundary
along the ray: the first never enters an obstacle, the second never jumps over a cell, so no
obstacle is skipped (not even a clipped corner) and the hit is placed exactly where the ray
enters the first blocked cell (slab test). Far from obstacles the steps are long; close to them
the walk is cell by cell, and beams still going after a few iterations are finished in chunks
(see ``LidarModel``). Cells outside the map are blocked (as in
``OccupancyGrid.is_blocked_world``), so every ray ends at the map edge at worst.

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
from dfcoa_net.state import wrap_angle

# Not a tunable: the overshoot (cells) that puts a cell-boundary step inside the next cell.
_CELL_EPS = 1e-6


def beam_layout(lidar: LidarConfig) -> tuple[float, float]:
    """(angle_min_rad, angle_increment_rad) of the scan; see the module docstring."""
    return -0.5 * lidar.fov_rad, lidar.fov_rad / lidar.num_beams


class LidarModel:
    """All robots' scans against one static map.

    ``sphere_iterations`` caps the vectorised sphere-tracing loop; the few beams still marching
    after it (they graze a surface, where sphere steps shrink to single cells) are finished by
    an exact cell walk that handles ``walk_chunk`` cells per axis and beam in each numpy call.
    Both only trade Python overhead against wasted array work: the result does not depend on
    them.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        lidar: LidarConfig,
        body_radius_m: float,
        *,
        sphere_iterations: int = 16,
        walk_chunk: int = 16,
    ) -> None:
        if sphere_iterations < 0 or walk_chunk < 4:
            raise ValueError("need sphere_iterations >= 0 and walk_chunk >= 4")
        self.grid = grid
        self.lidar = lidar
        self.body_radius_m = float(body_radius_m)
        self.angle_min_rad, self.angle_increment_rad = beam_layout(lidar)
        self.sphere_iterations = int(sphere_iterations)
        self.walk_chunk = int(walk_chunk)
        self._res_m = grid.resolution_m
        # Blocked padding: rays stop at the map edge, and a walk chunk that starts in free space
        # (at most walk_chunk cells per axis) never indexes outside the padded array.
        self._pad = self.walk_chunk + 2
        blocked = np.pad(grid.blocked, self._pad, constant_values=True)
        self._rows_padded, self._cols_padded = blocked.shape
        # Cell units. EDT between centres minus half a diagonal bounds the distance from a cell
        # centre to the nearest blocked square from below; another half diagonal covers any point
        # of the cell. Free cells next to obstacles clamp at 0 (the cell-walk step takes over);
        # blocked cells hold -1, so "field < 0" is the hit test.
        edt = ndimage.distance_transform_edt(~blocked)
        field = np.where(blocked, -1.0, np.maximum(edt - math.sqrt(2.0), 0.0))
        self._step_field = field.astype(np.float32).ravel()
        self._blocked_flat = blocked.ravel()
        self._beam_offsets = self.angle_min_rad + self.angle_increment_rad * np.arange(
            lidar.num_beams
        )
        self._full_circle = math.isclose(lidar.fov_rad, 2 * math.pi, rel_tol=1e-12)

    # ------------------------------------------------------------------------ public
    def beam_angles(self) -> np.ndarray:
        """(B,) beam angles in the robot frame."""
        return self._beam_offsets.copy()

    def scan(
        self, poses: np.ndarray, alive: np.ndarray | None, rng: np.random.Generator
    ) -> np.ndarray:
        """Ranges float32 (N, B) for the robots at ``poses`` (N, 3).

        Rows of robots with ``alive[i]`` False are not simulated and hold ``nan``; their bodies
        are still seen by the others. ``rng`` draws the noise and the dropouts.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        n = len(poses)
        alive = np.ones(n, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
        scanners = np.flatnonzero(alive)
        out = np.full((n, self.lidar.num_beams), np.nan, dtype=np.float32)
        if len(scanners) == 0:
            return out
        true_m = self.true_ranges(poses, scanners)
        out[scanners] = self._corrupt(true_m, rng)
        return out

    def true_ranges(self, poses: np.ndarray, scanners: np.ndarray) -> np.ndarray:
        """Noise-free float64 ranges (S, B) of robots ``scanners``; ``inf`` where nothing is hit
        within ``range_max_m`` (``range_min_m`` applies later, after noise)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        scanners = np.asarray(scanners, dtype=np.int64)
        angles = poses[scanners, 2:3] + self._beam_offsets  # (S, B) map-frame beam angles
        cos_a, sin_a = np.cos(angles).ravel(), np.sin(angles).ravel()
        n_beams = self.lidar.num_beams
        origins = np.repeat(poses[scanners, :2], n_beams, axis=0)
        ranges = self._trace_map(origins, cos_a, sin_a)
        self._hit_bodies(ranges, poses, scanners, cos_a, sin_a)
        ranges[ranges > self.lidar.range_max_m] = np.inf
        return ranges.reshape(len(scanners), n_beams)

    # ------------------------------------------------------------------------ map rays
    def _trace_map(
        self, origins_xy: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray
    ) -> np.ndarray:
        """Map range (m) per beam; ``inf`` beyond range_max.

        Each iteration steps ``max(sphere step, step into the next cell along the ray)``: the
        sphere step is free space by construction and the cell step cannot jump over a cell, so
        no obstacle is ever skipped and the first blocked cell the ray enters is found exactly.
        """
        res = self._res_m
        ox, oy = self.grid.origin_xy
        # Padded cell units: the integer part of a coordinate is its cell index. Origins off
        # the map are clamped into the blocked border (they then report no return).
        u0 = np.clip((origins_xy[:, 0] - ox) / res + self._pad, 0.0, self._cols_padded - 1.0)
        v0 = np.clip((origins_xy[:, 1] - oy) / res + self._pad, 0.0, self._rows_padded - 1.0)
        t_max = self.lidar.range_max_m / res
        m = len(u0)
        c = np.where(cos_a == 0.0, 1e-30, cos_a)  # keeps 1/c finite-signed; never crosses then
        s = np.where(sin_a == 0.0, 1e-30, sin_a)
        # One stacked state array, so dropping finished beams is a single fancy-index.
        state = np.stack([
            u0, v0, c, s, np.zeros(m), np.zeros(m), np.arange(m, dtype=float),
            (c > 0).astype(float), (s > 0).astype(float), 1.0 / c, 1.0 / s,
        ])
        finished = []
        field, cols = self._step_field, self._cols_padded
        for _ in range(self.sphere_iterations):
            u, v, c, s, t, _, _, bu, bv, inv_c, inv_s = state
            pu = u + t * c
            pv = v + t * s
            iu = pu.astype(np.intp)
            iv = pv.astype(np.intp)
            sphere = field[iv * cols + iu]
            done = (sphere < 0) | (t > t_max)
            # Parameter distance to the next cell boundary on either axis, plus a hair so the
            # point lands inside the next cell.
            walk = np.minimum((iu + bu - pu) * inv_c, (iv + bv - pv) * inv_s) + _CELL_EPS
            step = np.maximum(sphere, walk)
            if done.any():
                finished.append(state[:, done])
                keep = ~done
                state, step = state[:, keep], step[keep]
                if state.shape[1] == 0:
                    break
            state[5] = step
            state[4] += step
        if state.shape[1]:
            finished.append(self._walk_cells(state, t_max))
        u, v, c, s, t, last, beam = np.concatenate(finished, axis=1)[:7]
        pu, pv = u + t * c, v + t * s
        hit = self._blocked_flat[pv.astype(np.intp) * cols + pu.astype(np.intp)]
        hit &= t - last <= t_max
        result = np.full(m, np.inf)
        result[beam[hit].astype(np.intp)] = self._entry_t(
            u[hit], v[hit], c[hit], s[hit], t[hit] - last[hit], t[hit]
        )
        result *= res
        result[result > self.lidar.range_max_m] = np.inf
        return result

    def _walk_cells(self, state: np.ndarray, t_max: float) -> np.ndarray:
        """Exact cell-by-cell traversal for the beams left after sphere tracing.

        Per chunk and beam: the current point, then the next ``walk_chunk`` boundary crossings
        on each axis in order; the midpoint between consecutive ones lies in the next cell the
        ray visits.
        Returns finished state columns in the layout of ``_trace_map`` (t inside the first
        blocked cell, ``t - last`` at the crossing where the ray entered it).
        """
        k = np.arange(self.walk_chunk)
        cols = self._cols_padded
        finished = []
        while state.shape[1]:
            u, v, c, s, t, _, _, bu, bv, inv_c, inv_s = state
            pu, pv = u + t * c, v + t * s
            tu = t + (pu.astype(np.intp) + bu - pu) * inv_c
            tv = t + (pv.astype(np.intp) + bv - pv) * inv_s
            tu = tu[:, None] + k * np.abs(inv_c)[:, None]
            tv = tv[:, None] + k * np.abs(inv_s)[:, None]
            t_end = np.minimum(tu[:, -1], tv[:, -1])  # both axes' crossings known up to here
            # t itself leads: the sphere loop's last step was never checked, so the current
            # cell is the first one visited.
            cross = np.concatenate([t[:, None], np.sort(np.concatenate([tu, tv], axis=1), axis=1)],
                                   axis=1)
            # Crossings past t_end may be astronomically far (an axis-parallel ray): clamp them
            # so every sampled index stays in the padded array; they are masked out anyway.
            cross = np.minimum(cross, t_end[:, None])
            mid = 0.5 * (cross[:, :-1] + cross[:, 1:])
            cell = (v[:, None] + mid * s[:, None]).astype(np.intp) * cols + (
                u[:, None] + mid * c[:, None]
            ).astype(np.intp)
            # Segments ending before t_end are complete; the next chunk restarts from the middle
            # of the last of them (a point strictly inside a checked free cell, never on a
            # boundary, so no cell is skipped or ambiguous).
            valid = cross[:, 1:] < t_end[:, None]
            blocked = self._blocked_flat[cell] & valid
            first = np.argmax(blocked, axis=1)
            rows = np.arange(len(first))
            hit = blocked[rows, first]
            resume = mid[rows, np.sum(valid, axis=1) - 1]
            # A hit in the current cell was entered during the previous step (t - last).
            entry = np.where(first == 0, t - state[5], cross[rows, first])
            state[5] = np.where(hit, mid[rows, first] - entry, 0.0)
            state[4] = np.where(hit, mid[rows, first], resume)
            done = hit | (state[4] > t_max)
            finished.append(state[:, done])
            state = state[:, ~done]
        return np.concatenate(finished, axis=1) if finished else state

    @staticmethod
    def _entry_t(u0, v0, c, s, t_free, t_hit):
        """Ray parameter where the ray enters the blocked cell containing the point at
        ``t_hit`` (slab test on that unit square), kept inside [t_free, t_hit]."""
        cu = np.floor(u0 + t_hit * c)
        cv = np.floor(v0 + t_hit * s)
        with np.errstate(divide="ignore", invalid="ignore"):
            tu = np.where(c > 0, cu - u0, cu + 1.0 - u0) / c
            tv = np.where(s > 0, cv - v0, cv + 1.0 - v0) / s
        tu = np.where(c == 0, -np.inf, tu)
        tv = np.where(s == 0, -np.inf, tv)
        return np.clip(np.maximum(tu, tv), t_free, t_hit)

    # ------------------------------------------------------------------------ robot bodies
    def _hit_bodies(self, ranges, poses, scanners, cos_a, sin_a) -> None:
        """Lower ``ranges`` (flat, S*B) where a beam meets another robot's disk first.

        A scanner inside another disk (an overlap the collision rule prevents) reads 0 there,
        which the range_min check turns into no return."""
        n = len(poses)
        if n < 2:
            return
        radius = self.body_radius_m
        reach = self.lidar.range_max_m + radius
        # Pairs (scanner row a, body j) with the disk possibly in range, j != scanner.
        d = poses[None, :, :2] - poses[scanners, None, :2]  # (S, N, 2)
        dist = np.hypot(d[..., 0], d[..., 1])
        a_idx, j_idx = np.nonzero((dist < reach) & (scanners[:, None] != np.arange(n)))
        if len(a_idx) == 0:
            return
        dx, dy, dd = d[a_idx, j_idx, 0], d[a_idx, j_idx, 1], dist[a_idx, j_idx]
        inc = self.angle_increment_rad
        n_beams = self.lidar.num_beams
        # Bearing of the disk centre relative to the middle of the field of view, so that
        # angles outside a partial field of view map to indices outside [0, B).
        half_fov = 0.5 * self.lidar.fov_rad
        bearing = np.arctan2(dy, dx) - poses[scanners[a_idx], 2]
        rel = wrap_angle(bearing - self.angle_min_rad - half_fov) + half_fov
        centre_k = np.rint(rel / inc).astype(np.int64)
        half_width = np.arcsin(np.minimum(1.0, radius / np.maximum(dd, 1e-12)))
        span = np.ceil(half_width / inc).astype(np.int64) + 1
        counts = 2 * span + 1
        pair = np.repeat(np.arange(len(a_idx)), counts)
        starts = np.cumsum(counts) - counts
        k = centre_k[pair] + (np.arange(pair.size) - starts[pair]) - span[pair]
        if self._full_circle:
            k %= n_beams
        else:
            ok = (k >= 0) & (k < n_beams)
            pair, k = pair[ok], k[ok]
        beam = a_idx[pair] * n_beams + k
        # |o + t u - c|^2 = R^2 with o at the scanner: t = b - sqrt(b^2 - (|c - o|^2 - R^2)).
        b = dx[pair] * cos_a[beam] + dy[pair] * sin_a[beam]
        disc = b * b - (dd[pair] ** 2 - radius * radius)
        hits = (disc >= 0) & (b > 0)
        t_hit = np.maximum(b[hits] - np.sqrt(disc[hits]), 0.0)
        np.minimum.at(ranges, beam[hits], t_hit)

    # ------------------------------------------------------------------------ sensor errors
    def _corrupt(self, true_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        cfg = self.lidar
        ranges = true_m
        if cfg.noise_std_m > 0:
            # Drawn for every beam so the random stream does not depend on what was hit.
            ranges = ranges + cfg.noise_std_m * rng.standard_normal(ranges.shape)
        ranges = np.where((ranges < cfg.range_min_m) | (ranges > cfg.range_max_m), np.inf, ranges)
        out = ranges.astype(np.float32)
        if cfg.dropout_prob > 0:
            out[rng.random(out.shape) < cfg.dropout_prob] = np.nan
        return out


def march_map_ranges(
    grid: OccupancyGrid,
    origins_xy: np.ndarray,
    angles_rad: np.ndarray,
    range_max_m: float,
    step_m: float,
) -> np.ndarray:
    """Reference map ranges: sample each ray every ``step_m`` and report the first sample that
    lies in a blocked cell (outside the map counts as blocked); ``inf`` past ``range_max_m``.

    Vectorised over rays like ``LidarModel``; the cost grows as range / step, which is what makes
    it a baseline and not the simulator.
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
