"""Improved VFH* with inter-agent repulsion (paper Algorithm 1, Eq. 29, Table 2) and the safety
filter that wraps the formation command with it (DESIGN.md section 6).

Owns: the polar histogram (map-frame bearings, weight 1/d^2 for points within the distance
limit, Algorithm 1 step 1), the repulsion lambda (d_safe - d) added at each neighbour's bearing
(step 2), the binary histogram with hysteresis thresholds [low, high], the swept-body mask, the
candidate set and the cost J = alpha C_obs + beta |wrap(theta - theta_goal)| +
gamma |wrap(theta - theta_r)| (steps 3-4, Eq. 29), and ``SafetyFilter``.

Sector k (0..n-1) is centred on the map-frame bearing wrap(k * 2 pi / n), exactly Algorithm 1's
theta_bin = round(theta / dtheta) * dtheta. Two choices beyond the paper, both standard VFH+:

* hysteresis: a sector becomes blocked above ``threshold_high``, free below ``threshold_low``
  and otherwise keeps its previous state (the state lives in ``VfhStar``);
* swept mask (in place of VFH+'s enlargement): a sector is masked when the body (r + margin)
  travelling along it would touch a scan point within ``avoid_distance_m``, so a chosen direction
  is one the body can actually drive along and a gap is a candidate only when the robot fits
  through it, while a wall running beside the robot does not mask the directions along it.

C_turn uses the robot's heading theta_r as in Algorithm 1 (MATLAB's controllerVFH uses the
previous choice instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import ControllerConfig, RobotConfig, VfhConfig
from dfcoa_net.state import wrap_angle

_TWO_PI = 2.0 * math.pi


def sector_centres(n: int) -> np.ndarray:
    """Map-frame bearing of each sector's centre, wrapped to (-pi, pi]."""
    return wrap_angle(np.arange(n) * (_TWO_PI / n))


def sector_of(bearing, n: int):
    """Algorithm 1's round(theta / dtheta), as a sector index in 0..n-1."""
    k = np.rint(np.asarray(bearing, dtype=float) / (_TWO_PI / n)).astype(np.int64) % n
    return int(k) if k.ndim == 0 else k


def polar_histogram(rel_xy: np.ndarray, n: int, distance_limit_m: float) -> np.ndarray:
    """Sum of 1/d^2 per sector over points (relative to the robot) with d <= distance_limit_m."""
    d = np.hypot(rel_xy[:, 0], rel_xy[:, 1])
    sel = (d <= distance_limit_m) & (d > 0.0)
    k = sector_of(np.arctan2(rel_xy[sel, 1], rel_xy[sel, 0]), n)
    return np.bincount(k, weights=1.0 / d[sel] ** 2, minlength=n).astype(float)


def add_repulsion(h: np.ndarray, rel_nb: np.ndarray, d_safe_m: float, gain: float) -> np.ndarray:
    """A copy of ``h`` plus gain (d_safe - d) at each neighbour closer than d_safe (step 2)."""
    out = np.array(h, dtype=float)
    if len(rel_nb) == 0:
        return out
    d = np.hypot(rel_nb[:, 0], rel_nb[:, 1])
    sel = d < d_safe_m
    k = sector_of(np.arctan2(rel_nb[sel, 1], rel_nb[sel, 0]), len(out))
    return out + np.bincount(k, weights=gain * (d_safe_m - d[sel]), minlength=len(out))


