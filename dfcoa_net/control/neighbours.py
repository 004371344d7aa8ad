"""Neighbours without communication: other UGVs found in the agent's own LiDAR scan.

Owns the scan-to-map transform and the classification of scan endpoints (DESIGN.md section 6,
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import VfhConfig
from dfcoa_net.maps import OccupancyGrid


@dataclass(frozen=True)
class Detections:
    neighbours: np.ndarray  # (K, 2) map-frame centres of the robots seen
    unknown_points: np.ndarray  # (M, 2) unexplained endpoints that are not robots
    points_map: np.ndarray  # (P, 2) every valid endpoint in the map frame, beam order
    robot_beams: np.ndarray  # (B,) bool: beams whose endpoint belongs to a detected neighbour


def scan_to_map(ranges_m, angle_min_rad: float, angle_increment_rad: float,
                pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B, 2) map-frame endpoints (nan where the range is not finite) and the (B,) valid mask."""
    r = np.asarray(ranges_m, dtype=float)
    ang = pose[2] + angle_min_rad + angle_increment_rad * np.arange(len(r))
    valid = np.isfinite(r) & (r > 0.0)
    rr = np.where(valid, r, np.nan)
    pts = np.stack([pose[0] + rr * np.cos(ang), pose[1] + rr * np.sin(ang)], axis=1)
    return pts, valid


def detect_neighbours(ranges_m, angle_min_rad: float, angle_increment_rad: float, pose_est,
                      grid: OccupancyGrid, cfg: VfhConfig, body_radius_m: float, *,
                      fit_iterations: int = 3) -> Detections:
    """Neighbours, unknown obstacle points and all endpoints from one scan (see module doc)."""
    pose = np.asarray(pose_est, dtype=float)
    r = np.asarray(ranges_m, dtype=float)
    n_beams = len(r)
    pts, valid = scan_to_map(r, angle_min_rad, angle_increment_rad, pose)
    points_map = pts[valid]
    empty = np.zeros((0, 2))
    no_beams = np.zeros(n_beams, dtype=bool)
    if len(points_map) == 0:
        return Detections(empty, empty, points_map, no_beams)
    member = np.zeros(n_beams, dtype=bool)
    member[valid] = grid.distance_at(points_map) > cfg.unexplained_m
    if not member.any():
        return Detections(empty, empty, points_map, no_beams)

    # the beam sequence with dropouts removed: +-inf beams stay and break clusters
    seq = np.flatnonzero(~np.isnan(r))
    m, p = member[seq], pts[seq]
    full_circle = n_beams > 1 and abs(abs(n_beams * angle_increment_rad) - 2 * math.pi) < (
        0.5 * abs(angle_increment_rad))
    nxt = np.append(np.arange(1, len(seq)), 0)
    with np.errstate(invalid="ignore"):
        gap = p[nxt] - p
        link = m & m[nxt] & (gap[:, 0] ** 2 + gap[:, 1] ** 2 <= cfg.cluster_gap_m**2)
    if not full_circle:
        link[-1] = False
    if link.all():  # one cluster around the whole scan: cut it anywhere
        link[-1] = False
    # rotate so the sequence starts right after a break: every cluster is then a contiguous run
    start = (int(np.argmin(link)) + 1) % len(seq)
    order = np.arange(start, start + len(seq)) % len(seq)
    m, p, link = m[order], p[order], link[order]
    pos = np.flatnonzero(m)
    run_start = np.ones(len(pos), dtype=bool)
    run_start[pos > 0] = ~link[pos[pos > 0] - 1]  # a member opens a cluster unless linked back
    cp = p[pos]  # (Q, 2) member points, clusters contiguous
    starts = np.flatnonzero(run_start)
    counts = np.diff(np.append(starts, len(pos)))
    label = np.repeat(np.arange(len(starts)), counts)

    first, last = cp[starts], cp[starts + counts - 1]
    d_first = np.hypot(*(cp - first[label]).T)
    d_last = np.hypot(*(cp - last[label]).T)
    extent = np.maximum(np.maximum.reduceat(d_first, starts), np.maximum.reduceat(d_last, starts))
    is_robot = (extent <= cfg.robot_cluster_max_m) & (counts >= cfg.min_cluster_beams)

    unknown = cp[~is_robot[label]]
    if not is_robot.any():
        return Detections(empty, unknown, points_map, no_beams)
    keep = is_robot[label]
    robot_beams = no_beams.copy()
    robot_beams[seq[order][pos][keep]] = True
    rcounts = counts[is_robot]
    rstarts = np.append(0, np.cumsum(rcounts)[:-1])
    centres = _fit_centres(cp[keep], np.repeat(np.arange(len(rcounts)), rcounts), rstarts,
                           rcounts, pose[:2], body_radius_m, fit_iterations)
    return Detections(centres, unknown, points_map, robot_beams)


def _fit_centres(cp: np.ndarray, label: np.ndarray, starts: np.ndarray, counts: np.ndarray,
                 sensor_xy: np.ndarray, radius_m: float, iterations: int) -> np.ndarray:
    """Known-radius circle centres of contiguous point clusters (Gauss-Newton, vectorised).

    Minimises sum_i (|c - p_i| - r)^2 per cluster from the push-back start; a small damping keeps
    a narrow arc (nearly parallel normals) well posed.
    """
    mean = np.add.reduceat(cp, starts, axis=0) / counts[:, None]
    ray = mean - sensor_xy
    ray /= np.maximum(np.hypot(ray[:, 0], ray[:, 1]), 1e-9)[:, None]
    c0 = mean + radius_m * ray
    c = c0.copy()
    damping = 1e-3 * counts
    for _ in range(iterations):
        v = c[label] - cp
        dist = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9)
        u = v / dist[:, None]
        f = dist - radius_m
        sums = np.add.reduceat(np.column_stack([u[:, 0] ** 2, u[:, 0] * u[:, 1], u[:, 1] ** 2,
                                                u[:, 0] * f, u[:, 1] * f]), starts, axis=0)
        a, b, d = sums[:, 0] + damping, sums[:, 1], sums[:, 2] + damping
        det = a * d - b * b
        c = c - np.column_stack([d * sums[:, 3] - b * sums[:, 4],
                                 a * sums[:, 4] - b * sums[:, 3]]) / det[:, None]
    # a cluster that is no circle can drag the fit away; keep the push-back estimate then
    bad = ~np.isfinite(c).all(axis=1) | (np.hypot(*(c - c0).T) > radius_m)
    c[bad] = c0[bad]
    return c
