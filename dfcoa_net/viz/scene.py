"""The fleet as Foxglove sees it: the fleet's wire messages turned into Foxglove's well-known
schemas (docs/design.md section 9, "Foxglove").

Pure: no Zenoh, no files. ``FleetScene.start`` gives the map as a ``foxglove.Grid``; ``on(kind,
msg)`` turns one decoded message into what Foxglove draws (``Out``: topic, message, log time):

- ``truth``: ``/tf`` (``FrameTransforms`` map -> ugvN), ``/fleet`` (``SceneUpdate``: each body,
  its heading and its name; a body in collision is red, a dead one grey), ``/ugvN/pose``
  (``PoseInFrame``) and, with the VL state of the same tick, ``/metrics`` (JSON: the formation
  centroid error E_c, Eq. 6, and the shape error E_s, Eq. 7, of this tick, the nearest two
  bodies, the worst latency);
- ``vl_state``: the VL's frame and, in ``/formation``, the VL and every slot of this tick's
  (adapted) formation, p_i* = p_v + R(theta_v) s_i;
- ``vl_plan``: ``/plan``, the VL's path as a line (only when it changes);
- ``sensors``: ``/ugvN/scan``, a ``LaserScan`` in the robot's frame;
- ``status``: ``/ugvN/estimate``, the MCL estimate as a ``PoseInFrame``;
- ``event``: ``/events`` as ``foxglove.Log``.

Log times are simulated time (tick x dt_s, from epoch 0), so a lockstep recording replays at
the real pace; ``encode`` gives what a writer needs (schema and bytes) for either kind of
message.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass

import numpy as np
from foxglove import messages as fm

from dfcoa_net.control.formation import adapted_offsets, column_offsets, slot_targets
from dfcoa_net.fleet import Setup
from dfcoa_net.metrics.core import centroids, fce, fse
from dfcoa_net.metrics.risk import vehicle_pair_terms

METRICS_TOPIC = "/metrics"
# the per-tick figures on /metrics (JSON): units in the names, as in metrics.json
METRICS_SCHEMA = {
    "title": "dfcoa.tick_metrics", "type": "object",
    "properties": {
        "tick": {"type": "integer"}, "t_s": {"type": "number"},
        "fce_m": {"type": "number", "description": "formation centroid error E_c (Eq. 6)"},
        "fse_m": {"type": "number", "description": "formation shape error E_s (Eq. 7)"},
        "min_centre_distance_m": {"type": "number",
                                  "description": "nearest two robots, centre to centre"},
        "min_body_gap_m": {"type": "number", "description": "nearest two robots, body to body"},
        "latency_max_ms": {"type": "number", "description": "sensors -> command, worst agent"},
        "deadline_misses": {"type": "integer"}, "alive": {"type": "integer"},
        "collisions": {"type": "integer"}},
}


@dataclass(frozen=True)
class Encoded:
    """One message as a writer stores it: its schema and its bytes."""

    schema_name: str
    schema_encoding: str  # protobuf | jsonschema
    schema_data: bytes
    message_encoding: str  # protobuf | json
    data: bytes


def encode(msg) -> Encoded:
    """A Foxglove message (protobuf) or a ``/metrics`` dict (JSON) as schema and bytes."""
    if isinstance(msg, dict):
        return Encoded("dfcoa.tick_metrics", "jsonschema", _METRICS_SCHEMA_BYTES, "json",
                       json.dumps(msg, allow_nan=False).encode())
    s = msg.get_schema()
    return Encoded(s.name, s.encoding, bytes(s.data), "protobuf", bytes(msg.encode()))


_METRICS_SCHEMA_BYTES = json.dumps(METRICS_SCHEMA, sort_keys=True).encode()


def robot_colour(i: int) -> tuple[float, float, float]:
    """Agent ``i``'s colour (0-based): the plots' own (``rundir.plotstyle``), so that a robot
    has one colour in Foxglove, in plots/ and in the GIF."""
    from dfcoa_net.rundir.plotstyle import robot_styles

    return tuple(float(c) for c in robot_styles(i + 1)[i]["color"][:3])


def _ts(t_s: float) -> fm.Timestamp:
    sec = math.floor(t_s)
    return fm.Timestamp(sec=int(sec), nsec=int(round((t_s - sec) * 1e9)) % 1_000_000_000)


def _quat(yaw: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(x: float, y: float, yaw: float, z: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=z), orientation=_quat(yaw))


def _colour(rgb, a: float = 1.0) -> fm.Color:
    return fm.Color(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=a)


GREY, RED, VL_COLOUR = (0.55, 0.55, 0.55), (0.9, 0.1, 0.1), (0.1, 0.1, 0.1)


class FleetScene:
    """What Foxglove draws of one mission; ``on`` is called with every decoded message."""

    def __init__(self, setup: Setup):
        sc = setup.scenario
        self.setup, self.dt_s, self.n = setup, sc.dt_s, setup.n_agents
        self.radius_m = sc.robot.body_radius_m
        self.offsets = np.asarray(setup.offsets, dtype=float)
        self.column = column_offsets(self.offsets, sc.formation.spacing_m)
        self.colours = [robot_colour(i) for i in range(self.n)]
        self._vl: dict[int, object] = {}  # VL state by tick, until the truth of its tick
        self._plan: tuple[bytes, fm.SceneUpdate] | None = None  # the newest: waypoints, line
        self.t_ns = 0  # the newest simulated time seen
        # the last tick a mission can have, with the freshness horizon's slack: beyond it a
        # message is forged or broken, and drawn nowhere
        self.last_tick = sc.n_ticks + 100

    def time_ns(self, tick: int) -> int:
        return int(round(tick * self.dt_s * 1e9))

    def log_time_ns(self, msg) -> int | None:
        """A message's simulated time: its tick's, the newest seen for a message without one
        (a plan, telemetry), None for a tick the mission cannot have (forged or broken: drawn
        nowhere, and it moves no clock)."""
        tick = getattr(msg, "tick", None)
        if not isinstance(tick, int):
            return self.t_ns
        if not 0 <= tick <= self.last_tick:
            return None
        self.t_ns = max(self.t_ns, self.time_ns(tick))
        return self.time_ns(tick)

    # ------------------------------------------------------------------ the map
    @functools.cached_property
    def map_grid(self) -> fm.Grid:
        """The occupancy grid in the map frame, built once: obstacles dark, unknown mid grey,
        free white (RGBA cells, row 0 at the bottom as in ``OccupancyGrid``)."""
        g = self.setup.grid
        rgba = np.full(g.blocked.shape + (4,), 245, dtype=np.uint8)
        rgba[g.blocked] = (40, 40, 40, 255)
        if g.unknown is not None:
            rgba[g.unknown] = (150, 150, 150, 255)
        rows, cols = g.blocked.shape
        u8 = fm.PackedElementFieldNumericType.Uint8
        fields = [fm.PackedElementField(name=c, offset=k, type=u8)
                  for k, c in enumerate(("red", "green", "blue", "alpha"))]
        return fm.Grid(timestamp=_ts(0.0), frame_id="map",
                       pose=_pose(g.origin_xy[0], g.origin_xy[1], 0.0, z=-0.01),
                       column_count=cols, cell_size=fm.Vector2(x=g.resolution_m,
                                                               y=g.resolution_m),
                       row_stride=cols * 4, cell_stride=4, fields=fields, data=rgba.tobytes())

    def start(self) -> list[tuple[str, object, int]]:
        """What a recording opens with, and a live view sends again: the map and the newest
        plan (the one the fleet set out with, until the leader sends another)."""
        if self._plan is None:
            self._plan_out(self.setup.plan.waypoints, 0)
        return [("/map", self.map_grid, 0), ("/plan", self._plan[1], 0)]

    # ------------------------------------------------------------------ messages
    def on(self, kind: str, msg) -> list[tuple[str, object, int]]:
        """What Foxglove draws of one message (nothing for an implausible tick)."""
        t_ns = self.log_time_ns(msg)
        return [] if t_ns is None else self.draw(kind, msg, t_ns)

    def draw(self, kind: str, msg, t_ns: int) -> list[tuple[str, object, int]]:
        """``on`` with the message's log time already known (``log_time_ns``)."""
        match kind:
            case "truth":
                return self._truth(msg, t_ns)
            case "vl_state":
                self._vl[msg.tick] = msg
                return self._vl_out(msg, t_ns)
            case "vl_plan":
                return self._plan_out(msg.waypoints, t_ns)
            case "sensors":
                return [self._scan(msg, t_ns)]
            case "status":
                return [(f"/ugv{msg.agent_id}/estimate", fm.PoseInFrame(
                    timestamp=_ts(t_ns / 1e9), frame_id="map",
                    pose=_pose(*msg.pose_est)), t_ns)]
            case "event":
                return [("/events", self._log(msg, t_ns), t_ns)]
        return []

    def _truth(self, m, t_ns: int) -> list[tuple[str, object, int]]:
        ts = _ts(t_ns / 1e9)
        hit = {i for i, _ in m.collisions}
        tfs, entities, out = [], [], []
        for i, (x, y, yaw) in enumerate(np.asarray(m.poses, dtype=float)):
            frame = f"ugv{i + 1}"
            tfs.append(fm.FrameTransform(
                timestamp=ts, parent_frame_id="map", child_frame_id=frame,
                translation=fm.Vector3(x=float(x), y=float(y), z=0.0),
                rotation=_quat(yaw)))
            rgb = RED if i in hit else (self.colours[i] if m.alive[i] else GREY)
            entities.append(self._body(frame, ts, rgb, self.radius_m))
            out.append((f"/{frame}/pose", fm.PoseInFrame(timestamp=ts, frame_id="map",
                                                          pose=_pose(x, y, yaw)), t_ns))
        out[:0] = [("/tf", fm.FrameTransforms(transforms=tfs), t_ns),
                   ("/fleet", fm.SceneUpdate(entities=entities), t_ns)]
        vl = self._vl.pop(m.tick, None)
        for old in [k for k in self._vl if k < m.tick]:
            del self._vl[old]
        if vl is not None:
            out.append((METRICS_TOPIC, self.tick_metrics(m, vl), t_ns))
        return out

    def _body(self, frame: str, ts, rgb, radius_m: float) -> fm.SceneEntity:
        """A robot in its own frame: the body, an arrow ahead, its name above."""
        return fm.SceneEntity(
            timestamp=ts, frame_id=frame, id=frame, frame_locked=True,
            lifetime=fm.Duration(sec=1, nsec=0),
            cylinders=[fm.CylinderPrimitive(pose=_pose(0, 0, 0, z=0.1), size=fm.Vector3(
                x=2 * radius_m, y=2 * radius_m, z=0.2), color=_colour(rgb, 0.9))],
            arrows=[fm.ArrowPrimitive(pose=_pose(0, 0, 0, z=0.22), shaft_length=radius_m,
                                      shaft_diameter=0.05, head_length=0.12,
                                      head_diameter=0.12, color=_colour((1, 1, 1)))],
            texts=[fm.TextPrimitive(pose=_pose(0, 0, 0, z=0.5), billboard=True, font_size=14,
                                    scale_invariant=True, color=_colour((0, 0, 0)),
                                    text=frame)])

    def slots(self, vl) -> np.ndarray:
        """(N, 2) map-frame slots of this tick's formation (its adapted shape)."""
        return slot_targets(vl.pose, adapted_offsets(self.offsets, self.column,
                                                     vl.lateral_scale, vl.column))

    def _vl_out(self, vl, t_ns: int) -> list[tuple[str, object, int]]:
        ts = _ts(t_ns / 1e9)
        x, y, th = (float(v) for v in vl.pose)
        spheres = [fm.SpherePrimitive(pose=_pose(sx, sy, 0, z=0.02),
                                      size=fm.Vector3(x=0.18, y=0.18, z=0.04),
                                      color=_colour(self.colours[i], 0.8))
                   for i, (sx, sy) in enumerate(self.slots(vl))]
        entity = fm.SceneEntity(
            timestamp=ts, frame_id="map", id="formation", lifetime=fm.Duration(sec=1, nsec=0),
            spheres=spheres,
            arrows=[fm.ArrowPrimitive(pose=_pose(x, y, th, z=0.05), shaft_length=0.5,
                                      shaft_diameter=0.08, head_length=0.25, head_diameter=0.25,
                                      color=_colour(VL_COLOUR))],
            texts=[fm.TextPrimitive(pose=_pose(x, y, 0, z=0.6), billboard=True, font_size=14,
                                    scale_invariant=True, color=_colour(VL_COLOUR),
                                    text="VL")])
        tf = fm.FrameTransform(timestamp=ts, parent_frame_id="map", child_frame_id="vl",
                               translation=fm.Vector3(x=x, y=y, z=0.0),
                               rotation=_quat(th))
        return [("/formation", fm.SceneUpdate(entities=[entity]), t_ns),
                ("/tf", fm.FrameTransforms(transforms=[tf]), t_ns)]

    def _plan_out(self, waypoints, t_ns: int) -> list[tuple[str, object, int]]:
        """The plan as a line, when it differs from the last one (the leader republishes)."""
        wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        if self._plan is not None and wp.tobytes() == self._plan[0]:
            return []
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=0.06,
                                points=[fm.Point3(x=float(px), y=float(py), z=0.01)
                                        for px, py in wp], color=_colour((0.15, 0.35, 0.9)))
        msg = fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=_ts(t_ns / 1e9), frame_id="map", id="plan", lines=[line])])
        self._plan = (wp.tobytes(), msg)
        return [("/plan", msg, t_ns)]

    def _scan(self, m, t_ns: int) -> tuple[str, object, int]:
        ranges = np.asarray(m.ranges_m, dtype=float)
        end = m.angle_min_rad + m.angle_increment_rad * (len(ranges) - 1)
        return (f"/ugv{m.agent_id}/scan", fm.LaserScan(
            timestamp=_ts(t_ns / 1e9), frame_id=f"ugv{m.agent_id}", pose=_pose(0, 0, 0),
            start_angle=float(m.angle_min_rad), end_angle=float(end),
            ranges=[float(r) for r in ranges]), t_ns)

    @staticmethod
    def _log(e, t_ns: int) -> fm.Log:
        level = fm.LogLevel.Warning if e.phase in ("start", "down") else fm.LogLevel.Info
        text = f"{e.what} {e.phase} {e.target}" + (f": {e.text}" if e.text else "")
        return fm.Log(timestamp=_ts(t_ns / 1e9), level=level, message=text, name=e.source)

    def tick_metrics(self, truth, vl) -> dict:
        """The figures of one tick (see ``METRICS_SCHEMA``); nan-free: a missing figure is
        left out, not written as nan (JSON has no nan)."""
        xy = np.asarray(truth.poses, dtype=float)[:, :2]
        live = np.asarray(truth.alive, dtype=bool) & np.isfinite(xy).all(axis=1)
        out = {"tick": int(truth.tick), "t_s": truth.tick * self.dt_s,
               "alive": int(live.sum()), "collisions": len(truth.collisions),
               "deadline_misses": int(truth.deadline_misses)}
        if live.any():  # Eq. 6 and 7 as metrics.json computes them, for this one tick
            pos, slots, one = xy[None], self.slots(vl)[None], live[None]
            c, c_star = centroids(pos, slots, one)
            out["fce_m"] = float(fce(c, c_star)[0][0])
            out["fse_m"] = float(fse(pos, slots, c, c_star, one)[0])
        nearest = float(vehicle_pair_terms(xy[None], live[None])[0][0])
        if np.isfinite(nearest):  # two live robots at least
            out["min_centre_distance_m"] = nearest
            out["min_body_gap_m"] = nearest - 2 * self.radius_m
        lat = truth.latency_ms
        if lat is not None and np.isfinite(lat).any():
            out["latency_max_ms"] = float(np.nanmax(lat))
        return out
