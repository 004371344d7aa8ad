"""The single home of the wire messages and their codec (DESIGN.md section 2).

Every process encodes and decodes the Zenoh payloads here, and nowhere else. A message is a
msgpack map with a schema version ``v`` and a kind ``k`` (``KINDS``); the other fields are those
of the ``dfcoa_net.state`` dataclass it carries (plus ``Clock`` and ``Plan`` defined here). Arrays
travel as ``{"dtype", "shape", "data"}`` with raw little-endian bytes, never as msgpack lists, so
float64 stays float64 and float32 LiDAR ranges stay float32: ``decode_x(encode_x(m))`` is
bit-exact, which the lockstep run needs to reproduce the in-process run (DESIGN.md section 3).

Decoding treats the bytes as untrusted: msgpack limits sized per topic from ``Limits``, then a
strict pydantic model (no coercion, no NaN/Inf, no missing or extra fields), then array and range
checks. Every failure is a ``DecodeError(topic, reason)``. ``Freshness`` drops old and repeated
ticks per source; ``DropCounter`` counts drops and rate-limits their logging.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Literal

import msgpack
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from dfcoa_net.net.validate import (
    MAX_INT,
    SCHEMA_VERSION,
    TWO_PI,
    DecodeError,
    DropCounter,
    Freshness,
    UnpackLimits,
    check_poses,
    check_ranges,
    check_scalar,
    check_values,
    pack_array,
    schema_error,
    unpack,
    unpack_array,
)
from dfcoa_net.state import AgentStatus, Command, SensorFrame, TruthFrame, VLState

__all__ = [
    "KINDS", "MODES", "SCHEMA_VERSION", "Clock", "DecodeError", "DropCounter", "Freshness",
    "Limits", "Plan", "decode", "decode_clock", "decode_cmd", "decode_sensors", "decode_status",
    "decode_truth", "decode_vl_plan", "decode_vl_state", "encode", "encode_clock", "encode_cmd",
    "encode_sensors", "encode_status", "encode_truth", "encode_vl_plan", "encode_vl_state",
    "Event", "EVENT_PHASES", "decode_event", "encode_event", "unpack_limits",
]

KINDS = ("clock", "vl_state", "vl_plan", "sensors", "cmd", "status", "truth", "event")
# the agent's modes (DESIGN.md section 6; dfcoa_net.agent.MODES, checked equal by a test).
# Kept here so decoding does not import the agent's whole control stack.
MODES = ("formation", "avoid", "safe_stop", "no_leader", "lost")
F8, F4, B1 = "<f8", "<f4", "|b1"


@dataclass(frozen=True)
class Limits:
    """What a receiver accepts; sizes the msgpack limits of every topic (``unpack_limits``)."""

    max_agents: int = 256  # FormationConfig.n_agents allows up to 256
    max_beams: int = 4096
    max_waypoints: int = 65_536  # an unshortened grid path across a large map
    max_neighbours: int = 256
    max_particles: int = 10_000_000
    max_abs_m: float = 1e6  # positions and errors: far outside any map, far inside overflow
    max_abs_rate: float = 1e3  # speeds (m/s, rad/s, wheel rad/s)


DEFAULT_LIMITS = Limits()


@dataclass(frozen=True)
class Clock:
    tick: int
    sim_time_s: float


@dataclass(frozen=True)
class Plan:
    """The VL's plan and planner statistics (``vl/plan``). It carries no tick: the leader
    republishes the same plan periodically so a late recorder still gets it."""

    waypoints: np.ndarray  # (K, 2) float64, map frame
    expanded: int
    length_m: float
    seconds: float


EVENT_PHASES = ("start", "end", "down", "up", "takeover", "restart")


@dataclass(frozen=True)
class Event:
    """Something that happened to the fleet (``events``): a fault's start or end (source
    "supervisor"), a process seen going down or up (source "world"), a standby leader taking
    over. ``tick``/``t_s``: the simulated time the source held; ``wall_s``: its Unix time (one
    host's clock, so delays between two sources on one host are valid)."""

    source: str
    what: str  # a fault kind (kill, delay, ...) or "presence"
    target: str
    phase: str
    tick: int
    t_s: float
    wall_s: float
    text: str = ""


# --------------------------------------------------------------------------- wire models
Int = Annotated[int, Field(ge=0, le=MAX_INT)]
AgentId = Annotated[int, Field(ge=1, le=MAX_INT)]  # the upper bound is Limits.max_agents
NonNeg = Annotated[float, Field(ge=0)]
Angle = Annotated[float, Field(ge=-TWO_PI, le=TWO_PI)]


class _Wire(BaseModel):
    # strict: no coercion (bool is not an int, "1" is not a number; an int is accepted as a float)
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)


