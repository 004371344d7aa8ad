"""Zenoh sessions as every dfcoa-net process opens them (DESIGN.md sections 1-3).

Owns the translation of ``NetworkConfig`` into a ``zenoh.Config`` (client or router mode,
multicast scouting off, explicit endpoints, lease near 1 s), and ``FleetSession``: the thin
wrapper every process uses to subscribe, publish and declare its liveliness token. It records
each declared subscription, so a test can prove what an agent listens to, and it closes with a
timeout (zenoh-python can otherwise hang at interpreter exit).
"""

from __future__ import annotations

import json
import signal
import threading
from collections.abc import Callable

import zenoh

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys, messages


def zenoh_config(net: NetworkConfig, mode: str = "client") -> zenoh.Config:
    if mode not in ("client", "router"):
        raise ValueError(f"mode {mode!r}: client or router")
    if mode == "client" and not net.connect:
        raise ValueError("a client needs at least one --connect endpoint (its host's router)")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps(list(net.connect)))
    cfg.insert_json5("listen/endpoints", json.dumps(list(net.listen) if mode == "router" else []))
    cfg.insert_json5("transport/link/tx/lease", str(int(net.lease_s * 1000)))
    cfg.insert_json5("transport/link/tx/keep_alive", str(net.keep_alive))
    if mode == "router":
        # a router must not try to reach peers it was not told about
        cfg.insert_json5("scouting/gossip/enabled", "false")
    return cfg


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM: every process shell's main loop waits on it."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def decoding(kind: str, limits: messages.Limits, drops: messages.DropCounter,
             handler: Callable[[str, object], None]) -> Callable[[str, bytes], None]:
    """A subscription callback that decodes ``kind`` strictly and hands on only valid messages
    (``handler(key, message)``); a bad one is counted and logged by ``drops``, never raised."""

    def on_payload(key: str, payload: bytes) -> None:
        try:
            msg = messages.decode(kind, payload, limits)
        except messages.DecodeError as exc:
            drops.note(exc)
            return
        handler(key, msg)

    return on_payload


class FleetSession:
    """One process's session on one fleet: subscribe, publish, liveliness, close."""

    def __init__(self, net: NetworkConfig, mode: str = "client"):
        self.net = net
        self.fleet = keys.check_fleet(net.fleet)
        self.session = zenoh.open(zenoh_config(net, mode))
        self.subscriptions: list[str] = []
        self._entities: list = []
        self._closed = False

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]):
        """Subscribe ``callback(key, payload_bytes)``; the key is recorded in ``subscriptions``."""

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception as exc:  # noqa: BLE001 - a handler bug must not kill zenoh's thread
                print(f"error: handler for {key} failed: {exc!r}", flush=True)

        sub = self.session.declare_subscriber(key, on_sample)
        self.subscriptions.append(key)
        self._entities.append(sub)
        return sub

    def publisher(self, key: str, reliable_block: bool = True):
        """A publisher; ``reliable_block``: reliable delivery, block when congested (lockstep
        commands and sensors must not be dropped); else best effort, drop when congested."""
        kw = dict(congestion_control=zenoh.CongestionControl.BLOCK,
                  reliability=zenoh.Reliability.RELIABLE) if reliable_block else dict(
            congestion_control=zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.BEST_EFFORT)
        pub = self.session.declare_publisher(key, **kw)
        self._entities.append(pub)
        return pub

    def declare_alive(self, role: str, ident: str | int = "0"):
        tok = self.session.liveliness().declare_token(keys.alive(self.fleet, role, ident))
        self._entities.append(tok)
        return tok

    def watch_alive(self, callback: Callable[[str, str, bool], None], history: bool = True):
        """``callback(role, ident, alive)`` for every liveliness change on this fleet."""

        def on_sample(sample: zenoh.Sample) -> None:
            parsed = keys.parse_alive(str(sample.key_expr), self.fleet)
            if parsed is not None:
                callback(parsed[0], parsed[1], sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(keys.all_alive(self.fleet), on_sample,
                                                           history=history)
        self._entities.append(sub)
        return sub

    def leave_with_world(self, stop: threading.Event) -> None:
        """Set ``stop`` when the mission is over: the world declared its ``done`` token, or
        its token has been gone for ``NetworkConfig.world_gone_s`` (it was killed, or this
        process is cut off for good). A token lost for less (a partition, a freeze, a
        reconnect) is not the end."""
        gone = threading.Event()
        back = threading.Event()

        def on_alive(role: str, ident: str, up: bool) -> None:
            if role != "world":
                return
            if ident == "done" and up:
                stop.set()
            elif ident == "0" and not up:
                back.clear()
                gone.set()
            elif ident == "0" and up:
                gone.clear()
                back.set()

        def watchdog() -> None:
            while not stop.is_set():
                if gone.wait(0.5) and not back.wait(self.net.world_gone_s):
                    if gone.is_set() and not stop.is_set():
                        print("warning: the world has gone and did not come back", flush=True)
                        stop.set()

        threading.Thread(target=watchdog, name="world-watchdog", daemon=True).start()
        self.watch_alive(on_alive)

    def declare_done(self):
        """The world's last word: the mission is over (see ``leave_with_world``)."""
        return self.declare_alive("world", "done")

    def close(self) -> bool:
        """Undeclare everything and close the session; False when zenoh did not finish in
        ``close_timeout_s`` (the caller then exits anyway)."""
        if self._closed:
            return True
        self._closed = True

        def _close() -> None:
            for e in reversed(self._entities):
                try:
                    e.undeclare()
                except Exception:  # noqa: BLE001 - best effort: the session closes next
                    pass
            self.session.close()

        t = threading.Thread(target=_close, name="zenoh-close", daemon=True)
        t.start()
        t.join(self.net.close_timeout_s)
        return not t.is_alive()

    def __enter__(self) -> FleetSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
