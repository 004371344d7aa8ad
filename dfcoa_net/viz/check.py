"""Reading a recording as Foxglove does, here: ``dfcoa-net mcap`` (docs/design.md section 9,
"Foxglove").

``channels`` lists every channel with its schema and how many of its messages decode with
nothing but the schema the file carries (protobuf through ``mcap-protobuf-support``, JSON as
JSON); ``snapshot`` draws, from those decoded messages alone, what Foxglove's 3D panel shows at
one moment: the ``foxglove.Grid`` map, the VL's plan, every body of ``/fleet`` and every
``LaserScan`` placed through the ``/tf`` transforms of its frame, and the formation's slots.
It reads only the Foxglove channels, never the fleet's own wire messages.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def channels(path: Path) -> list[dict]:
    """Per channel: topic, schema name, message encoding, messages, decoded."""
    counts, decoded, info, decoders = Counter(), Counter(), {}, {}
    factory = DecoderFactory()
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            counts[channel.topic] += 1
            info[channel.topic] = (schema.name if schema else "", channel.message_encoding)
            if channel.id not in decoders:
                decoders[channel.id] = _decoder(factory, channel.message_encoding, schema)
            try:
                decoders[channel.id](message.data)
                decoded[channel.topic] += 1
            except Exception:  # noqa: BLE001 - a message that does not decode is counted
                pass
    return [{"topic": t, "schema": info[t][0], "encoding": info[t][1], "messages": counts[t],
             "decoded": decoded[t]} for t in sorted(counts)]


def _decoder(factory: DecoderFactory, encoding: str, schema):
    """The decoding Foxglove would apply: protobuf from the file's own descriptor set, JSON;
    msgpack (the fleet's wire channels, which Foxglove leaves alone) with msgpack."""
    if encoding == "json":
        return json.loads
    if encoding == "msgpack":
        import msgpack

        return msgpack.unpackb
    return factory.decoder_for(encoding, schema) or _undecodable


def _undecodable(_data: bytes):
    raise ValueError("no decoder for this encoding")


def _entities(topics: dict, topic: str) -> list:
    """The entities of a topic's newest SceneUpdate (none before its first)."""
    return list(topics[topic].entities) if topic in topics else []


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _at(path: Path, at_ns: int) -> dict:
    """The newest Foxglove message of each topic at ``at_ns`` (each frame's newest transform)."""
    latest, tf, decoders = {}, {}, {}
    factory = DecoderFactory()
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
            if channel.message_encoding != "protobuf":
                continue
            if message.log_time > at_ns:
                break
            if channel.id not in decoders:
                decoders[channel.id] = _decoder(factory, channel.message_encoding, schema)
            dec = decoders[channel.id](message.data)
            if channel.topic == "/tf":
                for t in dec.transforms:
                    tf[t.child_frame_id] = t
            else:
                latest[channel.topic] = dec
    return {"topics": latest, "tf": tf}


def snapshot(path: Path, at_s: float, out_png: Path) -> dict:
    """Draw the scene at ``at_s`` simulated seconds into ``out_png``; returns what it drew
    (robots, scans, scan points, slots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    got = _at(path, int(at_s * 1e9))
    topics, tf = got["topics"], got["tf"]
    if "/map" not in topics:
        raise ValueError(f"{path}: no /map (foxglove.Grid) channel: recorded without Foxglove")
    g = topics["/map"]
    rgba = np.frombuffer(g.data, np.uint8).reshape(-1, g.column_count, 4)
    x0, y0 = g.pose.position.x, g.pose.position.y
    extent = (x0, x0 + g.column_count * g.cell_size.x, y0, y0 + rgba.shape[0] * g.cell_size.y)
    fig, ax = plt.subplots(figsize=(8, 8 * rgba.shape[0] / rgba.shape[1] + 0.5), dpi=100)
    ax.imshow(rgba, origin="lower", extent=extent, interpolation="nearest")
    drawn = {"robots": 0, "scans": 0, "scan_points": 0, "slots": 0}
    for ent in _entities(topics, "/plan"):
        for line in ent.lines:
            ax.plot([p.x for p in line.points], [p.y for p in line.points], "-", lw=1.2,
                    color="#2659e6", label="VL plan")
    for ent in _entities(topics, "/formation"):
        ax.scatter([s.pose.position.x for s in ent.spheres],
                   [s.pose.position.y for s in ent.spheres], s=18, marker="x", color="k",
                   label="slots", zorder=3)
        drawn["slots"] = len(ent.spheres)
    for topic, scan in topics.items():
        if not topic.endswith("/scan") or scan.frame_id not in tf:
            continue
        t = tf[scan.frame_id]
        r = np.asarray(scan.ranges)
        a = np.linspace(scan.start_angle, scan.end_angle, len(r)) + _yaw(t.rotation)
        ok = np.isfinite(r)
        ax.scatter(t.translation.x + r[ok] * np.cos(a[ok]), t.translation.y + r[ok] *
                   np.sin(a[ok]), s=1.5, alpha=0.5, zorder=2)
        drawn["scans"] += 1
        drawn["scan_points"] += int(ok.sum())
    for ent in _entities(topics, "/fleet"):
        if ent.frame_id not in tf:
            continue
        t, c = tf[ent.frame_id], ent.cylinders[0]
        yaw = _yaw(t.rotation)
        ax.add_patch(plt.Circle((t.translation.x, t.translation.y), c.size.x / 2, zorder=4,
                                color=(c.color.r, c.color.g, c.color.b), ec="k", lw=0.5))
        ax.plot([t.translation.x, t.translation.x + c.size.x * math.cos(yaw)],
                [t.translation.y, t.translation.y + c.size.x * math.sin(yaw)], "k-", lw=1,
                zorder=5)
        drawn["robots"] += 1
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(f"{Path(path).name} at t = {at_s:g} s (from its Foxglove channels)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    tmp = Path(out_png).with_suffix(".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out_png)
    return drawn
