"""Compiled inner loops of the per-agent control chain (paper Algorithm 1, Eq. 29-30;
docs/design.md section 6).

Owns the numba kernels and nothing else: the scan-to-map transform and the endpoint
classification / circle fit of neighbour detection (``neighbours.py``), the polar histogram,
repulsion, swept mask, cost J and clearances of improved VFH* and its safety filter
(``vfh.py``), the slot-squeeze search (``squeeze.py``) and the rigid re-framing of map-frame
points (``agent.py``). ``warmup`` compiles (or loads from numba's cache) every kernel with the
argument types the agent uses, so no timing includes compilation.

Each kernel does the arithmetic of the numpy expressions it replaced in the same order, so
thresholds and argmins decide as they did; only the beam directions come from cos/sin tables
(one rotation per scan instead of 2 x 360 transcendental calls) and cluster sums are taken in
plain order, which moves results at the level of float64 rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def wrap_angle_kernel(a):
    """``geometry.wrap_angle`` for one float inside kernels (the localization kernels use it)."""
    # numpy's wrap_angle, operation for operation: mod(a + pi, 2 pi) - pi, with -pi -> pi
    w = (a + _PI) % _TWO_PI - _PI
    return _PI if w == -_PI else w


_wrap = wrap_angle_kernel


@njit(cache=True, inline="always")
def _sector(bearing, n):
    # Algorithm 1's round(theta / dtheta) as an index in 0..n-1 (rint: halves to even)
    return np.int64(np.rint(bearing / (_TWO_PI / n))) % n


@njit(cache=True, inline="always")
def _distance_at(dist, ox, oy, res, x, y):
    # OccupancyGrid.distance_at for one point: nearest cell, 0 outside the map
    col = np.int64(np.floor((x - ox) / res))
    row = np.int64(np.floor((y - oy) / res))
    if col < 0 or row < 0 or col >= dist.shape[1] or row >= dist.shape[0]:
        return 0.0
    return dist[row, col]


# ------------------------------------------------------------------------- neighbours
@njit(cache=True)
def scan_endpoints(ranges, cos_a, sin_a, x, y, c, s):
    """(B, 2) map-frame end points (nan where the range is not a finite positive number) and
    the (B,) valid mask, for a sensor at (x, y) with heading cos/sin (c, s) and beam directions
    cos_a / sin_a in the robot frame."""
    n = ranges.shape[0]
    pts = np.empty((n, 2))
    valid = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        r = np.float64(ranges[i])
        if math.isfinite(r) and r > 0.0:
            valid[i] = True
            pts[i, 0] = x + r * (c * cos_a[i] - s * sin_a[i])
            pts[i, 1] = y + r * (s * cos_a[i] + c * sin_a[i])
        else:
            pts[i] = np.nan
    return pts, valid


@njit(cache=True)
def classify_scan(ranges, pts, valid, dist, ox, oy, res, unexplained_m, gap2_m2, extent_max_m,
                  min_beams, full_circle, sensor_x, sensor_y, radius_m, iterations):
    """Steps 2-4 of ``neighbours.py``'s module doc and the circle fit, in beam order.

    Returns (points_map (P, 2), neighbours (K, 2), unknown (M, 2), robot_beams (B,)).
    """
    n = ranges.shape[0]
    points_map = np.empty((n, 2))
    member = np.zeros(n, dtype=np.bool_)
    n_valid = n_member = 0
    for b in range(n):
        if valid[b]:
            points_map[n_valid] = pts[b]
            n_valid += 1
            if _distance_at(dist, ox, oy, res, pts[b, 0], pts[b, 1]) > unexplained_m:
                member[b] = True
                n_member += 1
    points_map = points_map[:n_valid].copy()
    robot_beams = np.zeros(n, dtype=np.bool_)
    if n_member == 0:
        return points_map, np.zeros((0, 2)), np.zeros((0, 2)), robot_beams

    # the beam sequence without dropouts (nan); +-inf beams stay and break clusters
    seq = np.empty(n, dtype=np.int64)
    m = 0
    for b in range(n):
        if not math.isnan(ranges[b]):
            seq[m] = b
            m += 1
    link = np.zeros(m, dtype=np.bool_)
    for q in range(m):
        a, b = seq[q], seq[(q + 1) % m]
        if member[a] and member[b]:
            gx, gy = pts[b, 0] - pts[a, 0], pts[b, 1] - pts[a, 1]
            link[q] = gx * gx + gy * gy <= gap2_m2
    if not full_circle:
        link[m - 1] = False
    if link.all():  # one cluster around the whole scan: cut it anywhere
        link[m - 1] = False
    # start right after a break, so every cluster is a contiguous run of the walk
    start = 0
    while link[start]:
        start += 1
    start = (start + 1) % m
    beam = np.empty(n_member, dtype=np.int64)  # member beams in walk order
    opens = np.empty(n_member + 1, dtype=np.int64)  # first member of each cluster
    q_mem = 0
    n_cl = 0
    for q in range(m):
        b = seq[(start + q) % m]
        if member[b]:
            if q == 0 or not link[(start + q - 1) % m]:
                opens[n_cl] = q_mem
                n_cl += 1
            beam[q_mem] = b
            q_mem += 1
    opens[n_cl] = q_mem

    is_robot = np.zeros(n_cl, dtype=np.bool_)
    n_robot = 0
    n_unknown = 0
    for k in range(n_cl):
        lo, hi = opens[k], opens[k + 1]
        fx, fy = pts[beam[lo], 0], pts[beam[lo], 1]
        lx, ly = pts[beam[hi - 1], 0], pts[beam[hi - 1], 1]
        extent = 0.0
        for i in range(lo, hi):
            px, py = pts[beam[i], 0], pts[beam[i], 1]
            extent = max(extent, math.hypot(px - fx, py - fy), math.hypot(px - lx, py - ly))
        is_robot[k] = extent <= extent_max_m and hi - lo >= min_beams
        if is_robot[k]:
            n_robot += 1
        else:
            n_unknown += hi - lo
    unknown = np.empty((n_unknown, 2))
    centres = np.empty((n_robot, 2))
    u = r = 0
    for k in range(n_cl):
        lo, hi = opens[k], opens[k + 1]
        if not is_robot[k]:
            for i in range(lo, hi):
                unknown[u] = pts[beam[i]]
                u += 1
            continue
        for i in range(lo, hi):
            robot_beams[beam[i]] = True
        centres[r] = _fit_circle(pts, beam[lo:hi], sensor_x, sensor_y, radius_m, iterations)
        r += 1
    return points_map, centres, unknown, robot_beams


@njit(cache=True)
def _fit_circle(pts, beams, sensor_x, sensor_y, radius_m, iterations):
    """Known-radius circle centre of one cluster: Gauss-Newton on sum_i (|c - p_i| - r)^2
    from the push-back start; a small damping keeps a narrow arc (nearly parallel normals)
    well posed, and a fit that runs off (no circle) falls back to the push-back."""
    count = beams.shape[0]
    mx = my = 0.0
    for i in range(count):
        mx, my = mx + pts[beams[i], 0], my + pts[beams[i], 1]
    mx, my = mx / count, my / count
    rx, ry = mx - sensor_x, my - sensor_y
    norm = max(math.hypot(rx, ry), 1e-9)
    c0x, c0y = mx + radius_m * (rx / norm), my + radius_m * (ry / norm)
    cx, cy = c0x, c0y
    damping = 1e-3 * count
    for _ in range(iterations):
        s_xx = s_xy = s_yy = s_xf = s_yf = 0.0
        for i in range(count):
            vx, vy = cx - pts[beams[i], 0], cy - pts[beams[i], 1]
            d = max(math.hypot(vx, vy), 1e-9)
            ux, uy = vx / d, vy / d
            f = d - radius_m
            s_xx += ux * ux
            s_xy += ux * uy
            s_yy += uy * uy
            s_xf += ux * f
            s_yf += uy * f
        a, b, dd = s_xx + damping, s_xy, s_yy + damping
        det = a * dd - b * b
        cx, cy = cx - (dd * s_xf - b * s_yf) / det, cy - (a * s_yf - b * s_xf) / det
    if not (math.isfinite(cx) and math.isfinite(cy)) or math.hypot(cx - c0x, cy - c0y) > radius_m:
        return c0x, c0y
    return cx, cy


# ------------------------------------------------------------------------------- VFH*
@njit(cache=True)
def relative(points, x, y):
    """The finite rows of ``points`` (N, 2) minus (x, y)."""
    n = points.shape[0]
    out = np.empty((n, 2))
    j = 0
    for i in range(n):
        if math.isfinite(points[i, 0]) and math.isfinite(points[i, 1]):
            out[j] = points[i, 0] - x, points[i, 1] - y
            j += 1
    return out[:j].copy()


@njit(cache=True)
def polar_histogram(rel, n, distance_limit_m):
    """Sum of 1/d^2 per sector over points with 0 < d <= distance_limit_m (added in order)."""
    h = np.zeros(n)
    for i in range(rel.shape[0]):
        d = math.hypot(rel[i, 0], rel[i, 1])
        if d <= distance_limit_m and d > 0.0:
            h[_sector(math.atan2(rel[i, 1], rel[i, 0]), n)] += 1.0 / (d * d)
    return h


@njit(cache=True)
def add_repulsion(h, rel_nb, d_safe_m, gain):
    """A copy of ``h`` plus gain (d_safe - d) at each neighbour closer than d_safe."""
    n = h.shape[0]
    rep = np.zeros(n)
    for i in range(rel_nb.shape[0]):
        d = math.hypot(rel_nb[i, 0], rel_nb[i, 1])
        if d < d_safe_m:
            rep[_sector(math.atan2(rel_nb[i, 1], rel_nb[i, 0]), n)] += gain * (d_safe_m - d)
    return h + rep


@njit(cache=True, inline="always")
def _reachable(rel, lim_m, skip):
    # the points a swept body can meet at all: 0 < d <= reach + radius, not skipped
    out = np.empty_like(rel)
    j = 0
    for i in range(rel.shape[0]):
        d = math.hypot(rel[i, 0], rel[i, 1])
        if not skip[i] and d <= lim_m and d > 0.0:
            out[j] = rel[i]
            j += 1
    return out[:j]


@njit(cache=True, inline="always")
def _sweep_hits(pts, c, s, radius_m, r2_m2, reach_m):
    # does the body swept along (c, s) touch a point within reach? (see vfh.swept_mask)
    for i in range(pts.shape[0]):
        x = c * pts[i, 0] + s * pts[i, 1]
        y = c * pts[i, 1] - s * pts[i, 0]
        if abs(y) < radius_m and x > 0.0 and x - math.sqrt(max(r2_m2 - y * y, 0.0)) < reach_m:
            return True
    return False


@njit(cache=True)
def swept_mask(rel, cos_c, sin_c, radius_m, r2_m2, reach_m, lim_m):
    """Per sector (centre directions cos_c / sin_c): does the swept body hit a point within
    ``reach_m``? Points farther than ``lim_m`` = reach + radius cannot be hit."""
    n = cos_c.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    pts = _reachable(rel, lim_m, np.zeros(rel.shape[0], dtype=np.bool_))
    for k in range(n):
        out[k] = _sweep_hits(pts, cos_c[k], sin_c[k], radius_m, r2_m2, reach_m)
    return out


@njit(cache=True)
def static_sweep_hits(rel_all, rel_nb, body2_m2, c, s, radius_m, r2_m2, reach_m, lim_m):
    """``swept_mask`` for the one direction (c, s), over the points not within
    sqrt(body2_m2) of any detected neighbour centre (the static part of the scan)."""
    return _sweep_hits(_reachable(rel_all, lim_m, _on_bodies(rel_all, rel_nb, body2_m2)), c, s,
                       radius_m, r2_m2, reach_m)


@njit(cache=True)
def _on_bodies(rel, rel_nb, body2_m2):
    """Per point: within sqrt(body2_m2) of a detected neighbour centre."""
    on = np.zeros(rel.shape[0], dtype=np.bool_)
    for i in range(rel.shape[0]):
        for j in range(rel_nb.shape[0]):
            dx, dy = rel[i, 0] - rel_nb[j, 0], rel[i, 1] - rel_nb[j, 1]
            if dx * dx + dy * dy < body2_m2:
                on[i] = True
                break
    return on


@njit(cache=True)
def select_direction(h, free, centres, theta_goal, theta_r, alpha, beta, gamma):
    """argmin over free sectors of J (Eq. 29), first on ties; -1 when none is free."""
    best_k = -1
    best = np.inf
    for k in range(h.shape[0]):
        if not free[k]:
            continue
        j = (alpha * h[k] + beta * abs(_wrap(centres[k] - theta_goal))
             + gamma * abs(_wrap(centres[k] - theta_r)))
        if best_k < 0 or j < best:
            best_k, best = k, j
    return best_k


@njit(cache=True)
def corridor_clearance(rel, c, s, half_width_m, r2_m2):
    """Min over points ahead (x > 0) inside |y| < half width of x - sqrt(max(r^2 - y^2, 0))
    along the direction (c, s); inf when there is none."""
    best = np.inf
    for i in range(rel.shape[0]):
        x = c * rel[i, 0] + s * rel[i, 1]
        y = c * rel[i, 1] - s * rel[i, 0]
        if x > 0.0 and abs(y) < half_width_m:
            best = min(best, x - math.sqrt(max(r2_m2 - y * y, 0.0)))
    return best


@njit(cache=True)
def off_bodies(rel, rel_nb, body2_m2):
    """The points not within sqrt(body2_m2) of any detected neighbour centre."""
    return rel[~_on_bodies(rel, rel_nb, body2_m2)].copy()


@njit(cache=True)
def neighbour_gap(rel_nb, c, s, half_width_m, two_r_m):
    """Min centre distance of the neighbours ahead inside |y| < half width, minus 2 r."""
    best = np.inf
    for i in range(rel_nb.shape[0]):
        x = c * rel_nb[i, 0] + s * rel_nb[i, 1]
        y = c * rel_nb[i, 1] - s * rel_nb[i, 0]
        if x > 0.0 and abs(y) < half_width_m:
            best = min(best, math.hypot(x, y))
    return best - two_r_m


@njit(cache=True)
def near_points(rel, near_m):
    """The points closer than ``near_m`` and the smallest distance of all (inf: none)."""
    out = np.empty_like(rel)
    j = 0
    d_min = np.inf
    for i in range(rel.shape[0]):
        d = math.hypot(rel[i, 0], rel[i, 1])
        d_min = min(d_min, d)
        if d < near_m:
            out[j] = rel[i]
            j += 1
    return out[:j].copy(), d_min


# ---------------------------------------------------------------------- squeeze, frames
@njit(cache=True)
def squeeze_index(path, sx, sy, kappas, dist, ox, oy, res, half_cell_m, need_m):
    """Index into ``kappas`` of the slot squeeze (see ``squeeze.py``): the first factor whose
    every predicted target along ``path`` (T, 3) has clearance >= need_m, else the factor
    with the most room (first on ties)."""
    n_k = kappas.shape[0]
    best_k = 0
    best = -np.inf
    for k in range(n_k):
        syk = sy * kappas[k]
        ok = True
        worst = np.inf
        for t in range(path.shape[0]):
            c, s = math.cos(path[t, 2]), math.sin(path[t, 2])
            tx = path[t, 0] + c * sx - s * syk
            ty = path[t, 1] + s * sx + c * syk
            clearance = _distance_at(dist, ox, oy, res, tx, ty) - half_cell_m
            ok = ok and clearance >= need_m
            worst = min(worst, clearance)
        if ok:
            return k
        if worst > best:
            best_k, best = k, worst
    return best_k


@njit(cache=True)
def reframe(points, ox, oy, new_x, new_y, c, s):
    """Points (N, 2) relative to (ox, oy), rotated by (c, s) and moved to (new_x, new_y)."""
    out = np.empty_like(points)
    for i in range(points.shape[0]):
        rx, ry = points[i, 0] - ox, points[i, 1] - oy
        out[i] = (c * rx - s * ry) + new_x, (s * rx + c * ry) + new_y
    return out


def warmup() -> None:
    """Compile (or load from numba's cache) every kernel with the argument types the agent
    passes: a scan arrives writable (decoded from the network) or read-only (the in-process
    world's), the map's distance field is always read-only."""
    ones, zeros = np.ones(4), np.zeros(4)
    dist, scan = np.ones((3, 3)), np.array([1.0, np.inf, np.nan, 1.0], dtype=np.float32)
    read_only = scan.copy()
    for a in (dist, read_only):
        a.setflags(write=False)  # numba compiles read-only arrays as a type of their own
    for ranges in (scan, read_only):
        pts, valid = scan_endpoints(ranges, ones, zeros, 0.5, 0.5, 1.0, 0.0)
        classify_scan(ranges, pts, valid, dist, 0.0, 0.0, 1.0, 0.25, 0.09, 0.8, 2, True, 0.5,
                      0.5, 0.25, 3)
    rel = relative(np.ones((3, 2)), 0.5, 0.5)
    h = add_repulsion(polar_histogram(rel, 4, 3.5), rel, 8.5, 3.5)
    swept_mask(rel, ones, zeros, 0.35, 0.1225, 0.9, 1.25)
    static_sweep_hits(rel, rel, 0.25, 1.0, 0.0, 0.35, 0.1225, 0.9, 1.25)
    select_direction(h, np.ones(4, dtype=np.bool_), zeros, 0.0, 0.0, 1.0, 5.0, 2.0)
    corridor_clearance(rel, 1.0, 0.0, 0.35, 0.0625)
    neighbour_gap(rel, 1.0, 0.0, 0.6, 0.5)
    off_bodies(rel, rel, 0.25)
    near_points(rel, 2.0)
    squeeze_index(np.zeros((2, 3)), 1.0, 1.0, np.ones(2), dist, 0.0, 0.0, 1.0, 0.5, 0.5)
    reframe(rel, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0)

