"""The plain data that flows between the pure cores: sensors, VL state, commands, status, truth.

These frozen dataclasses are what the world, leader and agent *step* functions consume and
produce. The network layer (next milestone) will encode exactly these, so the in-process engine and
the multi-process system run the same code on the same values.

Conventions: SI units, angles CCW from +x wrapped to (-pi, pi]; poses are float64 ``(3,)``
``[x, y, theta]``; twists ``(2,)`` ``[v, omega]``. LiDAR ranges are float32; a beam with no return
inside ``range_max_m`` is ``+inf`` and a dropped beam is ``nan`` (REP-117).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def wrap_angle(a):
    """Wrap to (-pi, pi]. Works on scalars and arrays."""
    if isinstance(a, (float, int)):
        # one number (np.float64 is a float): Python's float % is np.mod's floor modulo, the
        # same operations at a fraction of numpy's per-call cost
        w = (a + math.pi) % (2.0 * math.pi) - math.pi
        return math.pi if w == -math.pi else float(w)
    w = np.mod(np.asarray(a, dtype=float) + np.pi, 2 * np.pi) - np.pi
    w = np.where(w == -np.pi, np.pi, w)
    return float(w) if np.ndim(w) == 0 else w


def wrap_angle_scalar(a: float) -> float:
    """``wrap_angle`` for one float, at math-module speed (for per-step scalar code)."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


@dataclass(frozen=True)
class SensorFrame:
    """What agent ``agent_id``'s simulated hardware reports at ``tick``."""

    agent_id: int
    tick: int
    stamp_s: float
    angle_min_rad: float
    angle_increment_rad: float
    ranges_m: np.ndarray  # float32 (num_beams,)
    odom_pose: np.ndarray  # float64 (3,), drifting wheel-odometry pose
    wheel_speeds_radps: np.ndarray  # float64 (2,), [left, right]

    def beam_angles(self) -> np.ndarray:
        """Beam angles in the robot frame."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(len(self.ranges_m))


@dataclass(frozen=True)
class VLState:
    """The virtual leader's broadcast: the only information shared by all agents."""

    tick: int
    stamp_s: float
    pose: np.ndarray  # (3,)
    twist: np.ndarray  # (2,)
    goal_reached: bool
    progress: float  # 0..1 along the plan


@dataclass(frozen=True)
class Command:
    agent_id: int
    tick: int  # the tick whose sensors this command answers
    seq: int
    v_mps: float
    w_radps: float
    compute_s: float = 0.0


@dataclass(frozen=True)
class AgentStatus:
    agent_id: int
    tick: int
    pose_est: np.ndarray  # (3,)
    cov: np.ndarray  # (3, 3)
    e_x: float
    e_y: float
    mode: str  # formation | avoid | safe_stop | no_leader | lost
    n_particles: int
    neighbours: np.ndarray  # (K, 2) map-frame centres of robots seen in the scan
    steer_rad: float  # heading chosen by the safety layer (map frame)
    compute_s: float = 0.0


@dataclass(frozen=True)
class TruthFrame:
    """Ground truth after the world integrated ``tick``: held only by the world."""

    tick: int
    stamp_s: float
    poses: np.ndarray  # (N, 3)
    twists: np.ndarray  # (N, 2) applied [v, omega]
    alive: np.ndarray  # (N,) bool
    collisions: list[tuple[int, str]] = field(default_factory=list)  # (agent index, "map"|"robot")
    # networked runs: per agent, sensors(k) published -> cmd(k) received at the world (ms, one
    # clock, so valid across hosts; nan: no answer in time), and how many missed the deadline
    latency_ms: np.ndarray | None = None
    deadline_misses: int = 0
