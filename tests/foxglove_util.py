"""Decoding a Foxglove message with nothing but the schema that came with it, as Foxglove
does: a protobuf FileDescriptorSet, or JSON."""

from __future__ import annotations

import json

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def decode(schema_name: str, schema_encoding: str, schema_data: bytes, data: bytes):
    if schema_encoding == "jsonschema":
        return json.loads(data)
    assert schema_encoding == "protobuf", schema_encoding
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name)).FromString(
        data)
