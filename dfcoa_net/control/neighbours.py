"""Neighbours without communication: other UGVs found in the agent's own LiDAR scan.

Owns the scan-to-map transform and the classification of scan endpoints (docs/design.md section 6,
"Neighbours without communication"; the agents list of Algorithm 1 comes from here):

1. every valid endpoint (finite range) is put in the map frame with the pose estimate;
2. an endpoint farther than ``unexplained_m`` from every mapped obstacle (a lookup in the map's
   distance transform, ``OccupancyGrid.distance_at``) is *unexplained*;
3. consecutive unexplained beams form a cluster; a cluster breaks where the Euclidean step
   between consecutive endpoints exceeds ``cluster_gap_m`` (which includes every range jump
   larger than that) or at a beam without a return (+inf / -inf). Dropped beams (nan) are
   skipped, so a dropout inside a robot does not split it. On a full 360 deg scan the cluster
   across the last and first beam is one cluster;
4. a cluster whose extent (largest distance of its points from either of its end points) is at
   most ``robot_cluster_max_m`` and that has at least ``min_cluster_beams`` beams is a neighbour;
   anything else unexplained is an unknown obstacle.

Neighbour centre: the cluster mean pushed back along the beam by the body radius, then refined
by a few Gauss-Newton steps of the known-radius circle fit min_c sum_i (|c - p_i| - r)^2 (the
plain push-back overshoots by about (1 - pi/4) r for a fully visible half disk).

The loops are compiled (``kernels.scan_endpoints``, ``kernels.classify_scan``);
``NeighbourDetector`` keeps what a scan every tick shares: the map's distance field and the
beams' cos/sin tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import VfhConfig
from dfcoa_net.control import kernels
from dfcoa_net.maps import OccupancyGrid


@dataclass(frozen=True)
class Detections:
    neighbours: np.ndarray  # (K, 2) map-frame centres of the robots seen
    unknown_points: np.ndarray  # (M, 2) unexplained endpoints that are not robots
    points_map: np.ndarray  # (P, 2) every valid endpoint in the map frame, beam order
    robot_beams: np.ndarray  # (B,) bool: beams whose endpoint belongs to a detected neighbour


def beam_trig(n_beams: int, angle_min_rad: float, angle_increment_rad: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of every beam's angle in the robot frame: a scan's fixed geometry."""
    ang = angle_min_rad + angle_increment_rad * np.arange(n_beams)
    return np.cos(ang), np.sin(ang)


def scan_to_map(ranges_m, angle_min_rad: float, angle_increment_rad: float,
                pose: np.ndarray, trig: tuple[np.ndarray, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """(B, 2) map-frame endpoints (nan where the range is not finite) and the (B,) valid mask.

    ``trig``: the scan's ``beam_trig`` when the caller keeps it (computed here otherwise).
    """
    r = _ranges(ranges_m)
    cos_a, sin_a = trig if trig is not None else beam_trig(len(r), angle_min_rad,
                                                           angle_increment_rad)
    x, y, th = (float(v) for v in pose)
    return kernels.scan_endpoints(r, cos_a, sin_a, x, y, math.cos(th), math.sin(th))


class NeighbourDetector:
    """``detect_neighbours`` with the map's distance field and the scan's cos/sin tables kept
    between scans (one per agent)."""

    def __init__(self, grid: OccupancyGrid, cfg: VfhConfig, body_radius_m: float, *,
                 fit_iterations: int = 3):
        self._dist = np.ascontiguousarray(grid.distance_m, dtype=float)
        self._origin = (float(grid.origin_xy[0]), float(grid.origin_xy[1]))
        self._res_m = float(grid.resolution_m)
        self._cfg = cfg
        self._radius_m = float(body_radius_m)
        self._iterations = int(fit_iterations)
        self._scan_key: tuple | None = None
        self._trig = (np.zeros(0), np.zeros(0))
        self._full_circle = False

    def detect(self, ranges_m, angle_min_rad: float, angle_increment_rad: float,
               pose_est) -> Detections:
        """Neighbours, unknown obstacle points and all endpoints from one scan (module doc)."""
        r = _ranges(ranges_m)
        key = (len(r), float(angle_min_rad), float(angle_increment_rad))
        if key != self._scan_key:
            n, inc = key[0], key[2]
            self._trig = beam_trig(n, key[1], inc)
            self._full_circle = n > 1 and abs(abs(n * inc) - 2 * math.pi) < 0.5 * abs(inc)
            self._scan_key = key
        x, y, th = (float(v) for v in pose_est)
        pts, valid = kernels.scan_endpoints(r, *self._trig, x, y, math.cos(th), math.sin(th))
        c = self._cfg
        points_map, centres, unknown, robot_beams = kernels.classify_scan(
            r, pts, valid, self._dist, *self._origin, self._res_m, float(c.unexplained_m),
            float(c.cluster_gap_m) ** 2, float(c.robot_cluster_max_m), int(c.min_cluster_beams),
            self._full_circle, x, y, self._radius_m, self._iterations)
        return Detections(centres, unknown, points_map, robot_beams)


def detect_neighbours(ranges_m, angle_min_rad: float, angle_increment_rad: float, pose_est,
                      grid: OccupancyGrid, cfg: VfhConfig, body_radius_m: float, *,
                      fit_iterations: int = 3) -> Detections:
    """Neighbours, unknown obstacle points and all endpoints from one scan (see module doc).

    For a scan every tick keep a ``NeighbourDetector``; this builds one for a single call.
    """
    return NeighbourDetector(grid, cfg, body_radius_m, fit_iterations=fit_iterations).detect(
        ranges_m, angle_min_rad, angle_increment_rad, pose_est)


def _ranges(ranges_m) -> np.ndarray:
    # float32 (the sensor's type) or float64 ranges, contiguous, as the kernels take them
    r = np.ascontiguousarray(ranges_m).reshape(-1)
    return r if r.dtype in (np.float32, np.float64) else r.astype(float)