def swept_mask(rel_xy: np.ndarray, n: int, radius_m: float, reach_m: float) -> np.ndarray:
    """Sectors along whose centre direction the body (radius ``radius_m``) hits a point within
    ``reach_m`` of travel.

    This replaces VFH+'s enlargement (every sector within asin(r/d) of a point's bearing): next
    to a parallel wall at 0.55 m that rule masks every direction leaning toward the wall at all,
    so a robot squeezed past an obstacle could never hand back to formation keeping. The swept
    test masks only the directions that really lead into something soon (measured: a direction
    12.8 deg toward that wall is the first one masked with r = 0.35 m, reach 0.9 m).
    """
    if len(rel_xy) == 0:
        return np.zeros(n, dtype=bool)
    d = np.hypot(rel_xy[:, 0], rel_xy[:, 1])
    pts = rel_xy[(d <= reach_m + radius_m) & (d > 0.0)]
    if len(pts) == 0:
        return np.zeros(n, dtype=bool)
    centres = sector_centres(n)
    c, s = np.cos(centres)[:, None], np.sin(centres)[:, None]
    x = c * pts[None, :, 0] + s * pts[None, :, 1]  # (n, P) along each direction
    y = c * pts[None, :, 1] - s * pts[None, :, 0]  # (n, P) across it
    # only points ahead along a direction can be run into; one already inside the radius must
    # not mask the directions leading away from it, or a robot grazing a corner could never leave
    hit = (np.abs(y) < radius_m) & (x > 0.0)
    contact = x - np.sqrt(np.maximum(radius_m**2 - y * y, 0.0))
    return (hit & (contact < reach_m)).any(axis=1)


def select_direction(h: np.ndarray, free: np.ndarray, theta_goal: float, theta_r: float,
                     alpha: float, beta: float, gamma: float) -> tuple[float, int]:
    """argmin over free sectors of J (Eq. 29); (nan, -1) when no sector is free."""
    if not free.any():
        return math.nan, -1
    centres = sector_centres(len(h))
    j = (alpha * h + beta * np.abs(wrap_angle(centres - theta_goal))
         + gamma * np.abs(wrap_angle(centres - theta_r)))
    j = np.where(free, j, np.inf)
    k = int(np.argmin(j))
    return float(centres[k]), k


@dataclass(frozen=True)
class VfhResult:
    theta_star: float  # map-frame steering direction; nan when every sector is blocked
    histogram: np.ndarray  # (n,) H including repulsion
    blocked: np.ndarray  # (n,) binary histogram of H after hysteresis
    obstacle_blocked: np.ndarray  # (n,) the same for the scan part of H alone (no repulsion)
    masked: np.ndarray  # (n,) directions the body cannot travel (swept_mask)
    free: np.ndarray  # (n,) candidates: not blocked and not masked


