"""Obstacles in the world and in no map (docs/design.md section 4): disks that walk their
waypoints, seen by every LiDAR, in no agent's map.

A moving obstacle walks its waypoints at its speed from its start time: ``bounce`` goes back
and forth along the polyline, ``loop`` returns from the last waypoint to the first. Before its
start time it waits at its first waypoint; one waypoint is a static obstacle (a map that does
not match the world). It behaves like a person who does not steer round robots but does not
walk into one either: a step that would bring it within ``keep_clear_m`` of a robot's body,
closer than it is, is not taken (it waits that tick), so the world's collisions count only
moves of robots into obstacles.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import ObstacleConfig


class Obstacles:
    def __init__(self, obstacles: list[ObstacleConfig]):
        self.cfg = list(obstacles)
        self.radii = np.array([o.radius_m for o in self.cfg], dtype=float)
        self._paths = []
        for o in self.cfg:
            pts = np.asarray(o.waypoints, dtype=float).reshape(-1, 2)
            if o.path == "loop" and len(pts) > 1:
                pts = np.vstack([pts, pts[:1]])
            seg = np.hypot(*np.diff(pts, axis=0).T) if len(pts) > 1 else np.zeros(0)
            self._paths.append((pts, np.concatenate([[0.0], np.cumsum(seg)])))
        self.walked_m = np.zeros(len(self.cfg))  # distance each has walked along its path
        self.centres = self._at(self.walked_m)

    def __len__(self) -> int:
        return len(self.cfg)

    def _at(self, walked_m: np.ndarray) -> np.ndarray:
        out = np.empty((len(self.cfg), 2))
        for j, (o, (pts, s)) in enumerate(zip(self.cfg, self._paths, strict=True)):
            length = s[-1]
            if length <= 0:
                out[j] = pts[0]
                continue
            d = walked_m[j] % (2 * length) if o.path == "bounce" else walked_m[j] % length
            if d > length:  # the way back
                d = 2 * length - d
            out[j] = [np.interp(d, s, pts[:, 0]), np.interp(d, s, pts[:, 1])]
        return out

    def advance(self, t_s: float, dt_s: float, robots_xy: np.ndarray, robot_radius_m: float
                ) -> None:
        """One tick of walking (the tick that starts at ``t_s``); an obstacle whose next step
        would overlap a robot at ``robots_xy`` waits."""
        if not len(self.cfg):
            return
        step = np.array([o.speed_mps * dt_s if t_s >= o.start_s else 0.0 for o in self.cfg])
        nxt = self._at(self.walked_m + step)
        reach = self.radii + robot_radius_m + np.array([o.keep_clear_m for o in self.cfg])
        for j in np.flatnonzero(step > 0):
            d = np.hypot(*(np.asarray(robots_xy, dtype=float) - nxt[j]).T)
            d_now = np.hypot(*(np.asarray(robots_xy, dtype=float) - self.centres[j]).T)
            if np.any((d < reach[j]) & (d < d_now)):
                continue  # someone is in the way: wait
            self.walked_m[j] += step[j]
            self.centres[j] = nxt[j]
