"""Zenoh sessions as every dfcoa-net process opens them (docs/design.md sections 1-3).

Owns the translation of ``NetworkConfig`` into a ``zenoh.Config`` (client or router mode,
multicast scouting off, explicit endpoints, lease near 1 s; a router also serves its admin
space read-only, so that tests and operators can ask it what every session declared), and
``FleetSession``: the thin wrapper over one session to subscribe, publish, declare and watch
liveliness tokens, and close with a timeout (zenoh-python can otherwise hang at interpreter
exit). Process shells use it through ``dfcoa_net.net.scaffold.ProcessShell``.

Every publisher stamps its messages with a per-publisher sequence number and every subscription
counts them in the session's ``SeqBook`` (``dfcoa_net.net.seqbook``), so that each receiver
knows, per topic and publisher, what it lost.
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path

import json5
import zenoh

from dfcoa_net.config import ConfigError, NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.secrets import FleetSecrets, redacted
from dfcoa_net.net.seqbook import SeqBook, stamp

_log = logging.getLogger("dfcoa.session")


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
    # a lost router (restarted, or a link cut) is retried every 0.1 s, backing off to 0.5 s:
    # measured, clients are back within about 50 ms of a restarted router listening (zenoh's
    # default backs off to 4 s)
    cfg.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}))
    # a link's queue holds 16 batches of 64 kB, not Zenoh's 2: the world puts every agent's
    # scan at once, and in realtime they are best effort (dropped when the queue is full).
    # Measured with 128 agents at 1 Hz on four hosts: 1757 of 25600 agent-ticks missed with 2
    # (their scans dropped), none with 16; the batches are allocated only when used
    cfg.insert_json5("transport/link/tx/queue/size/data", str(net.tx_queue_batches))
    if mode == "router":
        # a router must not try to reach peers it was not told about
        cfg.insert_json5("scouting/gossip/enabled", "false")
        # read-only admin space: the router answers "which session declared what"
        # (@/<zid>/router/subscriber/**), the ground truth of the decentralisation test
        cfg.insert_json5("adminspace/enabled", "true")
        cfg.insert_json5("adminspace/permissions/read", "true")
        cfg.insert_json5("adminspace/permissions/write", "false")
    if net.secrets is not None:
        tls = any(e.startswith("tls/") for e in [*net.connect, *net.listen])
        for path, value in FleetSecrets.load(net.secrets).settings(net.identity, mode,
                                                                   tls).items():
            cfg.insert_json5(path, json.dumps(value))
    if net.zenoh_config is not None:
        for path, value in operator_settings(net.zenoh_config).items():
            cfg.insert_json5(path, json.dumps(value))
    return cfg


def operator_settings(path: Path) -> dict:
    """The settings an operator's Zenoh configuration file (JSON5) makes, as ``insert_json5``
    paths: every leaf the file writes (zenoh itself checks the file first; ``json5`` reads
    which keys it wrote, so a value that equals Zenoh's default still wins over ours)."""
    try:
        zenoh.Config.from_file(str(path))
        theirs = json5.loads(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: {exc.strerror}") from None
    except Exception as exc:  # noqa: BLE001 - zenoh's ZError or json5's: the file's fault
        reason = str(exc).split(" at /")[0]
        raise ConfigError(f"{path}: not a Zenoh configuration: {reason}") from None
    if not isinstance(theirs, dict):
        raise ConfigError(f"{path}: not a Zenoh configuration: an object is needed")
    out: dict = {}

    def walk(mine: dict, prefix: str) -> None:
        for k, v in mine.items():
            if isinstance(v, dict) and v:
                walk(v, f"{prefix}{k}/")
            else:
                out[f"{prefix}{k}"] = v

    walk(theirs, "")
    return out


def effective_config(net: NetworkConfig, mode: str) -> dict:
    """The whole Zenoh configuration a process of ``net`` runs with, passwords removed: what
    the run directory shows as enforced."""
    return redacted(json.loads(str(zenoh_config(net, mode))))


class SessionError(RuntimeError):
    """A session that could not be opened: no router there, or credentials refused."""


class ShmPayloads:
    """Payloads placed in a shared-memory pool of this process (zenoh's SHM provider, its
    POSIX backend): ``put`` one instead of bytes and a subscriber on this host maps it, no copy
    through the TCP link (``dfcoa-net bench shm`` measures whether that pays; docs/design.md
    section 1, "Lean processes"). A full pool is garbage-collected (buffers every receiver has
    released) and the allocation tried once more."""

    def __init__(self, pool_bytes: int):
        from zenoh.shm import ShmProvider

        self._provider = ShmProvider.default_backend(int(pool_bytes))

    def __call__(self, data: bytes):
        try:
            buf = self._provider.alloc(len(data))
        except zenoh.ZError:
            self._provider.garbage_collect()
            buf = self._provider.alloc(len(data))
        buf[:] = data
        return buf


class StampedPublisher:
    """A Zenoh publisher whose every ``put`` carries the next number of its own sequence."""

    def __init__(self, pub, reliable: bool, name: str):
        self._pub, self._reliable, self._name = pub, reliable, name
        self._seq = itertools.count(1)
        self._lock = threading.Lock()  # two threads may publish on one key (the agent's)

    def put(self, payload) -> None:
        """``payload``: bytes, or a buffer of ``ShmPayloads``."""
        with self._lock:
            self._pub.put(payload, attachment=stamp(next(self._seq), self._reliable,
                                                    self._name))

    def undeclare(self) -> None:
        self._pub.undeclare()


class FleetSession:
    """One process's session on one fleet: subscribe, publish, liveliness, close."""

    def __init__(self, net: NetworkConfig, mode: str = "client", name: str = "process"):
        self.net = net
        self.fleet = keys.check_fleet(net.fleet)
        try:
            self.session = zenoh.open(zenoh_config(net, mode))
        except zenoh.ZError as exc:
            where = ", ".join(net.listen if mode == "router" else net.connect)
            raise SessionError(f"no Zenoh session via {where}: "
                               + ("nobody listens there, or it refused this process's "
                                  "credentials" if mode == "client" else
                                  str(exc).split(" at /")[0])) from None
        self._entities: list = []
        self._closed = False
        # this incarnation's publisher name in every stamp (a restart is a new publisher)
        self.publisher_name = f"{name}-{os.getpid()}"[-32:]
        self.seqs = SeqBook()

    @classmethod
    def dial(cls, net: NetworkConfig, mode: str = "client", name: str = "process",
             wait_s: float = 0.0, stop: threading.Event | None = None,
             every_s: float = 0.05) -> FleetSession:
        """A session, retried every ``every_s`` for ``wait_s`` while nobody accepts it (a
        router starting beside this process; ``stop`` set: give up at once). Raises the last
        ``SessionError``."""
        end = time.monotonic() + wait_s
        while True:
            try:
                return cls(net, mode, name)
            except SessionError:
                if time.monotonic() >= end or (stop is not None and stop.is_set()):
                    raise
                time.sleep(every_s)

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]):
        """Subscribe ``callback(key, payload_bytes)``; every sample's stamp is counted."""

        def on_sample(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            att = sample.attachment
            self.seqs.observe(keys.topic_word(k, self.fleet),
                              None if att is None else att.to_bytes())
            try:
                callback(k, sample.payload.to_bytes())
            except Exception:  # noqa: BLE001 - a handler bug must not kill zenoh's thread
                _log.exception("handler for %s failed", key)

        sub = self.session.declare_subscriber(key, on_sample)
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
        return StampedPublisher(pub, reliable_block, self.publisher_name)

    def declare_alive(self, role: str, ident: str | int = "0"):
        return self.declare_token(keys.alive(self.fleet, role, ident))

    def declare_token(self, key: str):
        tok = self.session.liveliness().declare_token(key)
        self._entities.append(tok)
        return tok

    def routers(self, timeout_s: float = 1.0) -> list[str]:
        """The zids of the dfcoa routers reachable from this session, from their tokens."""
        replies = self.session.liveliness().get(keys.all_routers(), timeout=timeout_s)
        return sorted(str(r.ok.key_expr).rsplit("/", 1)[1] for r in replies if r.ok is not None)

    def watch_alive(self, callback: Callable[[str, str, bool], None], role: str | None = None,
                    history: bool = True):
        """``callback(role, ident, alive)`` for every liveliness change of ``role``'s tokens
        (None: every process of the fleet; an agent watches only the world's)."""

        def on_sample(sample: zenoh.Sample) -> None:
            parsed = keys.parse_alive(str(sample.key_expr), self.fleet)
            if parsed is not None:
                callback(parsed[0], parsed[1], sample.kind == zenoh.SampleKind.PUT)

        key = keys.all_alive(self.fleet) if role is None else keys.role_alive(self.fleet, role)
        sub = self.session.liveliness().declare_subscriber(key, on_sample, history=history)
        self._entities.append(sub)
        return sub

    @property
    def closed(self) -> bool:
        return self._closed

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
