"""``dfcoa-net view``: the fleet live in Foxglove, through a Foxglove WebSocket server
(``foxglove-sdk``; docs/design.md section 9, "Foxglove").

Open: the WebSocket server on ``host:port`` and a Zenoh client of the fleet's router. Loop:
every message of the fleet is decoded strictly by its key (a bad one is dropped and counted),
``FleetScene`` turns it into Foxglove messages, and each goes out on its channel (``/map``,
``/fleet``, ``/tf``, ``/ugvN/scan``, ``/metrics``, ...), at its simulated time. The map and the
plan go out again every ``resend_s`` (default 2 s), so that a Foxglove opened after the start
still draws them. The viewer only listens: its token (role ``viewer``) lets ``status`` list it,
and no other process waits for it. It runs until Ctrl-C, or, started by ``up --view`` (or with
``--until-done``), until the mission is over.
"""

from __future__ import annotations

import threading
import time

import foxglove

from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.net.validate import DecodeError
from dfcoa_net.rundir.collector import kind_of
from dfcoa_net.viz.scene import FleetScene, encode

# what the viewer draws; the rest of the fleet's traffic (telemetry, commands) it ignores
DRAWN = ("truth", "vl_state", "vl_plan", "sensors", "status", "event")


class _Channels:
    """One Foxglove channel per topic, made on first use with the schema its message has."""

    def __init__(self, ctx: foxglove.Context):
        self.ctx, self.by_topic, self.lock = ctx, {}, threading.Lock()

    def log(self, topic: str, msg, t_ns: int) -> None:
        enc = encode(msg)
        with self.lock:
            ch = self.by_topic.get(topic)
            if ch is None:
                schema = foxglove.Schema(name=enc.schema_name, encoding=enc.schema_encoding,
                                         data=enc.schema_data)
                ch = foxglove.Channel(topic, message_encoding=enc.message_encoding,
                                      schema=schema, context=self.ctx)
                self.by_topic[topic] = ch
        ch.log(enc.data, log_time=t_ns)

    def close(self) -> None:
        with self.lock:
            for ch in self.by_topic.values():
                ch.close()


def run_viewer(scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig, host: str,
               port: int, until_done: bool = False, resend_s: float = 2.0) -> int:
    setup = fleet_setup(scenario, grid)
    scene = FleetScene(setup)
    ctx = foxglove.Context()
    server = foxglove.start_server(name=f"dfcoa-net {net.fleet}", host=host, port=port,
                                   context=ctx)
    channels = _Channels(ctx)
    try:
        with ProcessShell("viewer", 0, net, messages.Limits.of(scenario),
                          telemetry=False) as sh:
            sh.log.info("Foxglove: open ws://%s:%d (Foxglove > Open connection > Foxglove "
                        "WebSocket)", host, server.port)

            def on_any(key: str, payload: bytes) -> None:
                kind = kind_of(key, sh.fleet)
                if kind not in DRAWN:
                    return
                try:
                    msg = messages.decode(kind, payload, sh.limits)
                except DecodeError as exc:
                    sh.drops.note(exc)
                    return
                for topic, fox, t_ns in scene.on(kind, msg):
                    channels.log(topic, fox, t_ns)

            sh.subscribe_raw(keys.everything(sh.fleet), on_any)
            if until_done:
                sh.leave_with_world()
            sh.ready()
            while True:
                for topic, fox, _t in scene.start():  # for a Foxglove opened late
                    channels.log(topic, fox, scene.t_ns)
                if not sh.running(resend_s):
                    break
    finally:
        channels.close()
        server.stop()
        time.sleep(0.05)
    return 0
