"""The run's MCAP recording (``run.mcap``): every topic, schemas inside, readable when cut short.

Writing: one channel per Zenoh topic, message encoding ``msgpack``, one JSON-Schema schema per
message kind describing the map's fields (so the file is decodable with any msgpack library,
without this code). Records are written unchunked and the file is flushed every
``flush_every`` messages, so a killed recorder leaves a readable prefix.

Reading: ``read_messages`` yields (topic, kind, log_time_ns, payload) in file order and stops
quietly at a truncated tail.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

_ARRAY = {"type": "object", "description": "little-endian array",
          "properties": {"dtype": {"type": "string"}, "shape": {"type": "array"},
                         "data": {"type": "string", "contentEncoding": "binary"}}}
_NUM, _INT, _BOOL, _STR = ({"type": "number"}, {"type": "integer"}, {"type": "boolean"},
                           {"type": "string"})
_FIELDS: dict[str, dict[str, dict]] = {
    "clock": {"tick": _INT, "sim_time_s": _NUM},
    "vl_state": {"tick": _INT, "stamp_s": _NUM, "pose": _ARRAY, "twist": _ARRAY,
                 "goal_reached": _BOOL, "progress": _NUM},
    "vl_plan": {"waypoints": _ARRAY, "expanded": _INT, "length_m": _NUM, "seconds": _NUM},
    "sensors": {"agent_id": _INT, "tick": _INT, "stamp_s": _NUM, "angle_min_rad": _NUM,
                "angle_increment_rad": _NUM, "ranges_m": _ARRAY, "odom_pose": _ARRAY,
                "wheel_speeds_radps": _ARRAY},
    "cmd": {"agent_id": _INT, "tick": _INT, "seq": _INT, "v_mps": _NUM, "w_radps": _NUM,
            "compute_s": _NUM},
    "status": {"agent_id": _INT, "tick": _INT, "pose_est": _ARRAY, "cov": _ARRAY, "e_x": _NUM,
               "e_y": _NUM, "mode": _STR, "n_particles": _INT, "neighbours": _ARRAY,
               "steer_rad": _NUM, "compute_s": _NUM},
    "truth": {"tick": _INT, "stamp_s": _NUM, "poses": _ARRAY, "twists": _ARRAY,
              "alive": _ARRAY, "collisions": {"type": "array"}, "latency_ms": _ARRAY,
              "deadline_misses": _INT},
    "event": {"t_s": _NUM, "what": _STR, "detail": _STR},
}


def schema_json(kind: str) -> bytes:
    props = {"v": _INT, "k": {"const": kind}, **_FIELDS[kind]}
    return json.dumps({"title": f"dfcoa.{kind}", "type": "object", "properties": props,
                       "required": list(props), "additionalProperties": False},
                      sort_keys=True).encode()


class McapLog:
    def __init__(self, path: Path, flush_every: int = 200):
        self._fh = open(path, "wb")  # noqa: SIM115 - held open for the recorder's lifetime
        self._w = Writer(self._fh, use_chunking=False, use_statistics=True)
        self._w.start(profile="", library="dfcoa-net")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._n = 0
        self._flush_every = flush_every
        self._closed = False

    def write(self, topic: str, kind: str, payload: bytes, log_time_ns: int) -> None:
        if kind not in self._schemas:
            self._schemas[kind] = self._w.register_schema(f"dfcoa.{kind}", "jsonschema",
                                                          schema_json(kind))
        if topic not in self._channels:
            self._channels[topic] = self._w.register_channel(topic, "msgpack",
                                                             self._schemas[kind])
        self._w.add_message(self._channels[topic], log_time_ns, payload, log_time_ns)
        self._n += 1
        if self._n % self._flush_every == 0:
            self._fh.flush()

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """A named string map (the run's mode, the recorder's drop count, ...)."""
        self._w.add_metadata(name, {k: str(v) for k, v in values.items()})
        self._fh.flush()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._w.finish()
            self._fh.close()


def _records(path: Path) -> Iterator[object]:
    """Every record in file order, read as a stream (no summary needed): a killed recorder's
    file has no footer and may end mid-record; everything before the cut is still there."""
    with open(path, "rb") as fh:
        records = StreamReader(fh, record_size_limit=64 << 20).records
        while True:
            try:
                yield next(records)
            except StopIteration:
                return
            except Exception:  # noqa: BLE001 - the file ends mid-record
                return


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """Every metadata record by name (a later record of the same name wins)."""
    return {rec.name: dict(rec.metadata) for rec in _records(path) if isinstance(rec, Metadata)}


def read_messages(path: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, kind, log_time_ns, payload) in file order; a truncated tail ends the iteration."""
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    for rec in _records(path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec.name.removeprefix("dfcoa.")
        elif isinstance(rec, Channel):
            channels[rec.id] = (rec.topic, rec.schema_id)
        elif isinstance(rec, Message) and rec.channel_id in channels:
            topic, schema_id = channels[rec.channel_id]
            yield topic, schemas.get(schema_id, ""), rec.log_time, rec.data
