"""run.mcap: schemas inside, messages back in order, and a cut-short file still reads."""

from __future__ import annotations

import json

import msgpack
import numpy as np
import pytest

from dfcoa_net.net import messages
from dfcoa_net.rundir.mcap_log import McapLog, read_messages, read_metadata, schema_json
from dfcoa_net.state import Clock, Command, Event


def _write(path, n):
    log = McapLog(path, flush_every=5)
    log.metadata("dfcoa.run", {"mode": "lockstep", "agents": 2})
    payloads = [messages.encode(Command(1 + i % 2, i, i, 0.1 * i, 0.0, 0.0))
                for i in range(n)]
    for i, p in enumerate(payloads):
        log.write(f"dfcoa/t/ugv/{1 + i % 2}/cmd", "cmd", p, 1_000 + i)
    log.write("dfcoa/t/world/clock", "clock", messages.encode(Clock(3, 0.3)), 99_999)
    log.close()
    return payloads


def test_round_trip_with_schemas_and_metadata(tmp_path):
    path = tmp_path / "run.mcap"
    payloads = _write(path, 40)
    got = list(read_messages(path))
    assert [g[3] for g in got[:-1]] == payloads and got[-1][1] == "clock"
    assert {g[0] for g in got[:-1]} == {"dfcoa/t/ugv/1/cmd", "dfcoa/t/ugv/2/cmd"}
    assert [g[2] for g in got[:3]] == [1000, 1001, 1002]
    assert read_metadata(path)["dfcoa.run"] == {"mode": "lockstep", "agents": "2"}
    # without this code: the payload is a plain msgpack map, its schema a JSON schema
    first = msgpack.unpackb(got[0][3])
    assert first["k"] == "cmd" and first["tick"] == 0
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        schema = next(s for s in make_reader(fh).get_summary().schemas.values()
                      if s.name == "dfcoa.cmd")
    props = json.loads(schema.data)["properties"]
    assert set(props) == set(first) and schema.encoding == "jsonschema"


def test_a_truncated_file_reads_its_prefix(tmp_path):
    path = tmp_path / "run.mcap"
    payloads = _write(path, 60)
    data = path.read_bytes()
    counts = []
    for cut in np.linspace(100, len(data) - 1, 25).astype(int):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        got = [g[3] for g in read_messages(part)]
        assert got == payloads[: len(got)] or (len(got) == len(payloads) + 1)
        counts.append(len(got))
    assert counts == sorted(counts) and counts[-1] >= 60 and counts[0] == 0


@pytest.mark.parametrize("kind", messages.KINDS)
def test_every_schema_lists_exactly_the_declared_fields(kind):
    schema = json.loads(schema_json(kind))
    declared = ["v", "k", *(name for name, _ in messages.TYPES[kind].__wire__.fields)]
    assert schema["required"] == declared and set(schema["properties"]) == set(declared)
    assert schema["properties"]["k"] == {"const": kind} and not schema["additionalProperties"]


def test_the_event_schema_matches_an_event():
    payload = msgpack.unpackb(messages.encode(Event("world", "presence", "agent_1", "down", 3,
                                                    0.3, 1.7e9)))
    schema = json.loads(schema_json("event"))
    assert list(payload) == schema["required"]
    assert payload["phase"] in schema["properties"]["phase"]["enum"]
    assert schema["properties"]["tick"]["type"] == "integer"
    assert json.loads(schema_json("sensors"))["properties"]["ranges_m"]["properties"][
        "dtype"] == {"const": "<f4"}


def test_a_time_out_of_range_is_clamped_not_a_broken_file(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLog(path)
    p = messages.encode(Clock(3, 0.3))
    log.write("dfcoa/t/world/clock", "clock", p, 2**70, -5)
    log.write("dfcoa/t/world/clock", "clock", p, -1)
    log.close()
    assert [g[2] for g in read_messages(path)] == [2**63 - 1, 0]
