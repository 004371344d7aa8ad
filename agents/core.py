"""One UGV's onboard pipeline, pure: what the agent process runs once per tick.

Per tick (docs/design.md section 6): MCL update (Algorithm 3) -> pose estimate -> neighbours
from the scan alone -> slot target (Algorithm 2, Eq. 30; squeezed laterally where the agent's own
map says the slot has no room) -> corrected formation law (Eq. 15-28), or a pinned agent's
recovery in its place -> improved VFH* safety layer (Algorithm 1) -> saturation -> the robot's
acceleration limits, where set -> command.

Inputs are only the agent's own sensors and the VL state: the decentralisation invariant.

Neighbours are detected first, at the pose predicted from the last estimate and the odometry
since, so that the beams that hit other robots can be left out of the MCL update: robots are not
in the map, and in a featureless corridor a formation's bodies otherwise drag the estimate along
(measured: 2 m of error in scenario 2 before this). The detections then feed the safety layer.
"""

from __future__ import annotations

import math
import time

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.control import kernels as control_kernels
from dfcoa_net.control.detour import Detour, steer_to
from dfcoa_net.control.formation import adapted_offsets, formation_gap, slot_targets
from dfcoa_net.control.law import formation_law
from dfcoa_net.control.neighbours import NeighbourDetector
from dfcoa_net.control.squeeze import SlotSqueezer
from dfcoa_net.control.vfh import SafetyFilter
from dfcoa_net.localization import Mcl
from dfcoa_net.localization import kernels as localization_kernels
from dfcoa_net.localization.motion import apply_odometry_increment
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.state import AgentStatus, Command, SensorFrame, VLState