class WireArray(_Wire):
    dtype: str
    shape: tuple[int, ...]
    data: bytes


class _Msg(_Wire):
    v: int
    k: str


class _Ticked(_Msg):
    tick: Int


class ClockMsg(_Ticked):
    sim_time_s: NonNeg


class VLStateMsg(_Ticked):
    stamp_s: NonNeg
    pose: WireArray
    twist: WireArray
    goal_reached: bool
    progress: Annotated[float, Field(ge=0, le=1)]


class PlanMsg(_Msg):
    waypoints: WireArray
    expanded: Int
    length_m: NonNeg
    seconds: NonNeg


class SensorsMsg(_Ticked):
    agent_id: AgentId
    stamp_s: NonNeg
    angle_min_rad: Angle
    angle_increment_rad: Angle
    ranges_m: WireArray
    odom_pose: WireArray
    wheel_speeds_radps: WireArray


class CmdMsg(_Ticked):
    agent_id: AgentId
    seq: Int
    v_mps: float
    w_radps: float
    compute_s: NonNeg


class StatusMsg(_Ticked):
    agent_id: AgentId
    pose_est: WireArray
    cov: WireArray
    e_x: float
    e_y: float
    mode: Literal[MODES]
    n_particles: Int
    neighbours: WireArray
    steer_rad: Angle
    compute_s: NonNeg


class TruthMsg(_Ticked):
    stamp_s: NonNeg
    poses: WireArray
    twists: WireArray
    alive: WireArray
    collisions: tuple[tuple[Int, Literal["map", "robot"]], ...]
    latency_ms: WireArray
    deadline_misses: Int


Word = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,32}$")]


class EventMsg(_Ticked):
    source: Word
    what: Word
    target: Word
    phase: Literal[EVENT_PHASES]
    t_s: NonNeg
    wall_s: NonNeg
    text: Annotated[str, Field(max_length=200)]


MODELS: dict[str, type[_Msg]] = dict(zip(KINDS, (
    ClockMsg, VLStateMsg, PlanMsg, SensorsMsg, CmdMsg, StatusMsg, TruthMsg, EventMsg),
    strict=True))


@functools.lru_cache(maxsize=256)  # per (kind, limits): computed once, looked up per message
def unpack_limits(kind: str, limits: Limits = DEFAULT_LIMITS) -> UnpackLimits:
    """msgpack limits for ``kind``: the largest bin of its arrays, its field count, its longest
    list (a shape, or the truth's collisions) and a total just above the largest valid message."""
    L = limits
    bins = {"clock": (), "vl_state": (24, 16), "vl_plan": (16 * L.max_waypoints,),
            "sensors": (4 * L.max_beams, 24, 16), "cmd": (),
            "status": (24, 72, 16 * L.max_neighbours),
            "truth": (24 * L.max_agents, 16 * L.max_agents, L.max_agents,
                      8 * L.max_agents), "event": ()}[kind]
    n_fields = len(MODELS[kind].model_fields)
    n_list = max(2, L.max_agents) if kind == "truth" else 2
    overhead = 64 * n_fields + (16 * L.max_agents if kind == "truth" else 0)
    max_str = 200 if kind == "event" else 32
    return UnpackLimits(max_buffer_size=sum(bins) + overhead + 256 + 4 * max_str,
                        max_bin_len=max(bins or (0,)), max_str_len=max_str,
                        max_array_len=n_list, max_map_len=max(n_fields, 3))


