"""Improved VFH* with inter-agent repulsion (paper Algorithm 1, Eq. 29, Table 2) and the safety
filter that wraps the formation command with it (docs/design.md section 6).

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
from dfcoa_net.control import kernels
from dfcoa_net.geometry import wrap_angle

_TWO_PI = 2.0 * math.pi


def sector_centres(n: int) -> np.ndarray:
    """Map-frame bearing of each sector's centre, wrapped to (-pi, pi]."""
    return wrap_angle(np.arange(n) * (_TWO_PI / n))


def sector_of(bearing, n: int):
    """Algorithm 1's round(theta / dtheta), as a sector index in 0..n-1."""
    if isinstance(bearing, float):  # one bearing: round() also takes halves to even, as rint
        return round(bearing / (_TWO_PI / n)) % n
    k = np.rint(np.asarray(bearing, dtype=float) / (_TWO_PI / n)).astype(np.int64) % n
    return int(k) if k.ndim == 0 else k


def polar_histogram(rel_xy: np.ndarray, n: int, distance_limit_m: float) -> np.ndarray:
    """Sum of 1/d^2 per sector over points (relative to the robot) with d <= distance_limit_m."""
    return kernels.polar_histogram(_points(rel_xy), int(n), float(distance_limit_m))


def add_repulsion(h: np.ndarray, rel_nb: np.ndarray, d_safe_m: float, gain: float) -> np.ndarray:
    """A copy of ``h`` plus gain (d_safe - d) at each neighbour closer than d_safe (step 2)."""
    return kernels.add_repulsion(np.ascontiguousarray(h, dtype=float), _points(rel_nb),
                                 float(d_safe_m), float(gain))


def swept_mask(rel_xy: np.ndarray, n: int, radius_m: float, reach_m: float) -> np.ndarray:
    """Sectors along whose centre direction the body (radius ``radius_m``) hits a point within
    ``reach_m`` of travel.

    This replaces VFH+'s enlargement (every sector within asin(r/d) of a point's bearing): next
    to a parallel wall at 0.55 m that rule masks every direction leaning toward the wall at all,
    so a robot squeezed past an obstacle could never hand back to formation keeping. The swept
    test masks only the directions that really lead into something soon (measured: a direction
    12.8 deg toward that wall is the first one masked with r = 0.35 m, reach 0.9 m). Only points
    ahead along a direction can be run into; one already inside the radius must not mask the
    directions leading away from it, or a robot grazing a corner could never leave.
    """
    return _SectorTable(int(n)).swept_mask(_points(rel_xy), radius_m, reach_m)


def select_direction(h: np.ndarray, free: np.ndarray, theta_goal: float, theta_r: float,
                     alpha: float, beta: float, gamma: float) -> tuple[float, int]:
    """argmin over free sectors of J (Eq. 29); (nan, -1) when no sector is free."""
    return _SectorTable(len(h)).select(h, free, theta_goal, theta_r, alpha, beta, gamma)