class AgentCore:
    """One agent's state between ticks: its MCL filter, its safety layer's hysteresis, the last
    estimate and odometry (for the prediction) and the last command (for braking)."""

    def __init__(
        self,
        agent_id: int,
        scenario: Scenario,
        grid: OccupancyGrid,
        slot: np.ndarray,
        initial_pose: np.ndarray,
        rng: np.random.Generator,
        likelihood_field=None,
        initial_cov: np.ndarray | None = None,
        column_slot: np.ndarray | None = None,
    ):
        self.agent_id = agent_id
        self._sc = scenario
        self.slot = np.asarray(slot, dtype=float)
        # its place when the leader files the formation into a column (formation.adapt)
        self.column_slot = (np.zeros(2) if column_slot is None
                            else np.asarray(column_slot, dtype=float))
        self.mcl = Mcl(likelihood_field if likelihood_field is not None else grid, scenario.mcl,
                       scenario.lidar, np.asarray(initial_pose, dtype=float), rng,
                       initial_cov=initial_cov)
        self.safety = SafetyFilter(scenario.vfh, scenario.robot, scenario.controller,
                                   formation_gap(scenario))
        self._detector = NeighbourDetector(grid, scenario.vfh, scenario.robot.body_radius_m)
        self._squeezer = SlotSqueezer(grid, scenario.robot.body_radius_m, scenario.formation)
        # the detour's room: twice the safety margin, as a pure-pursuit path cuts its corners
        self._detour = Detour(grid, scenario.robot.body_radius_m + 2 * scenario.vfh.body_margin_m,
                              scenario.controller, scenario.leader.planner, scenario.dt_s)
        self._seq = 0
        self._last_cmd = np.zeros(2)
        self._last_est = np.asarray(initial_pose, dtype=float).copy()
        self._stalled_s = 0.0  # how long it has been held off its slot (recovery)
        self._best_error_m = math.inf  # its smallest slot error while held
        self._recover_left_s = 0.0  # the recovery manoeuvre's time left (back up, then turn)
        self._last_odom: np.ndarray | None = None

    def step(self, sensors: SensorFrame, vl: VLState | None) -> tuple[Command, AgentStatus]:
        t0 = time.perf_counter()
        sc = self._sc
        predicted = _predict(self._last_est, self._last_odom, sensors.odom_pose)
        det = self._detector.detect(sensors.ranges_m, sensors.angle_min_rad,
                                    sensors.angle_increment_rad, predicted)
        ranges = sensors.ranges_m
        if det.robot_beams.any():
            ranges = np.where(det.robot_beams, np.float32(np.nan), ranges)
        est = self.mcl.step(sensors.odom_pose, ranges, sensors.angle_min_rad,
                            sensors.angle_increment_rad)
        self._last_est, self._last_odom = est.pose, np.asarray(sensors.odom_pose, dtype=float)
        # the safety layer works in the frame of the new estimate (docs/design.md section 6):
        # move the detections by this tick's MCL correction, a rigid transform, instead of
        # detecting twice
        points, neighbours, unknown = (_reframe(a, predicted, est.pose) for a in (
            det.points_map, det.neighbours, det.unknown_points))

        e_x = e_y = 0.0
        if vl is None or sensors.stamp_s - vl.stamp_s > sc.timeouts.vl_timeout_s:
            reason = "no_leader"  # no fresh reference (section 6)
        elif math.sqrt(max(est.cov[0, 0] + est.cov[1, 1], 0.0)) > sc.mcl.lost_std_m:
            reason = "lost"  # the estimate is too uncertain to steer by
        else:
            reason = None
        if reason is None:
            slot = self._squeezer.slot(self._shaped_slot(vl), vl.pose, vl.twist)
            target = slot_targets(vl.pose, slot)
            law = formation_law(est.pose, vl.pose, vl.twist, slot, sc.controller)
            e_x, e_y = law.e_x, law.e_y
            v_req, w_req = law.v, law.w
        else:
            # brake to rest at max_decel_mps2, never a burst; the safety layer still applies
            v_req = _toward_zero(self._last_cmd[0], sc.controller.max_decel_mps2 * sc.dt_s)
            w_req = 0.0
            heading = np.array([math.cos(est.pose[2]), math.sin(est.pose[2])])
            target = est.pose[:2] + heading
        recovery = self._recovery(est.pose, target) if reason is None else None
        recovering = recovery is not None
        if recovering:  # the safety layer still applies
            v_req, w_req, target = recovery
        out = self.safety.step(est.pose, points, neighbours, unknown, v_req, w_req, target,
                               follow=self._detour.active)
        v, w, steer = out.v, out.w, out.steer_rad
        mode = out.mode if reason is None else reason
        if recovering:
            mode = "recover"
        elif reason is None:
            self._note_progress(out.mode, math.hypot(e_x, e_y))
        v, w = self._motor_limited(v, w)
        self._last_cmd = np.array([v, w])
        compute_s = time.perf_counter() - t0
        cmd = Command(self.agent_id, sensors.tick, self._seq, float(v), float(w), compute_s)
        self._seq += 1
        status = AgentStatus(self.agent_id, sensors.tick, est.pose.copy(), est.cov.copy(),
                             float(e_x), float(e_y), mode, int(est.n_particles),
                             neighbours.copy(), float(steer), compute_s)
        return cmd, status

    def _motor_limited(self, v: float, w: float) -> tuple[float, float]:
        """The command its own motors can follow: with the robot's acceleration limits set, each
        tick's change of v and w is at most limit x dt. The world applies the same limits, so
        this changes no motion; it keeps the commands themselves smooth (no 0 <-> 0.6 m/s from
        one tick to the next), and the safety layer's braking distance already allows for it."""
        rob, dt = self._sc.robot, self._sc.dt_s
        last_v, last_w = (float(x) for x in self._last_cmd)
        if rob.max_accel_mps2 is not None:
            step = rob.max_accel_mps2 * dt
            v = min(max(v, last_v - step), last_v + step)
        if rob.max_angular_accel_radps2 is not None:
            step = rob.max_angular_accel_radps2 * dt
            w = min(max(w, last_w - step), last_w + step)
        return v, w

    def _note_progress(self, mode: str, error_m: float) -> None:
        """Count the time the agent is held off its slot by its safety layer without getting
        closer to it (0.2 m better than its best so far is progress)."""
        ctl = self._sc.controller
        held = mode in ("avoid", "safe_stop") and error_m >= ctl.recovery_error_m
        if not held or error_m < self._best_error_m - 0.2:
            self._stalled_s, self._best_error_m = 0.0, error_m if held else math.inf
            return
        self._best_error_m = min(self._best_error_m, error_m)
        self._stalled_s += self._sc.dt_s

    def _recovery(self, pose, target) -> tuple[float, float, np.ndarray] | None:
        """The recovery's (v, w, point steered to) this tick, or None: none due or running.
        Due once held for ``recovery_after_s``: a detour along a path of its own (``recovery =
        "plan"``, while one exists), else back up, then turn toward the slot."""
        ctl = self._sc.controller
        if self._detour.active:
            carrot = self._detour.carrot(pose, target, self._last_cmd[0])
            if carrot is not None:
                return (*steer_to(pose, carrot, ctl), carrot)
            self._stalled_s, self._best_error_m = 0.0, math.inf  # over: watch afresh
            return None
        if self._recover_left_s > 0:
            self._recover_left_s -= self._sc.dt_s
        elif ctl.recovery_after_s is not None and self._stalled_s >= ctl.recovery_after_s:
            self._stalled_s = 0.0
            if self._detour.start(pose, target):
                return self._recovery(pose, target)
            self._recover_left_s = 2 * ctl.recovery_backup_s - self._sc.dt_s
        else:
            return None
        if self._recover_left_s >= ctl.recovery_backup_s:
            return -ctl.recovery_speed_mps, 0.0, target  # back up (the safety layer checks)
        return (0.0, steer_to(pose, target, ctl)[1], target)  # then turn toward the slot

    def _shaped_slot(self, vl: VLState) -> np.ndarray:
        """This agent's slot in the shape the leader announced (its scale across the path,
        its share of a column); the nominal slot itself while the shape is the nominal one."""
        if vl.lateral_scale == 1.0 and vl.column == 0.0:
            return self.slot
        return adapted_offsets(self.slot[None], self.column_slot[None], vl.lateral_scale,
                               vl.column)[0]


def _reframe(points: np.ndarray, old_pose: np.ndarray, new_pose: np.ndarray) -> np.ndarray:
    """Map-frame points seen from ``old_pose``, re-expressed as seen from ``new_pose``."""
    if len(points) == 0 or old_pose.tolist() == new_pose.tolist():
        return points
    d = new_pose[2] - old_pose[2]
    return control_kernels.reframe(np.ascontiguousarray(points, dtype=float),
                                   float(old_pose[0]), float(old_pose[1]), float(new_pose[0]),
                                   float(new_pose[1]), math.cos(d), math.sin(d))


def _predict(est: np.ndarray, odom_prev: np.ndarray | None, odom: np.ndarray) -> np.ndarray:
    """The last estimate moved by the odometry increment since (the first tick: unchanged)."""
    return est if odom_prev is None else apply_odometry_increment(est, odom_prev, odom)


def _toward_zero(x: float, step: float) -> float:
    return float(np.sign(x) * max(abs(x) - step, 0.0))


def warmup() -> None:
    """Compile (or load from numba's cache) every kernel of the per-tick pipeline, so the first
    tick an agent answers costs what every later one does."""
    control_kernels.warmup()
    localization_kernels.warmup()
