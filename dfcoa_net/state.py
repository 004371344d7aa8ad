"""The plain data that flows between the pure cores, and the wire messages that carry it.

These frozen dataclasses are what the world, leader and agent *step* functions consume and
produce. Each is also a wire message (docs/design.md section 2): ``@message`` names its kind and
every field declares, once, its wire type and value checks (``dfcoa_net.net.schema``), from which
``dfcoa_net.net.messages`` encodes and strictly decodes it and the MCAP recording writes its
schema. So the in-process engine and the multi-process system run the same code on the same
values.

Conventions (``dfcoa_net.geometry``): SI units, angles CCW from +x wrapped to (-pi, pi]; poses
are float64 ``(3,)`` ``[x, y, theta]``; twists ``(2,)`` ``[v, omega]``. LiDAR ranges are
float32; a beam with no return inside ``range_max_m`` is ``+inf`` and a dropped beam is ``nan``
(REP-117).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dfcoa_net.net.schema import (
    TWO_PI,
    Array,
    Bool,
    Finite,
    Float,
    Int,
    Invalid,
    NanOr,
    OneOf,
    Poses,
    Ranges,
    Ref,
    Rows,
    Text,
    Word,
    message,
    wire,
)

# an agent's modes (docs/design.md section 6), the values of ``AgentStatus.mode``
MODES = ("formation", "avoid", "safe_stop", "no_leader", "lost", "recover")
EVENT_PHASES = ("start", "end", "down", "up", "takeover", "restart")
COLLISION_KINDS = ("map", "robot", "obstacle")

F8, F4, B1 = "<f8", "<f4", "|b1"
TICK = Int()
AGENT_ID = Int(1, "max_agents")
SECONDS = Float(0)
ANGLE = Float(-TWO_PI, TWO_PI)
POSE = Array(F8, (3,), Poses("max_abs_m"))
TWIST = Array(F8, (2,), Finite("max_abs_rate"))  # also wheel speeds


@message("scenario")
@dataclass(frozen=True)
class ScenarioDigest:
    """What the world runs (``fleet.scenario_digest``): a process started from another
    scenario file, or another map, refuses to join (docs/design.md section 1)."""

    digest: str = wire(Word())


@message("clock")
@dataclass(frozen=True)
class Clock:
    tick: int = wire(TICK)
    sim_time_s: float = wire(SECONDS)
    # Unix time this tick was due (realtime: its slot on the world's schedule; lockstep: when
    # it started). Latencies are measured from here, not from when the tick actually ran, so a
    # stalled world shows as the latencies it caused (coordinated omission, design section 12)
    due_s: float = wire(SECONDS, default=0.0)


@message("vl_state")
@dataclass(frozen=True)
class VLState:
    """The virtual leader's broadcast: the only information shared by all agents."""

    tick: int = wire(TICK)
    stamp_s: float = wire(SECONDS)
    pose: np.ndarray = wire(POSE)
    twist: np.ndarray = wire(TWIST)
    goal_reached: bool = wire(Bool())
    progress: float = wire(Float(0, 1))  # along the plan (a patrol: along this lap)
    lap: int = wire(Int(), default=0)  # a patrol's lap: 0 the lead-in, then 1, 2, ... round
    due_s: float = wire(SECONDS, default=0.0)  # the clock's ``due_s`` of this tick (0: none)
    # the formation's shape for this tick (docs/design.md section 5, "Formation shape"): its
    # scale across the path, and how far it has filed into a column (0: none, 1: all)
    lateral_scale: float = wire(Float(0, 1), default=1.0)
    column: float = wire(Float(0, 1), default=0.0)


@message("vl_plan")
@dataclass(frozen=True)
class Plan:
    """The VL's plan and planner statistics (``vl/plan``). It carries no tick: the leader
    republishes the same plan periodically so a late recorder still gets it."""

    waypoints: np.ndarray = wire(Array(F8, ("max_waypoints", 2), Finite("max_abs_m")))  # map
    expanded: int = wire(Int())
    length_m: float = wire(Float(0))
    seconds: float = wire(Float(0))


