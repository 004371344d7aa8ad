"""Pure-pursuit path follower of the virtual leader (docs/design.md section 5).

Owns ``PurePursuit`` with MATLAB ``controllerPurePursuit`` semantics: the robot is projected
onto the path, searching forward only from the last projection and at most a look-ahead
distance ahead of it, so the tracked progress never jumps back (nor ahead to a later part of a
path that loops back near the robot); the look-ahead point lies a look-ahead distance further
along the path (the last waypoint when the path ends sooner); v is the desired speed and
omega = 2 v sin(alpha) / L, saturated at the maximum angular speed, alpha being the bearing of the
look-ahead point relative to the heading. Pure: state is the progress along the path, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.geometry import wrap_angle_scalar


class PurePursuit:
    """Follow ``waypoints`` ((K, 2) metres, K >= 1).

    ``goal_radius_m`` (optional, not in MATLAB's controller): once the robot is within it of the
    final waypoint and near the end of the path, ``step`` returns zero velocities.
    ``initial_progress`` (0..1) starts the tracking further along, e.g. for a standby leader that
    takes over from the progress in the last published VL state.
    """

    def __init__(self, waypoints, lookahead_m: float, desired_speed_mps: float,
                 max_angular_speed_radps: float, goal_radius_m: float | None = None,
                 initial_progress: float = 0.0):
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) == 0 or not np.all(np.isfinite(wp)):
            raise ValueError("waypoints must be a finite (K, 2) array with K >= 1")
        for name, v in (("lookahead_m", lookahead_m), ("desired_speed_mps", desired_speed_mps),
                        ("max_angular_speed_radps", max_angular_speed_radps)):
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        keep = np.ones(len(wp), dtype=bool)
        keep[1:] = np.hypot(*(wp[1:] - wp[:-1]).T) > 1e-12  # zero-length segments have no heading
        self.waypoints = wp[keep]
        self.lookahead_m = float(lookahead_m)
        self.desired_speed_mps = float(desired_speed_mps)
        self.max_angular_speed_radps = float(max_angular_speed_radps)
        self.goal_radius_m = goal_radius_m
        seg = self.waypoints[1:] - self.waypoints[:-1]
        self._seg = seg
        self._seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._s0 = np.concatenate([[0.0], np.cumsum(self._seg_len)])  # arc length at vertices
        self.length_m = float(self._s0[-1])
        self._s = float(np.clip(initial_progress, 0.0, 1.0)) * self.length_m

    # ------------------------------------------------------------------ geometry
    def point_at(self, s_m: float) -> np.ndarray:
        """The path point at arc length ``s_m`` (clamped to the path)."""
        if len(self._seg_len) == 0:
            return self.waypoints[0].copy()
        s = min(max(s_m, 0.0), self.length_m)
        i = min(int(np.searchsorted(self._s0, s, side="right")) - 1, len(self._seg_len) - 1)
        t = (s - self._s0[i]) / self._seg_len[i]
        return self.waypoints[i] + t * self._seg[i]

    def _project(self, xy: np.ndarray) -> float:
        """Advance the tracked arc length to the robot's closest point within the window
        [s, s + L] of the path (never backwards) and return it."""
        if len(self._seg_len) == 0:
            return self._s
        s_lo, s_hi = self._s, min(self._s + self.lookahead_m, self.length_m)
        i0 = min(int(np.searchsorted(self._s0, s_lo, side="right")) - 1, len(self._seg_len) - 1)
        i1 = min(int(np.searchsorted(self._s0, s_hi, side="left")), len(self._seg_len))
        idx = np.arange(i0, max(i1, i0 + 1))
        a = self.waypoints[idx]
        d = self._seg[idx]
        t = np.einsum("ij,ij->i", xy - a, d) / (self._seg_len[idx] ** 2)
        # Clamp every candidate into the window so the projection stays monotone and local.
        s = np.clip(self._s0[idx] + np.clip(t, 0.0, 1.0) * self._seg_len[idx], s_lo, s_hi)
        pts = np.array([self.point_at(v) for v in s])
        best = int(np.argmin(np.hypot(*(pts - xy).T)))
        self._s = float(s[best])
        return self._s

    # ------------------------------------------------------------------ control
    def step(self, pose) -> tuple[float, float, np.ndarray]:
        """(v, omega, look-ahead point) for ``pose`` = (x, y, theta)."""
        x, y, th = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
        xy = np.array([x, y])
        s = self._project(xy)
        target = self.point_at(s + self.lookahead_m)
        if self.goal_radius_m is not None and self.reached(pose, self.goal_radius_m):
            return 0.0, 0.0, target
        dx, dy = target[0] - x, target[1] - y
        alpha = wrap_angle_scalar(math.atan2(dy, dx) - th) if (dx or dy) else 0.0
        v = self.desired_speed_mps
        w = 2.0 * v * math.sin(alpha) / self.lookahead_m
        w = min(max(w, -self.max_angular_speed_radps), self.max_angular_speed_radps)
        return v, w, target

    def progress(self, pose) -> float:
        """Share of the path's arc length covered, 0..1 (monotone; advances the tracking)."""
        s = self._project(np.asarray(pose, dtype=float).reshape(-1)[:2])
        return 1.0 if self.length_m == 0.0 else s / self.length_m

    def distance_to_goal(self, pose) -> float:
        """Straight-line distance (m) from the robot to the final waypoint."""
        p = np.asarray(pose, dtype=float).reshape(-1)[:2]
        return float(np.hypot(*(self.waypoints[-1] - p)))

    def reached(self, pose, radius_m: float) -> bool:
        """Within ``radius_m`` of the final waypoint, with the tracked progress near the path's
        end (so a path that passes close to its own end earlier does not count)."""
        near_end = self._s >= self.length_m - (radius_m + self.lookahead_m)
        return near_end and self.distance_to_goal(pose) <= radius_m