class _SectorTable:
    """The sector centres of an n-sector histogram and their cos/sin, computed once."""

    def __init__(self, n: int):
        self.centres = sector_centres(n)
        self.cos = np.cos(self.centres)
        self.sin = np.sin(self.centres)

    def swept_mask(self, rel: np.ndarray, radius_m: float, reach_m: float) -> np.ndarray:
        return kernels.swept_mask(rel, self.cos, self.sin, float(radius_m), float(radius_m) ** 2,
                                  float(reach_m), float(reach_m) + float(radius_m))

    def select(self, h, free, theta_goal: float, theta_r: float, alpha: float, beta: float,
               gamma: float) -> tuple[float, int]:
        k = kernels.select_direction(np.ascontiguousarray(h, dtype=float),
                                     np.ascontiguousarray(free, dtype=bool), self.centres,
                                     float(theta_goal), float(theta_r), float(alpha),
                                     float(beta), float(gamma))
        return (float(self.centres[k]), k) if k >= 0 else (math.nan, -1)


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
        self.sectors = _SectorTable(cfg.num_sectors)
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
        rel_points, rel_neighbours = _points(rel_points), _points(rel_neighbours)
        h_scan = kernels.polar_histogram(rel_points, c.num_sectors, c.distance_limit_m)
        h = kernels.add_repulsion(h_scan, rel_neighbours, c.d_safe_m, c.repulsive_gain)
        blocked = self.update_binary(h)
        self.obstacle_blocked = self._hysteresis(h_scan, self.obstacle_blocked)
        mp = rel_points if rel_mask_points is None else _points(rel_mask_points)
        masked = self.sectors.swept_mask(mp, self.radius_m, c.avoid_distance_m)
        free = ~blocked & ~masked
        theta, _ = self.sectors.select(h, free, theta_goal, float(pose[2]), c.alpha, c.beta,
                                       c.gamma)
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
    return kernels.corridor_clearance(_points(rel_xy), math.cos(direction_rad),
                                      math.sin(direction_rad), float(half_width_m),
                                      float(body_radius_m) ** 2)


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

    ``formation_gap_m`` (the formation's smallest body-to-body gap on its slots): under
    ``avoid_distance_m`` the formation is tight, and its neighbours are kept apart by their own
    thresholds from that gap instead of engaging ``avoid`` (docs/design.md section 6, "Tight
    formations").

    The corridor is measured from the centre line, as ``VfhConfig`` describes it, not widened by
    the body radius: with 0.35 + 0.25 m a wall running parallel 0.55 m away (where slot squeezing
    keeps agents) would hold every agent beside it in ``avoid``.
    """

    def __init__(self, vfh_cfg: VfhConfig, robot_cfg: RobotConfig,
                 controller_cfg: ControllerConfig, formation_gap_m: float = math.inf):
        margin_m = vfh_cfg.body_margin_m
        heading_gain_per_s = vfh_cfg.heading_gain_per_s
        self.cfg = vfh_cfg
        self.r_m = robot_cfg.body_radius_m
        self.accel_mps2 = robot_cfg.max_accel_mps2  # None: the ideal robot stops at once
        self.ctl = controller_cfg
        self.heading_gain_per_s = heading_gain_per_s
        self.half_width_m = max(vfh_cfg.corridor_half_width_m, robot_cfg.body_radius_m + margin_m)
        # points farther than this cannot change any clearance decision
        self._near_m = (max(vfh_cfg.clear_distance_m, vfh_cfg.avoid_distance_m) + 2 * self.r_m
                        + self.half_width_m)
        self.vfh = VfhStar(vfh_cfg, robot_cfg.body_radius_m, margin_m)
        # a formation tighter than the avoidance distance (body to body, at the slots): its
        # neighbours are kept apart by their own rule, with thresholds from that gap, and the
        # clearances see only the static scan; otherwise every robot behind a neighbour would
        # avoid it for good (measured at 0.8 m spacing: two of four robots in avoid all run).
        # Never under 0.1 m (1.7 ticks at 0.6 m/s): a formation whose slots overlap the bodies
        # (a map sweep's shrunk one) must still keep its robots apart
        self.tight = formation_gap_m < vfh_cfg.avoid_distance_m
        self.nb_stop_m = min(vfh_cfg.stop_distance_m, max(0.5 * formation_gap_m, 0.1))
        self.nb_slow_m = min(vfh_cfg.avoid_distance_m, max(formation_gap_m, self.nb_stop_m + 0.1))
        self.avoiding = False
        self.last: VfhResult | None = None

    def reset(self) -> None:
        self.vfh.reset()
        self.avoiding = False

    def _static_blocked(self, rel_all: np.ndarray, rel_nb: np.ndarray, direction_rad: float
                        ) -> bool:
        """Is ``direction_rad``'s sector in the swept mask of the points that do not lie on a
        detected neighbour's body?"""
        c, sc = self.cfg, self.vfh.sectors
        k = sector_of(direction_rad, c.num_sectors)
        radius_m = self.vfh.radius_m
        return kernels.static_sweep_hits(
            rel_all, rel_nb, (self.r_m + c.unexplained_m) ** 2, sc.cos[k], sc.sin[k], radius_m,
            radius_m**2, c.avoid_distance_m, c.avoid_distance_m + radius_m)

    def step(self, pose_est, points_map, neighbours, unknown_points, v_cmd: float, w_cmd: float,
             target_xy, follow: bool = False) -> FilterOutput:
        """One tick. ``points_map``: every valid scan endpoint (map frame), the histogram's input;
        ``neighbours``: robot centres (repulsion, slow-down); ``unknown_points``: unmapped
        obstacle points. These are normally among the endpoints already, so they feed only the
        OR/min checks (mask, clearances) and are never counted twice in the histogram. Empty
        arrays or None are fine. ``target_xy`` is the own slot target (theta_goal).

        ``follow``: the command follows a path planned round the mapped obstacles (the planning
        recovery, ``control/detour.py``), so the layer does not steer it and holds only the hard
        rules (stop distance, neighbour gap, braking distance). Measured: VFH* steering such a
        detour in a 20 % field turned the agent away from its path's gap, which the dense
        histogram blocked, for 40 s."""
        c, r = self.cfg, self.r_m
        x, y, th = (float(v) for v in pose_est)
        v_cmd, w_cmd = float(v_cmd), float(w_cmd)
        rel = kernels.relative(_points(points_map), x, y)
        rel_nb = kernels.relative(_points(neighbours), x, y)
        rel_all = rel if unknown_points is None or len(unknown_points) == 0 else np.concatenate(
            [rel, kernels.relative(_points(unknown_points), x, y)])
        tgt_x, tgt_y = float(target_xy[0]) - x, float(target_xy[1]) - y
        theta_goal = math.atan2(tgt_y, tgt_x) if math.hypot(tgt_x, tgt_y) > 1e-6 else th
        res = self.vfh.step(pose_est, rel, rel_nb, theta_goal, rel_all)
        self.last = res

        near, d_min = kernels.near_points(rel_all, self._near_m)
        if self.tight and len(rel_nb):
            near = kernels.off_bodies(near, rel_nb, (r + c.unexplained_m) ** 2)
        hw, r2 = self.half_width_m, r**2
        d_tp = self.ctl.tracking_offset_m
        theta_form = wrap_angle(th + math.atan2(d_tp * w_cmd, v_cmd))
        p_speed = math.hypot(v_cmd, d_tp * w_cmd)  # speed the law asks of the tracking point
        c_th, s_th = math.cos(th), math.sin(th)
        c_clear = min(kernels.corridor_clearance(near, math.cos(theta_form),
                                                 math.sin(theta_form), hw, r2),
                      kernels.corridor_clearance(near, c_th, s_th, hw, r2))
        # "blocked" means the body, moving the way the formation asks, touches a static point
        # within avoid_distance_m (the swept mask), not merely a dense sector: a wall running
        # 0.55 m beside a squeezed robot is dense in every sector leaning toward it.
        form_blocked = self._static_blocked(rel_all, rel_nb, theta_form)
        if follow:
            self.avoiding = False
        elif not self.avoiding:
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
            theta_star = float(self.vfh.sectors.centres[int(np.argmin(res.histogram))])
        s_head = kernels.corridor_clearance(near, c_th, s_th, r, r2)
        if self.avoiding:
            err = wrap_angle(theta_star - th)
            # a gentler turn rate than the law's limit: avoidance is a correction, and hard
            # turns of one robot are what the VCE (mean angular velocity) pays for
            w_max = min(c.avoid_max_angular_speed_radps, self.ctl.max_angular_speed_radps)
            w = min(max(self.heading_gain_per_s * err, -w_max), w_max)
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
            if v > 0:
                c_tr, s_tr, s_travel = c_th, s_th, s_head
            else:
                travel = wrap_angle(th + math.pi)
                c_tr, s_tr = math.cos(travel), math.sin(travel)
                s_travel = kernels.corridor_clearance(near, c_tr, s_tr, r, r2)
            gap = kernels.neighbour_gap(rel_nb, c_tr, s_tr, hw + r, 2.0 * r)
            v *= _ramp(gap, *((self.nb_stop_m, self.nb_slow_m) if self.tight else
                              (c.stop_distance_m, c.avoid_distance_m)))
            if self.accel_mps2 is not None:
                # a robot that brakes at a finite rate must be able to stop short of the stop
                # distance: |v| <= sqrt(2 a (clearance - stop)); measured, without it a "safe
                # stop" rolled on into a walker under a 1 m/s^2 limit
                nb_stop = self.nb_stop_m if self.tight else c.stop_distance_m
                room = max(min(s_travel - c.stop_distance_m, gap - nb_stop), 0.0)
                v = math.copysign(min(abs(v), math.sqrt(2.0 * self.accel_mps2 * room)), v)
            if s_travel < c.stop_distance_m or (self.tight and gap < self.nb_stop_m):
                v = 0.0
            if v == 0.0:
                mode = "safe_stop"
        elif self.avoiding and s_head < c.stop_distance_m:
            mode = "safe_stop"
        if mode == "safe_stop" and (self.avoiding or not math.isfinite(res.theta_star)):
            steer = theta_star
        min_clear = d_min - r if len(rel_all) else math.inf
        return FilterOutput(float(v), float(w), mode, float(steer), min_clear, s_head)


def _points(points) -> np.ndarray:
    """Points as the kernels take them: a C-contiguous float (N, 2) array (None: empty)."""
    if points is None:
        return np.zeros((0, 2))
    return np.ascontiguousarray(points, dtype=float).reshape(-1, 2)


def _ramp(x: float, lo: float, hi: float) -> float:
    """0 at or below lo, 1 at or above hi, linear in between."""
    if x >= hi:
        return 1.0
    if x <= lo:
        return 0.0
    return (x - lo) / (hi - lo)