@message("sensors")
@dataclass(frozen=True)
class SensorFrame:
    """What agent ``agent_id``'s simulated hardware reports at ``tick``."""

    agent_id: int = wire(AGENT_ID)
    tick: int = wire(TICK)
    stamp_s: float = wire(SECONDS)
    angle_min_rad: float = wire(ANGLE)
    angle_increment_rad: float = wire(ANGLE)
    ranges_m: np.ndarray = wire(Array(F4, ((1, "max_beams"),), Ranges()))  # (num_beams,)
    odom_pose: np.ndarray = wire(POSE)  # drifting wheel-odometry pose
    wheel_speeds_radps: np.ndarray = wire(TWIST)  # [left, right]

    def beam_angles(self) -> np.ndarray:
        """Beam angles in the robot frame."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(len(self.ranges_m))


@message("cmd")
@dataclass(frozen=True)
class Command:
    agent_id: int = wire(AGENT_ID)
    tick: int = wire(TICK)  # the tick whose sensors this command answers
    seq: int = wire(Int())
    v_mps: float = wire(Float(mag="max_abs_rate"))
    w_radps: float = wire(Float(mag="max_abs_rate"))
    compute_s: float = wire(SECONDS, default=0.0)


def _check_status(m: AgentStatus) -> None:
    # MCL symmetrises its covariance; allow rounding, not a different matrix. On the 3 x 3
    # as Python floats: 1.0 us against numpy's 8 us a message (the recorder and the supervisor
    # decode every agent's status every tick)
    c = m.cov.tolist()
    scale = max(1.0, *(abs(x) for row in c for x in row))
    if max(abs(c[0][1] - c[1][0]), abs(c[0][2] - c[2][0]), abs(c[1][2] - c[2][1])) > 1e-9 * scale:
        raise Invalid("value", "cov is not symmetric")
    if min(c[0][0], c[1][1], c[2][2]) < 0:
        raise Invalid("value", "cov has a negative variance")


@message("status", check=_check_status)
@dataclass(frozen=True)
class AgentStatus:
    agent_id: int = wire(AGENT_ID)
    tick: int = wire(TICK)
    pose_est: np.ndarray = wire(POSE)
    cov: np.ndarray = wire(Array(F8, (3, 3), Finite("max_abs_m", power=2)))
    e_x: float = wire(Float(mag="max_abs_m"))
    e_y: float = wire(Float(mag="max_abs_m"))
    mode: str = wire(OneOf(MODES))
    n_particles: int = wire(Int(0, "max_particles"))
    # (K, 2) map-frame centres of robots seen in the scan
    neighbours: np.ndarray = wire(Array(F8, ("max_neighbours", 2), Finite("max_abs_m")))
    steer_rad: float = wire(ANGLE)  # heading chosen by the safety layer (map frame)
    compute_s: float = wire(SECONDS, default=0.0)


def _check_truth(m: TruthFrame) -> None:
    n = len(m.poses)  # the fleet size
    idx = [i for i, _ in m.collisions]
    if any(i >= n for i in idx) or len(set(idx)) != len(idx):  # one event per robot per tick
        raise Invalid("value", "collision index out of range or repeated")
    if not 0 <= m.deadline_misses <= n:
        raise Invalid("range", "deadline_misses must be in [0, N]")


N_AGENTS = Ref("poses")  # every truth array has one row per agent


@message("truth", check=_check_truth)
@dataclass(frozen=True)
class TruthFrame:
    """Ground truth after the world integrated ``tick``: held only by the world."""

    tick: int = wire(TICK)
    stamp_s: float = wire(SECONDS)
    poses: np.ndarray = wire(Array(F8, ((1, "max_agents"), 3), Poses("max_abs_m")))  # (N, 3)
    twists: np.ndarray = wire(Array(F8, (N_AGENTS, 2), Finite("max_abs_rate")))  # applied
    alive: np.ndarray = wire(Array(B1, (N_AGENTS,)))
    collisions: list[tuple[int, str]] = wire(  # (agent index, "map" | "robot" | "obstacle")
        Rows((Int(), OneOf(COLLISION_KINDS)), "max_agents"), default_factory=list)
    # networked runs: per agent, sensors(k) published -> cmd(k) received at the world (ms, one
    # clock, so valid across hosts; nan: no answer in time), and how many missed the deadline
    latency_ms: np.ndarray | None = wire(
        Array(F8, (N_AGENTS,), NanOr(0.0, 1e7), none=float("nan")), default=None)
    deadline_misses: int = wire(Int(), default=0)


@message("event", order=("tick", "source", "what", "target", "phase", "t_s", "wall_s", "text"))
@dataclass(frozen=True)
class Event:
    """Something that happened to the fleet (``events``): a fault's start or end (source
    "supervisor"), a process seen going down or up (source "world"), a standby leader taking
    over. ``tick``/``t_s``: the simulated time the source held; ``wall_s``: its Unix time (one
    host's clock, so delays between two sources on one host are valid)."""

    source: str = wire(Word())
    what: str = wire(Word())  # a fault kind (kill, delay, ...) or "presence"
    target: str = wire(Word())
    phase: str = wire(OneOf(EVENT_PHASES))
    tick: int = wire(TICK)
    t_s: float = wire(SECONDS)
    wall_s: float = wire(SECONDS)
    text: str = wire(Text(200), default="")


END_REASONS = ("goal", "duration", "stopped")


@message("end")
@dataclass(frozen=True)
class MissionEnd:
    """The world's last word (``world/end``, before its ``done`` token): its final tick, why it
    stopped, and its own counters, against which the recorder's view is checked (the verdict,
    docs/design.md section 9). ``truth_digest``: BLAKE2b-128 (hex) of every truth payload it
    published, in order ("" where nothing was published, as in ``simulate``)."""

    last_tick: int = wire(Int(-1))  # -1: stopped before tick 0
    reason: str = wire(OneOf(END_REASONS))  # goal + settle_s, the duration cap, or a stop
    collisions: int = wire(Int())  # collision events over the run (robot, tick) pairs
    deadline_misses: int = wire(Int())
    truth_digest: str = wire(Text(32), default="")


@message("hdr")
@dataclass(frozen=True)
class LatencyInterval:
    """One process's histogram of one latency over one interval (``telemetry/<source>/hdr``):
    HdrHistogram's compressed encoding (values in microseconds), as one line of an
    HdrHistogram interval log holds it (docs/design.md section 12)."""

    source: str = wire(Word())  # the process: agent3, world, leader, recorder
    metric: str = wire(Word())  # control_loop, vl_receipt, compute, tick, clock_lateness
    start_s: float = wire(SECONDS)  # Unix time, the interval's start
    end_s: float = wire(SECONDS)
    count: int = wire(Int())
    # read off the histogram by the process that recorded it, so that live readers (the
    # recorder's log line, the supervisor's live line) need not decode it
    p99_ms: float = wire(SECONDS)
    max_ms: float = wire(SECONDS)
    histogram: str = wire(Text(65_536))  # base64 "HISTF..." payload


# (topic, publisher, reliable, received, gaps, duplicates, reordered)
SEQ_ROW = (Word(), Word(), Bool(), Int(), Int(), Int(), Int())


@message("seqs")
@dataclass(frozen=True)
class SeqCounts:
    """What one receiver counted over one interval (``telemetry/<source>/seqs``), per topic
    and publisher incarnation: messages received, sequence numbers missing (lost), seen twice,
    and come out of order; ``reliable``: the publisher delivers reliably, so a gap is a loss."""

    source: str = wire(Word())
    start_s: float = wire(SECONDS)
    end_s: float = wire(SECONDS)
    rows: list[tuple[str, str, bool, int, int, int, int]] = wire(Rows(SEQ_ROW, 1024))


# every wire message, in the order of ``messages.KINDS``
MESSAGE_TYPES = (Clock, VLState, Plan, SensorFrame, Command, AgentStatus, TruthFrame, Event,
                 MissionEnd, LatencyInterval, SeqCounts, ScenarioDigest)
