"""The run's MCAP recording (``run.mcap``): every topic, schemas inside, readable when cut short.

Writing: one channel per Zenoh topic, message encoding ``msgpack``, one JSON-Schema schema per
message kind describing the map's fields, derived from the message's declaration in
``dfcoa_net.state`` (so the file is decodable with any msgpack library, without this code);
beside them, the same mission in Foxglove's schemas (``write_encoded``, ``dfcoa_net.viz.scene``)
and the files it was run from (``attach``: scenario.toml, the map). Log times are simulated
time, publish times the recorder's Unix time. Records are chunked (``chunk_size_b``) and zstd
compressed; chunks reach the file whole, so a killed recorder leaves a readable prefix (all but
its last chunk, at most ``chunk_size_b`` of data) and a full disk leaves a file that can still
be finished (``_Spool``).

Reading: ``read_messages`` yields (topic, kind, log_time_ns, payload) in file order and stops
quietly at a truncated tail.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from dfcoa_net.net.schema import Array, Bool, Float, Int, OneOf, Ref, Rows, Spec, Text, Word
from dfcoa_net.net.validate import SCHEMA_VERSION
from dfcoa_net.state import MESSAGE_TYPES


def _dim(d) -> str:
    if isinstance(d, Ref):
        return f"len({d.field})" if d.axis == 0 else f"{d.field}.shape[{d.axis}]"
    if isinstance(d, tuple):
        return f"{d[0]}..{d[1]}"
    return f"0..{d}" if isinstance(d, str) else str(d)


def _bounds(spec: Int | Float) -> dict:
    """``minimum``/``maximum`` where numeric and finite (a named bound is a ``Limits``)."""
    return {key: b for key, b in (("minimum", spec.lo), ("maximum", spec.hi))
            if isinstance(b, int | float) and math.isfinite(b)}


def _field_schema(spec: Spec) -> dict:
    """The JSON Schema of one field as it appears in the msgpack map."""
    match spec:
        case Int():
            return {"type": "integer", **_bounds(spec)}
        case Float():
            return {"type": "number", **_bounds(spec)}
        case Bool():
            return {"type": "boolean"}
        case Word():
            return {"type": "string", "pattern": spec.pattern}
        case Text():
            return {"type": "string", "maxLength": spec.max_len}
        case OneOf():
            return {"type": "string", "enum": list(spec.choices)}
        case Rows():
            cols = [_field_schema(c) for c in spec.columns]
            return {"type": "array", "items": {"type": "array", "prefixItems": cols,
                                               "minItems": len(cols), "maxItems": len(cols)}}
        case Array():
            shape = ", ".join(map(_dim, spec.shape)) + ("," if len(spec.shape) == 1 else "")
            return {"type": "object", "description": f"little-endian array, shape ({shape})",
                    "properties": {"dtype": {"const": spec.dtype},
                                   "shape": {"type": "array", "items": {"type": "integer"},
                                             "minItems": len(spec.shape),
                                             "maxItems": len(spec.shape)},
                                   "data": {"type": "string", "contentEncoding": "binary"}},
                    "required": ["dtype", "shape", "data"], "additionalProperties": False}
    raise TypeError(f"no JSON schema for {spec!r}")


_TYPES = {cls.__wire__.kind: cls for cls in MESSAGE_TYPES}


def schema_json(kind: str) -> bytes:
    """The JSON Schema of a ``kind`` message's msgpack map, from its declaration in
    ``dfcoa_net.state`` (docs/design.md section 2)."""
    fields = {name: _field_schema(spec) for name, spec in _TYPES[kind].__wire__.fields}
    props = {"v": {"const": SCHEMA_VERSION}, "k": {"const": kind}, **fields}
    return json.dumps({"title": f"dfcoa.{kind}", "type": "object", "properties": props,
                       "required": list(props), "additionalProperties": False},
                      sort_keys=True).encode()


_MAX_NS = 2**63 - 1


class _Spool:
    """The stream the MCAP writer writes to: records gather in memory and reach the file only
    whole, at ``flush``; a flush that fails (a full disk) is cut back to the last whole record,
    so the file always ends on a record boundary and can be finished later."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.buf = bytearray()
        self.pos = 0  # bytes written through this stream: the writer's offsets
        self.on_disk = 0  # of those, the ones safely in the file

    def write(self, data) -> int:
        self.buf += data
        self.pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        view = memoryview(self.buf)
        done = 0
        try:
            while done < len(view):
                done += os.write(self.fd, view[done:])
        except OSError:
            os.ftruncate(self.fd, self.on_disk)  # drop the torn tail
            os.lseek(self.fd, self.on_disk, os.SEEK_SET)
            raise
        finally:
            view.release()
        self.on_disk += len(self.buf)
        self.buf.clear()

    def close(self) -> None:
        os.close(self.fd)


