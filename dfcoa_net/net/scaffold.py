"""The process scaffold: what every role's shell is built on (docs/design.md section 1).

A shell reads as *open, subscribe, step, publish*::

    with ProcessShell("agent", 3, net, Limits.of(scenario)) as sh:
        sh.subscribe("vl_state", keys.vl_state(sh.fleet), on_vl)      # decoded, checked
        cmd_pub = sh.publisher(keys.cmd(sh.fleet, 3))
        sh.leave_with_world()
        sh.ready()                     # the liveliness token: after the subscriptions
        while sh.running(0.05):
            ...

``ProcessShell`` owns, for one process: its Zenoh session (``FleetSession``), the message
``Limits``, the ``DropCounter``, the SIGINT/SIGTERM stop event, the tick-freshness gate (the
one ``Freshness``), its liveliness token, the watch on the world's end (and, for a process
``up`` started, on its supervisor), its telemetry (every ``telemetry_interval_s``: its latency
histograms and its sequence-number counts, docs/design.md section 12), and on exit the last
telemetry, the drop summary line and a close with a timeout. Handlers get decoded messages
only: a payload that does not decode, or that the freshness gate refuses, is counted and
dropped, never raised.
"""

from __future__ import annotations

import logging
import signal
import socket
import threading
import time
from collections.abc import Callable, Hashable