# --------------------------------------------------------------------------- encoding
def _pack(kind: str, **fields) -> bytes:
    # use_single_float=False: Python floats go out as float64, exactly
    return msgpack.packb({"v": SCHEMA_VERSION, "k": kind, **fields}, use_bin_type=True,
                         use_single_float=False)


def encode_clock(tick: int, sim_time_s: float) -> bytes:
    return _pack("clock", tick=int(tick), sim_time_s=float(sim_time_s))


def encode_vl_state(m: VLState) -> bytes:
    return _pack("vl_state", tick=int(m.tick), stamp_s=float(m.stamp_s),
                 pose=pack_array(m.pose, F8), twist=pack_array(m.twist, F8),
                 goal_reached=bool(m.goal_reached), progress=float(m.progress))


def encode_vl_plan(waypoints, expanded: int, length_m: float, seconds: float) -> bytes:
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    return _pack("vl_plan", waypoints=pack_array(wp, F8), expanded=int(expanded),
                 length_m=float(length_m), seconds=float(seconds))


def encode_sensors(m: SensorFrame) -> bytes:
    return _pack("sensors", agent_id=int(m.agent_id), tick=int(m.tick), stamp_s=float(m.stamp_s),
                 angle_min_rad=float(m.angle_min_rad),
                 angle_increment_rad=float(m.angle_increment_rad),
                 ranges_m=pack_array(m.ranges_m, F4), odom_pose=pack_array(m.odom_pose, F8),
                 wheel_speeds_radps=pack_array(m.wheel_speeds_radps, F8))


def encode_cmd(m: Command) -> bytes:
    return _pack("cmd", agent_id=int(m.agent_id), tick=int(m.tick), seq=int(m.seq),
                 v_mps=float(m.v_mps), w_radps=float(m.w_radps), compute_s=float(m.compute_s))


def encode_status(m: AgentStatus) -> bytes:
    nb = np.asarray(m.neighbours, dtype=float).reshape(-1, 2)
    return _pack("status", agent_id=int(m.agent_id), tick=int(m.tick),
                 pose_est=pack_array(m.pose_est, F8), cov=pack_array(m.cov, F8),
                 e_x=float(m.e_x), e_y=float(m.e_y), mode=str(m.mode),
                 n_particles=int(m.n_particles), neighbours=pack_array(nb, F8),
                 steer_rad=float(m.steer_rad), compute_s=float(m.compute_s))


def encode_truth(m: TruthFrame) -> bytes:
    return _pack("truth", tick=int(m.tick), stamp_s=float(m.stamp_s),
                 poses=pack_array(m.poses, F8), twists=pack_array(m.twists, F8),
                 alive=pack_array(m.alive, B1),
                 collisions=[[int(i), str(kind)] for i, kind in m.collisions],
                 latency_ms=pack_array(np.full(len(m.poses), np.nan) if m.latency_ms is None
                                       else m.latency_ms, F8),
                 deadline_misses=int(m.deadline_misses))


def encode_event(e: Event) -> bytes:
    return _pack("event", tick=int(e.tick), source=str(e.source), what=str(e.what),
                 target=str(e.target), phase=str(e.phase), t_s=float(e.t_s),
                 wall_s=float(e.wall_s), text=str(e.text)[:200])


_ENCODERS: dict[type, Callable[..., bytes]] = {
    VLState: encode_vl_state, SensorFrame: encode_sensors, Command: encode_cmd,
    AgentStatus: encode_status, TruthFrame: encode_truth,
    Clock: lambda c: encode_clock(c.tick, c.sim_time_s),
    Plan: lambda p: encode_vl_plan(p.waypoints, p.expanded, p.length_m, p.seconds),
    Event: encode_event,
}