class VfhStar:
    """Algorithm 1 with its state: the binary histograms' previous values.

    Two binary histograms share the thresholds: one of the full H (the candidates, step 3) and
    one of the scan density alone, which the safety filter asks whether the way is blocked *by
    obstacles*. Repulsion is a steering preference: with the paper's d_safe = 8.5 m it blocks the
    bearing of every neighbour within about 2.8 m, e.g. the robot ahead in a 2 x 2 rectangle, and
    must not by itself switch a robot out of formation keeping.
    """

    def __init__(self, cfg: VfhConfig, body_radius_m: float, margin_m: float = 0.1):
        self.cfg = cfg
        self.radius_m = body_radius_m + margin_m
        self.blocked = np.zeros(cfg.num_sectors, dtype=bool)
        self.obstacle_blocked = np.zeros(cfg.num_sectors, dtype=bool)

    def reset(self) -> None:
        self.blocked[:] = False
        self.obstacle_blocked[:] = False

    def _hysteresis(self, h: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """Blocked above high, free below low, otherwise the previous state."""
        c = self.cfg
        return (h > c.threshold_high) | (prev & (h >= c.threshold_low))

    def update_binary(self, h: np.ndarray) -> np.ndarray:
        """Advance the full binary histogram by one step; returns a copy."""
        self.blocked = self._hysteresis(h, self.blocked)
        return self.blocked.copy()

    def step(self, pose: np.ndarray, rel_points: np.ndarray, rel_neighbours: np.ndarray,
             theta_goal: float, rel_mask_points: np.ndarray | None = None) -> VfhResult:
        """One evaluation from points and neighbours given relative to the robot (map axes).

        ``rel_mask_points`` (default: ``rel_points``) feed the swept mask; being an OR it
        tolerates duplicates, unlike the histogram's sum.
        """
        c = self.cfg
        n = c.num_sectors
        h_scan = polar_histogram(rel_points, n, c.distance_limit_m)
        h = add_repulsion(h_scan, rel_neighbours, c.d_safe_m, c.repulsive_gain)
        blocked = self.update_binary(h)
        self.obstacle_blocked = self._hysteresis(h_scan, self.obstacle_blocked)
        mp = rel_points if rel_mask_points is None else rel_mask_points
        masked = swept_mask(mp, n, self.radius_m, c.avoid_distance_m)
        free = ~blocked & ~masked
        theta, _ = select_direction(h, free, theta_goal, float(pose[2]), c.alpha, c.beta, c.gamma)
        return VfhResult(theta, h, blocked, self.obstacle_blocked.copy(), masked, free)


# --------------------------------------------------------------------------- safety filter
@dataclass(frozen=True)
class FilterOutput:
    v: float
    w: float
    mode: str  # "formation" | "avoid" | "safe_stop"
    steer_rad: float  # map-frame direction the layer steers to (formation: the command's own)
    min_clearance_m: float  # body surface to the nearest obstacle point, any direction
    forward_clearance_m: float  # body's free travel along its heading (inf: none within ~2 m)


def corridor_clearance(rel_xy: np.ndarray, direction_rad: float, half_width_m: float,
                       body_radius_m: float) -> float:
    """Free travel along ``direction`` before the body front reaches a point of the corridor.

    Points with forward coordinate x > 0 and |y| < half width count; the distance is
    x - sqrt(r^2 - y^2) (the disk's exact contact distance) for |y| < r and x beyond that.
    """
    if len(rel_xy) == 0:
        return math.inf
    c, s = math.cos(direction_rad), math.sin(direction_rad)
    x = c * rel_xy[:, 0] + s * rel_xy[:, 1]
    y = c * rel_xy[:, 1] - s * rel_xy[:, 0]
    sel = (x > 0.0) & (np.abs(y) < half_width_m)
    if not sel.any():
        return math.inf
    ys = y[sel]
    return float(np.min(x[sel] - np.sqrt(np.maximum(body_radius_m**2 - ys * ys, 0.0))))


class SafetyFilter:
    """The improved-VFH* safety layer between the formation law and the wheels.

    Modes: ``formation`` passes the command through untouched (only the inter-robot slow-down
    may reduce v); ``avoid`` steers to theta* with w = k wrap(theta* - theta) (saturated) and
    v = min(|P_dot|, v_max) * max(0, cos(theta* - theta)) * clip((s - stop) / (avoid - stop), 0, 1),
    where |P_dot| = hypot(v_cmd, d w_cmd) is the speed the law asks of its tracking point and s the
    body's free travel along its heading; ``safe_stop``: the free travel along the direction of
    motion is under ``stop_distance_m`` (or a neighbour is that close ahead), so v = 0; the robot
    may still rotate in place toward theta*.

    The formation command's direction of travel is the direction in which it moves the tracking
    point, theta_f = theta + atan2(d w, v) (the law's own geometry). The forward clearance is the
    free travel, along theta_f and along the heading, of the body inside a corridor of half width
    max(``corridor_half_width_m``, r + margin) about the centre line.

    * engage ``avoid`` (only while the command drives forward, v_cmd > 0) when the obstacle
      histogram (scan density, no repulsion) blocks theta_f's sector or the clearance drops under
      ``avoid_distance_m``;
    * release when that sector is free again, the clearance reaches ``clear_distance_m``
      (hysteresis) and theta_f is not in the swept mask of the static points (the scan
      minus detected neighbours' bodies) - i.e. the formation's own direction no longer leads
      into the obstacle within the VFH window - and the command drives forward again (one that
      only turns in place keeps the manoeuvre going), or at once when the command stands still.

    The corridor is measured from the centre line, as ``VfhConfig`` describes it, not widened by
    the body radius: with 0.35 + 0.25 m a wall running parallel 0.55 m away (where slot squeezing
    keeps agents) would hold every agent beside it in ``avoid``.
    """

    def __init__(self, vfh_cfg: VfhConfig, robot_cfg: RobotConfig,
                 controller_cfg: ControllerConfig):
        margin_m = vfh_cfg.body_margin_m
        heading_gain_per_s = vfh_cfg.heading_gain_per_s
        self.cfg = vfh_cfg
        self.r_m = robot_cfg.body_radius_m
        self.ctl = controller_cfg
        self.heading_gain_per_s = heading_gain_per_s
        self.half_width_m = max(vfh_cfg.corridor_half_width_m, robot_cfg.body_radius_m + margin_m)
        # points farther than this cannot change any clearance decision
        self._near_m = (max(vfh_cfg.clear_distance_m, vfh_cfg.avoid_distance_m) + 2 * self.r_m
                        + self.half_width_m)
        self.vfh = VfhStar(vfh_cfg, robot_cfg.body_radius_m, margin_m)
        self.avoiding = False
        self.last: VfhResult | None = None

    def reset(self) -> None:
        self.vfh.reset()
        self.avoiding = False

    def _static_mask(self, rel_all: np.ndarray, rel_nb: np.ndarray) -> np.ndarray:
        """Swept mask of the points that do not lie on a detected neighbour's body."""
        if len(rel_nb) and len(rel_all):
            d2 = ((rel_all[:, None, :] - rel_nb[None, :, :]) ** 2).sum(axis=-1)
            rel_all = rel_all[~(d2 < (self.r_m + self.cfg.unexplained_m) ** 2).any(axis=1)]
        return swept_mask(rel_all, self.cfg.num_sectors, self.vfh.radius_m,
                          self.cfg.avoid_distance_m)

    def step(self, pose_est, points_map, neighbours, unknown_points, v_cmd: float, w_cmd: float,
             target_xy) -> FilterOutput:
        """One tick. ``points_map``: every valid scan endpoint (map frame), the histogram's input;
        ``neighbours``: robot centres (repulsion, slow-down); ``unknown_points``: unmapped
        obstacle points. These are normally among the endpoints already, so they feed only the
        OR/min checks (mask, clearances) and are never counted twice in the histogram. Empty
        arrays or None are fine. ``target_xy`` is the own slot target (theta_goal)."""
        c, r = self.cfg, self.r_m
        pose = np.asarray(pose_est, dtype=float)
        xy, th = pose[:2], float(pose[2])
        v_cmd, w_cmd = float(v_cmd), float(w_cmd)
        rel = _rel(points_map, xy)
        rel_nb = _rel(neighbours, xy)
        rel_all = rel if unknown_points is None or len(unknown_points) == 0 else np.concatenate(
            [rel, _rel(unknown_points, xy)])
        tgt = np.asarray(target_xy, dtype=float) - xy
        theta_goal = math.atan2(tgt[1], tgt[0]) if math.hypot(tgt[0], tgt[1]) > 1e-6 else th
        res = self.vfh.step(pose, rel, rel_nb, theta_goal, rel_all)
        self.last = res
        n = c.num_sectors

        d_all = np.hypot(rel_all[:, 0], rel_all[:, 1])
        near = rel_all[d_all < self._near_m]
        hw = self.half_width_m
        d_tp = self.ctl.tracking_offset_m
        theta_form = wrap_angle(th + math.atan2(d_tp * w_cmd, v_cmd))
        p_speed = math.hypot(v_cmd, d_tp * w_cmd)  # speed the law asks of the tracking point
        c_clear = min(corridor_clearance(near, theta_form, hw, r),
                      corridor_clearance(near, th, hw, r))
        k_form = sector_of(theta_form, n)
        # "blocked" means the body, moving the way the formation asks, touches a static point
        # within avoid_distance_m (the swept mask), not merely a dense sector: a wall running
        # 0.55 m beside a squeezed robot is dense in every sector leaning toward it.
        form_blocked = bool(self._static_mask(rel_all, rel_nb)[k_form])
        if not self.avoiding:
            # only a command that drives forward can run into something
            self.avoiding = v_cmd > 1e-3 and (form_blocked or c_clear < c.avoid_distance_m)
        elif p_speed < 1e-3:
            self.avoiding = False  # the formation wants to stand still: nothing to avoid
        elif v_cmd > 1e-3 and not form_blocked and c_clear >= c.clear_distance_m:
            # a command that only turns in place has no direction of travel to hand back to
            self.avoiding = False

        theta_star = res.theta_star
        if not math.isfinite(theta_star):
            # nothing is free: face the least dense sector and let the stop rule hold v
            theta_star = float(sector_centres(n)[int(np.argmin(res.histogram))])
        s_head = corridor_clearance(near, th, r, r)
        if self.avoiding:
            err = wrap_angle(theta_star - th)
            # a gentler turn rate than the law's limit: avoidance is a correction, and hard
            # turns of one robot are what the VCE (mean angular velocity) pays for
            w_max = min(c.avoid_max_angular_speed_radps, self.ctl.max_angular_speed_radps)
            w = float(np.clip(self.heading_gain_per_s * err, -w_max, w_max))
            v = (min(p_speed, self.ctl.max_speed_mps) * max(0.0, math.cos(err))
                 * _ramp(s_head, c.stop_distance_m, c.avoid_distance_m))
            if not math.isfinite(res.theta_star):
                v = 0.0
            mode, steer = "avoid", theta_star
        else:
            v, w, mode, steer = v_cmd, w_cmd, "formation", theta_form

        # hard rules in every mode: never move into anything under the stop distance (reverse is
        # checked behind the robot), and slow down behind a close neighbour
        if v != 0.0:
            travel = th if v > 0 else wrap_angle(th + math.pi)
            s_travel = s_head if v > 0 else corridor_clearance(near, travel, r, r)
            v *= _ramp(_neighbour_gap(rel_nb, travel, hw, r), c.stop_distance_m,
                       c.avoid_distance_m)
            if s_travel < c.stop_distance_m:
                v = 0.0
            if v == 0.0:
                mode = "safe_stop"
        elif self.avoiding and s_head < c.stop_distance_m:
            mode = "safe_stop"
        if mode == "safe_stop" and (self.avoiding or not math.isfinite(res.theta_star)):
            steer = theta_star
        min_clear = float(d_all.min()) - r if len(d_all) else math.inf
        return FilterOutput(float(v), float(w), mode, float(steer), min_clear, s_head)


def _rel(points, xy: np.ndarray) -> np.ndarray:
    if points is None or len(points) == 0:
        return np.zeros((0, 2))
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    return p - xy


def _ramp(x: float, lo: float, hi: float) -> float:
    """0 at or below lo, 1 at or above hi, linear in between."""
    if x >= hi:
        return 1.0
    if x <= lo:
        return 0.0
    return (x - lo) / (hi - lo)


def _neighbour_gap(rel_nb: np.ndarray, direction_rad: float, half_width_m: float,
                   r: float) -> float:
    """Surface-to-surface distance to the nearest neighbour ahead inside the wide corridor."""
    if len(rel_nb) == 0:
        return math.inf
    c, s = math.cos(direction_rad), math.sin(direction_rad)
    x = c * rel_nb[:, 0] + s * rel_nb[:, 1]
    y = c * rel_nb[:, 1] - s * rel_nb[:, 0]
    sel = (x > 0.0) & (np.abs(y) < half_width_m + r)
    if not sel.any():
        return math.inf
    return float(np.min(np.hypot(x[sel], y[sel])) - 2.0 * r)