class McapLog:
    """The writer of one MCAP file. ``write`` raises ``OSError`` when the disk is full; the
    records up to the last successful flush stay whole, the rest wait in memory, and ``close``
    still finishes the file once there is room (the recorder frees its disk reserve first)."""

    def __init__(self, path: Path, flush_every: int = 200, chunk_size_b: int = 256 * 1024):
        self.path = Path(path)
        self._fh = _Spool(self.path)
        # 256 KiB chunks: about 3 s of a 4-agent lockstep run in both schemas (measured on
        # scenario1), the most a killed recorder loses; zstd: a third of the unchunked size
        self._w = Writer(self._fh, chunk_size=chunk_size_b, compression=CompressionType.ZSTD,
                         use_chunking=True, use_statistics=True)
        self._w.start(profile="", library="dfcoa-net")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._n = 0
        self._flush_every = flush_every
        self._closed = False

    def write(self, topic: str, kind: str, payload: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """One wire message (msgpack) on its Zenoh topic."""
        if kind not in self._schemas:
            self._schemas[kind] = self._w.register_schema(f"dfcoa.{kind}", "jsonschema",
                                                          schema_json(kind))
        if topic not in self._channels:
            self._channels[topic] = self._w.register_channel(topic, "msgpack",
                                                             self._schemas[kind])
        self._add(topic, payload, log_time_ns, publish_time_ns)

    def write_encoded(self, topic: str, enc, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """One message already encoded with its own schema (``viz.scene.Encoded``: a
        Foxglove protobuf message, or JSON)."""
        if enc.schema_name not in self._schemas:
            self._schemas[enc.schema_name] = self._w.register_schema(
                enc.schema_name, enc.schema_encoding, enc.schema_data)
        if topic not in self._channels:
            self._channels[topic] = self._w.register_channel(
                topic, enc.message_encoding, self._schemas[enc.schema_name])
        self._add(topic, enc.data, log_time_ns, publish_time_ns)

    def _add(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None):
        # MCAP times are unsigned 64-bit: a time outside would break the chunk it is in
        log_ns = min(max(int(log_time_ns), 0), _MAX_NS)
        pub_ns = log_ns if publish_time_ns is None else min(max(int(publish_time_ns), 0), _MAX_NS)
        self._w.add_message(self._channels[topic], log_ns, data, pub_ns)
        self._n += 1
        if self._n % self._flush_every == 0:
            self._fh.flush()

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream",
               log_time_ns: int = 0) -> None:
        """A file of the run (its scenario.toml, its map) inside the recording."""
        self._w.add_attachment(log_time_ns, log_time_ns, name, media_type, data)
        self._fh.flush()

    def metadata(self, name: str, values: dict[str, str]) -> None:
        """A named string map (the run's mode, the recorder's drop count, ...)."""
        self._w.add_metadata(name, {k: str(v) for k, v in values.items()})
        self._fh.flush()

    def close(self) -> None:
        """Finish the file: its summary and footer (readable by any MCAP reader)."""
        if not self._closed:
            self._closed = True
            try:
                self._w.finish()
                self._fh.flush()
            finally:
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


def read_attachments(path: Path) -> dict[str, bytes]:
    """Every attachment by name (the files the run was started from)."""
    return {rec.name: bytes(rec.data) for rec in _records(path) if isinstance(rec, Attachment)}


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """Every metadata record by name (a later record of the same name wins)."""
    return {rec.name: dict(rec.metadata) for rec in _records(path) if isinstance(rec, Metadata)}


def _wire_records(path: Path) -> Iterator[tuple[str, str, Message]]:
    """(topic, kind, record) of every wire message (msgpack) in file order."""
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    for rec in _records(path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec.name.removeprefix("dfcoa.")
        elif isinstance(rec, Channel) and rec.message_encoding == "msgpack":
            channels[rec.id] = (rec.topic, rec.schema_id)
        elif isinstance(rec, Message) and rec.channel_id in channels:
            topic, schema_id = channels[rec.channel_id]
            yield topic, schemas.get(schema_id, ""), rec


def read_messages(path: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, kind, log_time_ns, payload) of the wire messages (msgpack) in file order; a
    truncated tail ends the iteration."""
    for topic, kind, rec in _wire_records(path):
        yield topic, kind, rec.log_time, rec.data


def received_span(path: Path, kind: str) -> tuple[int, int] | None:
    """When the recorder received the first and the last wire message of ``kind`` (their
    publish times, Unix ns); None when there is none. A benchmark reads start-up and run time
    off a recording this way, not off anybody's log."""
    times = [rec.publish_time for _t, k, rec in _wire_records(path) if k == kind]
    return (times[0], times[-1]) if times else None
