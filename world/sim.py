"""The world simulation core: one clock, all UGV bodies, collisions, sensors (docs/design.md
sections 3-4).

Owns ``WorldSim``, the only holder of ground truth. Per tick k the shell calls ``sense()`` (the
LiDAR scan and odometry every live agent receives for tick k) and then ``step(cmds)``, which
adds the scheduled disturbances to the commands, drives every live robot through the wheels
(paper Eq. 1-2, ``world.kinematics``), refuses moves that would collide, updates the wheel
odometry and returns the ``TruthFrame`` of tick k. Pure: no I/O, no network, no clock of its own;
all randomness comes from the ``np.random.Generator`` handed in, consumed in a fixed order, so a
seed fixes the run.

Collision rule (docs/design.md section 4: contact is a collision, the move is refused, the event is
recorded). A live robot that moves is refused, stays where it was and reports twist 0, when its
new disk overlaps a blocked cell ("map"; cells outside the map count as blocked) or another
body ("robot"). Robots are resolved in index order against the others' *current* positions
(final for those already resolved, old for the rest), which keeps the resolved configuration
overlap-free and makes the outcome deterministic. A robot that already overlaps something (it
was placed so) is refused only moves that deepen the overlap, so it can back out or turn.
Dead robots do not move and remain obstacles.

Timing: ``TruthFrame.tick`` is the tick that was integrated (k); its ``stamp_s`` is the time the
poses hold at, (k + 1) * dt. ``SensorFrame``s of tick k carry stamp k * dt.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import (
    DisturbanceConfig,
    LidarConfig,
    ObstacleConfig,
    OdometryConfig,
    RobotConfig,
)
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.state import COLLISION_KINDS, SensorFrame, TruthFrame

from .kinematics import drive
from .lidar import LidarModel
from .obstacles import Obstacles
from .odometry import WheelOdometry


class WorldSim:
    def __init__(
        self,
        grid: OccupancyGrid,
        robot: RobotConfig,
        lidar: LidarConfig,
        odom: OdometryConfig,
        disturbances: list[DisturbanceConfig],
        initial_poses: np.ndarray,
        dt_s: float,
        rng: np.random.Generator,
        obstacles: list[ObstacleConfig] = (),
    ) -> None:
        poses = np.array(initial_poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
            raise ValueError(f"initial_poses must be (N, 3), got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("initial_poses must be finite")
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError("dt_s must be > 0")
        n = len(poses)
        for d in disturbances:
            if d.agent > n:
                raise ValueError(f"disturbance for agent {d.agent}, but only {n} robots")
        self.grid = grid
        self.robot = robot
        self.disturbances = list(disturbances)
        self.dt_s = float(dt_s)
        self.rng = rng
        self.tick = 0
        self.poses = poses
        self.twists = np.zeros((n, 2))
        self._motor = np.zeros((n, 2))  # the commands the motors followed last tick
        self.alive = np.ones(n, dtype=bool)
        self.collision_count = 0
        self.collision_counts = {kind: 0 for kind in COLLISION_KINDS}
        self.lidar = LidarModel(grid, lidar, robot.body_radius_m)
        self.obstacles = Obstacles(list(obstacles))  # in the world, in no map
        self.odometry = WheelOdometry(robot, odom, poses)
        # Exact disk-vs-cell test over a window of cells around each centre: every blocked
        # square closer than the body radius lies within ceil(r / res) cells.
        self._win = int(math.ceil(robot.body_radius_m / grid.resolution_m)) + 1
        self._blocked_padded = np.pad(grid.blocked, self._win, constant_values=True)
        offs = np.arange(-self._win, self._win + 1)
        self._win_cols, self._win_rows = (a.ravel() for a in np.meshgrid(offs, offs))
        self._frames: tuple[int, list[SensorFrame]] | None = None

    # ------------------------------------------------------------------------ state
    @property
    def n_robots(self) -> int:
        return len(self.poses)

    @property
    def time_s(self) -> float:
        # tick * dt, not a running sum, so long runs do not accumulate rounding.
        return self.tick * self.dt_s

    def set_alive(self, i: int, flag: bool) -> None:
        """Mark robot index ``i`` (0-based; agent id i + 1) alive or dead."""
        self.alive[i] = bool(flag)
        if not flag:
            self.twists[i] = 0.0
        self._frames = None

    def disturbance_at(self, t_s: float) -> np.ndarray:
        """(N, 2) exogenous [v, omega] active at time ``t_s`` (windows are [t_start, t_end))."""
        out = np.zeros((self.n_robots, 2))
        for d in self.disturbances:
            if not d.t_start_s <= t_s < d.t_end_s:
                continue
            gain = 1.0
            if d.kind in ("sine", "decaying_sine"):
                gain = math.sin(2.0 * math.pi * (t_s - d.t_start_s) / d.period_s)
            if d.kind == "decaying_sine":
                # a knock that rings down: strongest at the start of the window
                gain *= math.exp(-(t_s - d.t_start_s) / d.decay_s)
            out[d.agent - 1] += gain * np.array([d.v_mps, d.w_radps])
        return out

    def map_clearance_m(self, xy: np.ndarray) -> np.ndarray:
        """(N,) exact distance from each point to the nearest blocked cell square, capped at
        the search window (more than one body radius); 0 inside a blocked cell."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        res = self.grid.resolution_m
        cell = self.grid.world_to_cell(xy)  # (N, 2) col, row
        cols = cell[:, :1] + self._win_cols  # (N, W)
        rows = cell[:, 1:] + self._win_rows
        w = self._win
        inside = (cols >= -w) & (cols < self.grid.cols + w) & (rows >= -w) & (
            rows < self.grid.rows + w
        )
        blocked = np.ones(cols.shape, dtype=bool)  # beyond the padding: outside, so blocked
        blocked[inside] = self._blocked_padded[rows[inside] + w, cols[inside] + w]
        ox, oy = self.grid.origin_xy
        x0, y0 = ox + cols * res, oy + rows * res
        dx = np.maximum(np.maximum(x0 - xy[:, :1], xy[:, :1] - (x0 + res)), 0.0)
        dy = np.maximum(np.maximum(y0 - xy[:, 1:], xy[:, 1:] - (y0 + res)), 0.0)
        dist = np.where(blocked, np.hypot(dx, dy), np.inf)
        # Anything outside the window is at least w cells away.
        return np.minimum(dist.min(axis=1), w * res)

    # ------------------------------------------------------------------------ tick
    def sense(self) -> list[SensorFrame]:
        """Sensor frames of the current tick, one per live robot in index order.

        Repeated calls within a tick return the same frames (the scan is drawn once).
        """
        if self._frames is not None and self._frames[0] == self.tick:
            return self._frames[1]
        disks = (self.obstacles.centres, self.obstacles.radii) if len(self.obstacles) else None
        ranges = self.lidar.scan(self.poses, self.alive, self.rng, disks)
        ranges.setflags(write=False)  # frames share rows of this array
        stamp = self.time_s
        frames = [
            SensorFrame(
                agent_id=int(i) + 1,
                tick=self.tick,
                stamp_s=stamp,
                angle_min_rad=self.lidar.angle_min_rad,
                angle_increment_rad=self.lidar.angle_increment_rad,
                ranges_m=ranges[i],
                odom_pose=self.odometry.poses[i].copy(),
                wheel_speeds_radps=self.odometry.wheel_speeds_radps[i].copy(),
            )
            for i in np.flatnonzero(self.alive)
        ]
        self._frames = (self.tick, frames)
        return frames

    def step(self, cmds: np.ndarray) -> TruthFrame:
        """Integrate the current tick with commanded twists ``cmds`` (N, 2) [v, omega]."""
        cmds = np.asarray(cmds, dtype=float).reshape(self.n_robots, 2)
        if not np.all(np.isfinite(cmds)):
            raise ValueError("commands must be finite")
        integrated_tick = self.tick
        cmds = self._accel_limited(cmds)
        wanted = cmds + self.disturbance_at(self.time_s)
        wanted[~self.alive] = 0.0
        new_poses, applied, wheels = drive(self.poses, wanted, self.robot, self.dt_s)
        moving = self.alive & np.any(applied != 0.0, axis=1)
        refused = self._resolve_collisions(new_poses, moving)
        accepted = moving & ~np.isin(np.arange(self.n_robots), [i for i, _ in refused])
        self.poses = np.where(accepted[:, None], new_poses, self.poses)
        self.twists = np.where(accepted[:, None], applied, 0.0)
        # a robot that was refused (or is dead) stood still: it accelerates from rest
        self._motor = np.where(accepted[:, None], cmds, 0.0)
        # A refused robot's wheels did not turn: its encoders see what the truth saw.
        self.odometry.update(np.where(accepted[:, None], wheels, 0.0), self.dt_s, self.rng,
                             moving=self.alive)
        # the obstacles take their step after the robots, and wait for any robot in the way
        self.obstacles.advance(self.time_s, self.dt_s, self.poses[:, :2], self.robot.body_radius_m)
        for _, kind in refused:
            self.collision_counts[kind] += 1
        self.collision_count += len(refused)
        self.tick += 1
        return TruthFrame(
            tick=integrated_tick,
            stamp_s=self.time_s,
            poses=self.poses.copy(),
            twists=self.twists.copy(),
            alive=self.alive.copy(),
            collisions=refused,
        )

    def _accel_limited(self, cmds: np.ndarray) -> np.ndarray:
        """The commands as the motors can follow them: each change of v and omega since the
        last tick within ``max_accel_mps2`` and ``max_angular_accel_radps2`` times dt (None:
        the paper's ideal robot, any change at once)."""
        a, alpha = self.robot.max_accel_mps2, self.robot.max_angular_accel_radps2
        if a is None and alpha is None:
            return cmds
        out = cmds.copy()
        for j, lim in ((0, a), (1, alpha)):
            if lim is not None:
                step = lim * self.dt_s
                out[:, j] = np.clip(cmds[:, j], self._motor[:, j] - step,
                                    self._motor[:, j] + step)
        return out

    def _resolve_collisions(
        self, new_poses: np.ndarray, moving: np.ndarray
    ) -> list[tuple[int, str]]:
        """Refusals (index, kind) in index order; see the module docstring for the rule."""
        r = self.robot.body_radius_m
        old_xy, new_xy = self.poses[:, :2], new_poses[:, :2]
        events: dict[int, str] = {}
        movers = np.flatnonzero(moving)
        if len(movers) == 0:
            return []
        new_clear = self.map_clearance_m(new_xy[movers])
        old_clear = self.map_clearance_m(old_xy[movers])
        for i in movers[(new_clear < r) & (new_clear < old_clear)]:
            events[int(i)] = "map"
        if len(self.obstacles):  # a move into an obstacle (the obstacles wait for robots)
            at, reach = self.obstacles.centres, r + self.obstacles.radii
            for i in movers:
                if int(i) in events:
                    continue
                d_new = np.hypot(*(at - new_xy[i]).T)
                d_old = np.hypot(*(at - old_xy[i]).T)
                if np.any((d_new < reach) & (d_new < d_old)):
                    events[int(i)] = "obstacle"
        # Robots whose new disk is clear of every other robot's old *and* new disk cannot be
        # affected by the resolution order; only the rest go through the sequential pass.
        candidates = [i for i in movers if int(i) not in events]
        pos = old_xy.copy()
        if candidates and self.n_robots > 1:
            cand = np.asarray(candidates)
            d_old = np.linalg.norm(new_xy[cand, None] - old_xy[None], axis=-1)
            d_new = np.linalg.norm(new_xy[cand, None] - new_xy[None], axis=-1)
            near = np.minimum(d_old, d_new) < 2 * r
            near[np.arange(len(cand)), cand] = False
            close = near.any(axis=1)
            pos[cand[~close]] = new_xy[cand[~close]]
            for i in cand[close]:
                others = np.arange(self.n_robots) != i
                d_to = np.linalg.norm(pos[others] - new_xy[i], axis=1)
                d_from = np.linalg.norm(pos[others] - old_xy[i], axis=1)
                if np.any((d_to < 2 * r) & (d_to < d_from)):
                    events[int(i)] = "robot"
                else:
                    pos[i] = new_xy[i]
        return sorted(events.items())