def encode(msg) -> bytes:
    """Encode any message object (``Clock``, ``Plan`` or a ``dfcoa_net.state`` dataclass)."""
    return _ENCODERS[type(msg)](msg)


# --------------------------------------------------------------------------- decoding
def _agent(kind: str, agent_id: int, L: Limits, expect: int | None) -> None:
    check_scalar(kind, "agent_id", agent_id, 1, L.max_agents)
    if expect is not None and agent_id != expect:  # e.g. a frame for agent 2 on agent 1's key
        raise DecodeError(kind, "agent", f"agent_id {agent_id} on the key of agent {expect}")


def _vl_state(m: VLStateMsg, L: Limits, _expect) -> VLState:
    pose = unpack_array("vl_state", "pose", m.pose, F8, (3,))
    twist = unpack_array("vl_state", "twist", m.twist, F8, (2,))
    check_poses("vl_state", "pose", pose, L.max_abs_m)
    check_values("vl_state", "twist", twist, L.max_abs_rate)
    return VLState(m.tick, m.stamp_s, pose, twist, m.goal_reached, m.progress)


def _plan(m: PlanMsg, L: Limits, _expect) -> Plan:
    wp = unpack_array("vl_plan", "waypoints", m.waypoints, F8, ((0, L.max_waypoints), 2))
    check_values("vl_plan", "waypoints", wp, L.max_abs_m)
    return Plan(wp, m.expanded, m.length_m, m.seconds)


def _sensors(m: SensorsMsg, L: Limits, expect) -> SensorFrame:
    _agent("sensors", m.agent_id, L, expect)
    ranges = unpack_array("sensors", "ranges_m", m.ranges_m, F4, ((1, L.max_beams),))
    check_ranges("sensors", "ranges_m", ranges)
    odom = unpack_array("sensors", "odom_pose", m.odom_pose, F8, (3,))
    check_poses("sensors", "odom_pose", odom, L.max_abs_m)
    wheels = unpack_array("sensors", "wheel_speeds_radps", m.wheel_speeds_radps, F8, (2,))
    check_values("sensors", "wheel_speeds_radps", wheels, L.max_abs_rate)
    return SensorFrame(m.agent_id, m.tick, m.stamp_s, m.angle_min_rad, m.angle_increment_rad,
                       ranges, odom, wheels)


def _cmd(m: CmdMsg, L: Limits, expect) -> Command:
    _agent("cmd", m.agent_id, L, expect)
    for name in ("v_mps", "w_radps"):
        check_scalar("cmd", name, getattr(m, name), -L.max_abs_rate, L.max_abs_rate)
    return Command(m.agent_id, m.tick, m.seq, m.v_mps, m.w_radps, m.compute_s)


def _status(m: StatusMsg, L: Limits, expect) -> AgentStatus:
    _agent("status", m.agent_id, L, expect)
    pose = unpack_array("status", "pose_est", m.pose_est, F8, (3,))
    check_poses("status", "pose_est", pose, L.max_abs_m)
    cov = unpack_array("status", "cov", m.cov, F8, (3, 3))
    check_values("status", "cov", cov, L.max_abs_m**2)
    # MCL symmetrises its covariance; allow rounding, not a different matrix
    if np.max(np.abs(cov - cov.T)) > 1e-9 * max(1.0, float(np.max(np.abs(cov)))):
        raise DecodeError("status", "value", "cov is not symmetric")
    if np.any(np.diag(cov) < 0):
        raise DecodeError("status", "value", "cov has a negative variance")
    for name in ("e_x", "e_y"):
        check_scalar("status", name, getattr(m, name), -L.max_abs_m, L.max_abs_m)
    check_scalar("status", "n_particles", m.n_particles, 0, L.max_particles)
    nb = unpack_array("status", "neighbours", m.neighbours, F8, ((0, L.max_neighbours), 2))
    check_values("status", "neighbours", nb, L.max_abs_m)
    return AgentStatus(m.agent_id, m.tick, pose, cov, m.e_x, m.e_y, m.mode, m.n_particles, nb,
                       m.steer_rad, m.compute_s)


