"""Compiled inner loops of the world LiDAR (``world.lidar``; docs/design.md section 4).

Owns the numba kernels and nothing else: ``map_ranges`` (every beam of every scanner against the
static map) and ``disk_ranges`` (the same beams against the other robots' disks and the
obstacles in no map). The map works on a *padded, flattened* step field in cell units (node =
row * width + col in the padded frame, one ring of blocked cells around the map, so a walk that
moves one cell at a time, or jumps no further than the field allows, never needs a bounds
check). The field holds ``-1`` on blocked
cells and, on free cells, a lower bound on the distance (cells) from any point of the cell to
the nearest blocked cell; ``world.lidar`` builds it and documents the bound. No Python objects
cross into these loops.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def _next_crossing(cell, forward, p0, inv_d):
    """Ray parameter at which the ray leaves ``cell`` along one axis (inf if parallel to it):
    computed from the origin every time rather than accumulated, so each crossing is exact to
    rounding, however long the walk."""
    if inv_d == 0.0:
        return math.inf
    return (cell + forward - p0) * inv_d


@njit(cache=True, inline="always")
def _wrap(a):
    """Angle wrapped to (-pi, pi], as ``dfcoa_net.geometry.wrap_angle``."""
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


@njit(cache=True)
def _trace(field, width, u0, v0, c, s, res_m, range_max_m, jump_min_cells):
    """Ray parameter (cells) where the ray from (u0, v0) along the unit vector (c, s) enters its
    first blocked cell; inf when that is beyond ``range_max_m``. The origin lies in the padded
    frame.

    Amanatides-Woo walk: step into whichever neighbour the ray reaches first, so the cells are
    visited in order and the hit is the crossing into the first blocked one. Where the field
    guarantees ``jump_min_cells`` or more of free space around the current point (which lies in
    the current cell or on its boundary), the walk jumps that far instead and restarts from the
    cell it lands in; a landing cell can only be blocked if the landing point is on its boundary,
    which is then the entry point. The jump only saves work: the result does not depend on it.
    """
    iu = int(math.floor(u0))
    iv = int(math.floor(v0))
    node = iv * width + iu
    f = field[node]
    if f < 0.0:
        return 0.0
    su = 1 if c > 0.0 else -1
    sv = 1 if s > 0.0 else -1
    fu = 1.0 if c > 0.0 else 0.0
    fv = 1.0 if s > 0.0 else 0.0
    inv_c = 1.0 / c if c != 0.0 else 0.0  # 0 marks "never crosses this axis"
    inv_s = 1.0 / s if s != 0.0 else 0.0
    tu = _next_crossing(iu, fu, u0, inv_c)
    tv = _next_crossing(iv, fv, v0, inv_s)
    t = 0.0
    # A hair beyond range_max: the walk must not stop short of a hit that the final check, done
    # in metres like the caller's, accepts.
    t_max = range_max_m / res_m * (1.0 + 1e-12)
    while True:
        if f >= jump_min_cells:
            t += f
            if t > t_max:
                return math.inf
            iu = int(math.floor(u0 + t * c))
            iv = int(math.floor(v0 + t * s))
            node = iv * width + iu
            f = field[node]
            if f < 0.0:
                break
            tu = _next_crossing(iu, fu, u0, inv_c)
            tv = _next_crossing(iv, fv, v0, inv_s)
            continue
        # On an exact tie (the ray passes through a grid corner) the v step goes first.
        if tu < tv:
            t = tu
            iu += su
            node += su
            tu = _next_crossing(iu, fu, u0, inv_c)
        else:
            t = tv
            iv += sv
            node += sv * width
            tv = _next_crossing(iv, fv, v0, inv_s)
        if t > t_max:
            return math.inf
        f = field[node]
        if f < 0.0:
            break
    return t if t * res_m <= range_max_m else math.inf


@njit(cache=True)
def map_ranges(out, field, width, height, origin_x_m, origin_y_m, res_m, poses, scanners,
               cos_off, sin_off, range_max_m, jump_min_cells):
    """Write into ``out`` (S, B) the map range (m) of beam b of robot ``scanners[a]``; inf when
    nothing is hit within ``range_max_m``, 0 for a sensor off the map or in a blocked cell.

    ``field`` is the padded (height x width) step field of a map with its lower-left corner at
    (origin_x_m, origin_y_m); ``poses`` (N, 3) are world poses; beam b points along the heading
    rotated by the beam offset whose cosine and sine are (cos_off[b], sin_off[b])."""
    for a in range(scanners.shape[0]):
        i = scanners[a]
        u0 = (poses[i, 0] - origin_x_m) / res_m + 1.0  # + 1: the blocked ring
        v0 = (poses[i, 1] - origin_y_m) / res_m + 1.0
        # Off the map: inside the ring reads blocked; beyond it (or nan) there is no cell at all.
        on_grid = 0.0 <= u0 < width and 0.0 <= v0 < height
        ch = math.cos(poses[i, 2])
        sh = math.sin(poses[i, 2])
        for b in range(out.shape[1]):
            if not on_grid:
                out[a, b] = 0.0
                continue
            c = ch * cos_off[b] - sh * sin_off[b]
            s = sh * cos_off[b] + ch * sin_off[b]
            out[a, b] = _trace(field, width, u0, v0, c, s, res_m, range_max_m,
                               jump_min_cells) * res_m


@njit(cache=True)
def disk_ranges(out, poses, scanners, cos_off, sin_off, centres, radii, owner, reach_extra_m,
                angle_min_rad, inc_rad, full_circle):
    """Lower ``out`` (S, B) where beam b of robot ``scanners[a]`` meets disk j (centre
    ``centres[j]``, radius ``radii[j]``) first, skipping the scanner's own body (``owner[j] ==
    scanners[a]``; -1 belongs to no robot): other robots' bodies and the obstacles in no map.
    Analytic ray-circle intersection, the near root; only the beams within the disk's angular
    half-width (plus one) of its bearing are tested, and only for disks closer than their
    radius plus ``reach_extra_m``. A scanner inside a disk reads 0 on the beams pointing into
    its half.

    Beam k looks at ``angle_min_rad + k * inc_rad`` in the robot frame. Bearings are wrapped
    relative to the middle of the field of view, so that with a partial field of view, angles
    outside it map to indices outside [0, B)."""
    n_beams = out.shape[1]
    half_fov = -angle_min_rad
    for a in range(scanners.shape[0]):
        i = scanners[a]
        ch = math.cos(poses[i, 2])
        sh = math.sin(poses[i, 2])
        for j in range(centres.shape[0]):
            if owner[j] == i:
                continue
            radius_m = radii[j]
            dx = centres[j, 0] - poses[i, 0]
            dy = centres[j, 1] - poses[i, 1]
            dd = math.hypot(dx, dy)
            if not dd < reach_extra_m + radius_m:
                continue
            rel = _wrap(math.atan2(dy, dx) - poses[i, 2] - angle_min_rad - half_fov) + half_fov
            centre_k = int(round(rel / inc_rad))
            half_width = math.asin(min(1.0, radius_m / max(dd, 1e-12)))
            span = int(math.ceil(half_width / inc_rad)) + 1
            for k in range(centre_k - span, centre_k + span + 1):
                if full_circle:
                    k %= n_beams
                elif k < 0 or k >= n_beams:
                    continue
                c = ch * cos_off[k] - sh * sin_off[k]
                s = sh * cos_off[k] + ch * sin_off[k]
                # |o + t u - centre|^2 = R^2, o the scanner: t = bb - sqrt(bb^2 - (d^2 - R^2))
                bb = dx * c + dy * s
                disc = bb * bb - (dd * dd - radius_m * radius_m)
                if disc >= 0.0 and bb > 0.0:
                    t = max(bb - math.sqrt(disc), 0.0)
                    if t < out[a, k]:
                        out[a, k] = t
