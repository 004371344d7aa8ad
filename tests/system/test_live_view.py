"""The live view: ``up --view`` serves the running fleet to a real Foxglove WebSocket client
(the ``foxglove.sdk.v1`` protocol): it advertises the fleet's channels, and a subscription
receives the map, the robots, a scan and the tick's figures, each decoded with the schema
the server advertised."""

from __future__ import annotations

import base64
import json
import os
import struct
import subprocess
import sys
import time

import pytest
from foxglove_util import decode
from netutil import free_port, run_cli, slow_scenario1, ticking, wait_for

WANTED = ("/map", "/fleet", "/ugv1/scan", "/metrics", "/tf")


def _client(port: int, deadline_s: float):
    from websockets.sync.client import connect

    end = time.monotonic() + deadline_s
    while True:
        try:
            return connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                           open_timeout=5)
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def _receive(ws, deadline_s: float) -> dict:
    """Advertised channels by topic, then one decoded message of each wanted topic."""
    channels, subscribed, got = {}, {}, {}
    end = time.monotonic() + deadline_s
    while time.monotonic() < end and len(got) < len(WANTED):
        frame = ws.recv(timeout=max(0.1, end - time.monotonic()))
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                for ch in msg["channels"]:
                    channels[ch["topic"]] = ch
                new = [t for t in WANTED if t in channels and t not in subscribed.values()]
                subs = [{"id": 100 + WANTED.index(t), "channelId": channels[t]["id"]}
                        for t in new]
                subscribed.update({100 + WANTED.index(t): t for t in new})
                if subs:
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            continue
        op, sub_id, _log_ns = struct.unpack_from("<BIQ", frame)
        topic = subscribed.get(sub_id)
        if op != 1 or topic is None or topic in got:
            continue
        ch = channels[topic]
        schema = (base64.b64decode(ch["schema"]) if ch["schemaEncoding"] == "protobuf"
                  else ch["schema"].encode())
        got[topic] = decode(ch["schemaName"], ch["schemaEncoding"], schema, frame[13:])
    return {"channels": channels, "got": got}


@pytest.mark.slow
def test_up_view_serves_the_running_fleet_to_a_foxglove_client(tmp_path):
    run, port = tmp_path / "up", free_port()
    proc = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "up", str(
        slow_scenario1(tmp_path)), "--agents", "2", "--out", str(run), "--fleet", "live",
        "--view", "--view-port", str(port)], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: ticking(run), 120.0)
        with _client(port, 30.0) as ws:
            seen = _receive(ws, 60.0)
        stop = run_cli("stop", str(run), cwd=tmp_path, timeout_s=120)
        assert stop.returncode == 0, stop.stdout + stop.stderr
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    got, channels = seen["got"], seen["channels"]
    assert set(got) == set(WANTED), (sorted(channels), sorted(got))
    assert channels["/fleet"]["schemaName"] == "foxglove.SceneUpdate"
    assert channels["/ugv1/scan"]["schemaName"] == "foxglove.LaserScan"
    assert {"/ugv2/scan", "/ugv1/estimate", "/formation", "/plan"} <= set(channels)
    assert got["/map"].column_count == 350 and got["/map"].frame_id == "map"
    assert sorted(e.id for e in got["/fleet"].entities) == ["ugv1", "ugv2"]
    assert got["/ugv1/scan"].frame_id == "ugv1" and len(got["/ugv1/scan"].ranges) > 10
    assert {t.child_frame_id for t in got["/tf"].transforms} <= {"ugv1", "ugv2", "vl"}
    assert got["/metrics"]["fce_m"] >= 0 and got["/metrics"]["alive"] == 2
    assert f"ws://127.0.0.1:{port}" in out
    assert proc.returncode == 130
    viewer = json.loads((run / "fleet.json").read_text())["processes"]["viewer"]
    with pytest.raises(ProcessLookupError):  # the viewer left with the fleet
        os.kill(viewer, 0)