def _truth(m: TruthMsg, L: Limits, _expect) -> TruthFrame:
    poses = unpack_array("truth", "poses", m.poses, F8, ((1, L.max_agents), 3))
    n = poses.shape[0]  # the fleet size; every other array must agree with it
    check_poses("truth", "poses", poses, L.max_abs_m)
    twists = unpack_array("truth", "twists", m.twists, F8, (n, 2))
    check_values("truth", "twists", twists, L.max_abs_rate)
    alive = unpack_array("truth", "alive", m.alive, B1, (n,))
    idx = [i for i, _ in m.collisions]
    if any(i >= n for i in idx) or len(set(idx)) != len(idx):  # one event per robot per tick
        raise DecodeError("truth", "value", "collision index out of range or repeated")
    lat = unpack_array("truth", "latency_ms", m.latency_ms, F8, (n,))
    if not np.all(np.isnan(lat) | ((lat >= 0) & (lat <= 1e7))):
        raise DecodeError("truth", "range", "latency_ms must be nan or in [0, 1e7]")
    if not 0 <= m.deadline_misses <= n:
        raise DecodeError("truth", "range", "deadline_misses must be in [0, N]")
    return TruthFrame(m.tick, m.stamp_s, poses, twists, alive, [tuple(c) for c in m.collisions],
                      lat, int(m.deadline_misses))


_BUILDERS = dict(zip(KINDS[1:-1], (_vl_state, _plan, _sensors, _cmd, _status, _truth),
                     strict=True))


def decode(kind: str, data: bytes, limits: Limits = DEFAULT_LIMITS, *,
           agent_id: int | None = None):
    """Decode a ``kind`` payload (``KINDS``) received from the network; raises ``DecodeError``
    and nothing else. ``agent_id``: for per-agent keys, the id the key names (the payload must
    agree)."""
    if kind not in MODELS:
        raise DecodeError(str(kind)[:20], "kind", "unknown topic")
    try:
        obj = unpack(kind, data, unpack_limits(kind, limits))
        try:
            m = MODELS[kind].model_validate(obj)
        except ValidationError as exc:
            raise schema_error(kind, exc) from None
        if kind == "clock":
            return Clock(m.tick, m.sim_time_s)
        if kind == "event":
            return Event(m.source, m.what, m.target, m.phase, m.tick, m.t_s, m.wall_s, m.text)
        return _BUILDERS[kind](m, limits, agent_id)
    except DecodeError:
        raise
    except Exception as exc:  # noqa: BLE001 - a check that failed unexpectedly still only drops
        raise DecodeError(kind, "invalid", f"{type(exc).__name__}: {exc}"[:200]) from None


def decode_clock(data: bytes, limits: Limits = DEFAULT_LIMITS) -> Clock:
    return decode("clock", data, limits)


def decode_vl_state(data: bytes, limits: Limits = DEFAULT_LIMITS) -> VLState:
    return decode("vl_state", data, limits)


def decode_vl_plan(data: bytes, limits: Limits = DEFAULT_LIMITS) -> Plan:
    return decode("vl_plan", data, limits)


def decode_sensors(data: bytes, limits: Limits = DEFAULT_LIMITS,
                   agent_id: int | None = None) -> SensorFrame:
    return decode("sensors", data, limits, agent_id=agent_id)


def decode_cmd(data: bytes, limits: Limits = DEFAULT_LIMITS,
               agent_id: int | None = None) -> Command:
    return decode("cmd", data, limits, agent_id=agent_id)


def decode_status(data: bytes, limits: Limits = DEFAULT_LIMITS,
                  agent_id: int | None = None) -> AgentStatus:
    return decode("status", data, limits, agent_id=agent_id)


def decode_truth(data: bytes, limits: Limits = DEFAULT_LIMITS) -> TruthFrame:
    return decode("truth", data, limits)


def decode_event(data: bytes, limits: Limits = DEFAULT_LIMITS) -> Event:
    return decode("event", data, limits)