from dfcoa_net.config import NetworkConfig
from dfcoa_net.metrics.latency import LatencyBook
from dfcoa_net.net import keys, messages
from dfcoa_net.net.gate import DropCounter, Freshness
from dfcoa_net.net.session import FleetSession
from dfcoa_net.net.validate import DecodeError
from dfcoa_net.state import LatencyInterval, SeqCounts


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (only the main thread may install handlers).

    The handlers do nothing in Python: the interpreter writes each signal's number to a
    socket (``signal.set_wakeup_fd``, at C level), and a thread of its own reads it and sets
    the event. A handler that set the event itself would take the event's lock in the main
    thread, which may hold it already (inside ``stop.wait``): found in CI, an orphaned agent
    stuck for good in its own SIGTERM handler after its supervisor was SIGKILLed.
    """
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        return stop
    rx, tx = socket.socketpair()
    tx.setblocking(False)
    signal.set_wakeup_fd(tx.fileno(), warn_on_full_buffer=False)
    wanted = {int(signal.SIGINT), int(signal.SIGTERM)}
    for sig in wanted:
        signal.signal(sig, lambda *_: None)

    def watch() -> None:
        with rx, tx:  # both ends live as long as the process listens
            while not stop.is_set():
                data = rx.recv(64)
                if not data:
                    return
                if wanted & set(data):
                    stop.set()

    threading.Thread(target=watch, name="signals", daemon=True).start()
    return stop


class ProcessShell:
    """One process of the fleet: ``role`` and ``ident`` name its liveliness token."""

    def __init__(self, role: str, ident: str | int, net: NetworkConfig,
                 limits: messages.Limits = messages.DEFAULT_LIMITS, mode: str = "client",
                 signals: bool = True, telemetry: bool = True, retry_s: float | None = None):
        self.role, self.ident = role, str(ident)
        # how long to keep trying the first connect (default: the fleet's start-up timeout, for
        # a role started beside a router that is still busy; 0: one attempt, for callers that
        # loop themselves or must fail fast)
        self._retry_s = net.startup_timeout_s if retry_s is None else float(retry_s)
        self.net, self.limits, self._mode, self._signals = net, limits, mode, signals
        self.fleet = keys.check_fleet(net.fleet)
        self.log = logging.getLogger(f"dfcoa.{role}")
        self.drops = DropCounter(log=self.log.warning)
        self._fresh = Freshness()
        self.stop = threading.Event()
        self._tokens: list = []  # the tokens ``ready`` declared (``withdraw`` takes them back)
        self.world_ended = threading.Event()  # set with ``stop`` when the world ended it
        self.fs: FleetSession | None = None
        self.latency = LatencyBook()
        # the name in its telemetry keys and stamps: agent3, world, leader-standby, ...
        name = self.role + self.ident if role == "agent" else (
            role if self.ident == "0" else f"{role}-{self.ident}")
        self.name = "".join(c if c.isalnum() or c in "-_" else "-" for c in name)[:24]
        self._telemetry_stop = threading.Event()
        self._telemetry_on = telemetry  # a router has none: it serves every fleet
        self._telemetry: threading.Thread | None = None
        self._interval_start = time.time()

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> ProcessShell:
        # ``signals=False``: a caller that keeps SIGINT for itself (the supervisor's Ctrl-C)
        if self._signals:
            self.stop = stop_on_signals()
        self.fs = self._open()
        if self.net.supervisor is not None:
            self._leave_with_supervisor(self.net.supervisor)
        if not self._telemetry_on:
            return self
        self._hdr_pub = self.fs.publisher(keys.telemetry(self.fleet, self.name, "hdr"))
        self._seq_pub = self.fs.publisher(keys.telemetry(self.fleet, self.name, "seqs"))
        self._telemetry = threading.Thread(target=self._telemetry_loop, name="telemetry",
                                           daemon=True)
        self._telemetry.start()
        return self

    def _open(self) -> FleetSession:
        """The first session, retried for ``retry_s`` while nobody accepts it: on a loaded
        machine a role process can dial its router before the router answers (one role of a
        fleet gave up on its only attempt in CI with two other fleets on the same 2 cores), and
        ``up`` starts the roles beside their router."""
        return FleetSession.dial(self.net, self._mode, self.name,
                                 self._retry_s if self._mode == "client" else 0.0, self.stop)

    def __exit__(self, *exc) -> None:
        if self._telemetry is not None:  # the last, partial interval goes out too
            self._telemetry_stop.set()
            self._telemetry.join(2.0)
            # bounded: with its router gone a reliable put can block until zenoh gives up on
            # the link (an orphaned agent outlived a SIGKILLed supervisor by 30 s in CI)
            last = threading.Thread(target=self._publish_telemetry, args=(time.time(),),
                                    name="telemetry-last", daemon=True)
            last.start()
            last.join(1.0)
        (self.log.info if self.drops.total else self.log.debug)(self.drops.summary())
        if self.fs is not None and not self.fs.close():
            self.log.warning("the zenoh session did not close within %.1f s",
                             self.net.close_timeout_s)

    def ready(self, ident: str | int | None = None) -> None:
        """Declare this process's liveliness token (``ident`` overrides the shell's, e.g. a
        standby leader that becomes the primary). Call it after the subscriptions: the token
        is the fleet's readiness protocol, so it must mean ready."""
        self._tokens.append(self.fs.declare_alive(self.role, self.ident if ident is None
                                                  else ident))

    def withdraw(self) -> None:
        """Undeclare the tokens of ``ready`` now, before the process has closed (a process of
        another mission: the world must not count it while it leaves)."""
        while self._tokens:
            try:
                self._tokens.pop().undeclare()
            except Exception:  # noqa: BLE001 - the session is closing: the token goes with it
                pass

    def running(self, poll_s: float) -> bool:
        """Wait up to ``poll_s``; False once the process is asked to stop."""
        return not self.stop.wait(poll_s)

    # ------------------------------------------------------------------ telemetry
    def record_ms(self, metric: str, value_ms: float) -> None:
        """One latency sample (milliseconds) into this interval's histogram of ``metric``."""
        self.latency.record_ms(metric, value_ms)

    def flush_telemetry(self) -> None:
        """Send the interval so far now (the world, before its last word)."""
        if self._telemetry is not None:
            self._publish_telemetry(time.time())

    def _telemetry_loop(self) -> None:
        # intervals end on multiples of the interval in Unix time: every process's line up
        iv = self.net.telemetry_interval_s
        while True:
            now = time.time()
            if self._telemetry_stop.wait((now // iv + 1) * iv - now):
                return
            self._publish_telemetry(time.time())

    def _publish_telemetry(self, now: float) -> None:
        if self.fs is None or self.fs.closed:  # closed early (the recorder): already sent
            return
        start, self._interval_start = self._interval_start, now
        try:
            for t in self.latency.take():
                self._hdr_pub.put(messages.encode(LatencyInterval(
                    self.name, t.metric, start, now, t.count, t.p99_ms, t.max_ms, t.payload)))
            rows = self.fs.seqs.take()
            if rows:
                self._seq_pub.put(messages.encode(SeqCounts(self.name, start, now, rows)))
        except Exception as exc:  # noqa: BLE001 - telemetry must never take a process down
            self.log.warning("telemetry not sent: %s", exc)

    # ------------------------------------------------------------------ messages
    def subscribe(self, kind: str, key: str, handler: Callable[[str, object], None],
                  agent_id: int | None = None):
        """``handler(key, message)`` for every ``kind`` payload on ``key`` that decodes under
        this shell's limits (``agent_id``: the id the key names, which the payload must
        carry); the rest are counted and dropped."""

        def on_payload(k: str, payload: bytes) -> None:
            try:
                msg = messages.decode(kind, payload, self.limits, agent_id=agent_id)
            except DecodeError as exc:
                self.drops.note(exc)
                return
            handler(k, msg)

        return self.fs.subscribe(key, on_payload)

    def subscribe_raw(self, key: str, handler: Callable[[str, bytes], None]):
        """``handler(key, payload)`` with the undecoded bytes (the recorder decodes by key)."""
        return self.fs.subscribe(key, handler)

    def publisher(self, key: str, reliable_block: bool = True):
        return self.fs.publisher(key, reliable_block)

    def drop(self, topic: str, reason: str, detail: str = "") -> None:
        """Count (and rate-limited, log) a message refused after decoding."""
        self.drops.note(DecodeError(topic, reason, detail))

    def fresh(self, topic: str, source: Hashable, tick: int, seq: int = -1, *,
              horizon: int | None = None, seq_slack: int | None = None) -> bool:
        """The freshness gate: True when ``(tick, seq)`` is newer than the last accepted from
        ``source`` (not past ``horizon``, no implausible ``seq`` jump); else the message is
        counted as dropped."""
        reason = self._fresh.check(source, tick, seq, horizon=horizon, seq_slack=seq_slack)
        if reason is not None:
            self.drop(topic, reason, f"tick {tick}")
        return reason is None

    # ------------------------------------------------------------------ the fleet
    def watch_alive(self, callback: Callable[[str, str, bool], None],
                    role: str | None = None) -> None:
        self.fs.watch_alive(callback, role)

    def leave_with_world(self) -> None:
        """Stop when the mission is over: the world declared its ``done`` token, or its token
        has been gone for ``NetworkConfig.world_gone_s`` (it was killed, or this process is
        cut off for good). A token lost for less (a partition, a freeze, a reconnect) is not
        the end."""
        gone, back = threading.Event(), threading.Event()

        def on_alive(_role: str, ident: str, up: bool) -> None:
            if ident == "done" and up:
                self.world_ended.set()
                self.stop.set()
            elif ident == "0" and not up:
                back.clear()
                gone.set()
            elif ident == "0":
                gone.clear()
                back.set()

        def watchdog() -> None:
            while not self.stop.is_set():
                if gone.wait(0.5) and not back.wait(self.net.world_gone_s):
                    if gone.is_set() and not self.stop.is_set():
                        self.log.warning("the world has gone and did not come back")
                        self.world_ended.set()
                        self.stop.set()

        threading.Thread(target=watchdog, name="world-watchdog", daemon=True).start()
        self.watch_alive(on_alive, role="world")

    def _leave_with_supervisor(self, ident: str) -> None:
        """Stop when the supervisor that started this process has been gone for
        ``supervisor_gone_s`` (it was killed and its children outlived it)."""
        gone_at: list[float | None] = [None]

        def on_alive(_role: str, who: str, up: bool) -> None:
            if who == ident:
                gone_at[0] = None if up else time.monotonic()

        def watchdog() -> None:
            while not self.stop.wait(0.5):
                t = gone_at[0]
                if t is not None and time.monotonic() - t > self.net.supervisor_gone_s:
                    self.log.warning("the supervisor %s has gone: stopping", ident)
                    self.stop.set()

        threading.Thread(target=watchdog, name="supervisor-watchdog", daemon=True).start()
        self.watch_alive(on_alive, role="supervisor")

    def declare_done(self) -> None:
        """The world's last word: the mission is over (see ``leave_with_world``)."""
        self.fs.declare_alive("world", "done")
