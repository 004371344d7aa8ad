"""Two client sessions through a real router process: publish/subscribe and liveliness."""

from __future__ import annotations

import threading

from netutil import wait_for

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.session import FleetSession


def test_pub_sub_through_the_router(router):
    net = NetworkConfig(connect=[router.endpoint], fleet="t1")
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on(key, payload):
        with lock:
            got.append((key, payload))

    with FleetSession(net) as a, FleetSession(net) as b:
        b.subscribe(keys.sensors("t1", 3), on)
        pub = a.publisher(keys.sensors("t1", 3))
        other = a.publisher(keys.sensors("t1", 4))
        # declarations propagate through the router asynchronously: publish until one arrives
        assert wait_for(lambda: (pub.put(b"hello"), len(got) > 0)[1])
        other.put(b"not for agent 3")
        pub.put(b"last")
        assert wait_for(lambda: any(p == b"last" for _, p in got))
    assert all(k == keys.sensors("t1", 3) for k, _ in got)
    assert b"not for agent 3" not in [p for _, p in got]


def test_liveliness_token_goes_with_its_session(router):
    net = NetworkConfig(connect=[router.endpoint], fleet="t2")
    events: list[tuple[str, str, bool]] = []
    with FleetSession(net) as watcher:
        watcher.watch_alive(lambda role, ident, up: events.append((role, ident, up)))
        agent = FleetSession(net)
        agent.declare_alive("agent", 7)
        assert wait_for(lambda: ("agent", "7", True) in events)
        assert agent.close()
        assert wait_for(lambda: ("agent", "7", False) in events)


def test_a_watch_on_one_role_hears_only_that_role(router):
    # an agent watches only the world's tokens (to leave with the mission), not every process
    net = NetworkConfig(connect=[router.endpoint], fleet="t4")
    seen: list[tuple[str, str, bool]] = []
    with FleetSession(net) as agent, FleetSession(net) as others:
        agent.watch_alive(lambda role, ident, up: seen.append((role, ident, up)), role="world")
        others.declare_alive("leader", "primary")
        others.declare_alive("agent", 2)
        others.declare_alive("world", "0")
        assert wait_for(lambda: ("world", "0", True) in seen)
        others.declare_alive("world", "done")
        assert wait_for(lambda: ("world", "done", True) in seen)
    assert {r for r, _i, _up in seen} == {"world"}


def test_the_router_is_found_by_its_token(router):
    with FleetSession(NetworkConfig(connect=[router.endpoint], fleet="t5")) as fs:
        zids = fs.routers(2.0)
    assert len(zids) == 1 and all(c in "0123456789abcdef" for c in zids[0])


def test_router_stops_cleanly_on_sigint(router):
    assert router.stop() == 0


def test_status_lists_live_processes_with_their_last_tick(router):
    import numpy as np

    from dfcoa_net.net import messages
    from dfcoa_net.ops.status import fleet_status
    from dfcoa_net.state import AgentStatus, Clock

    net = NetworkConfig(connect=[router.endpoint], fleet="t3")
    with FleetSession(net) as w, FleetSession(net) as a:
        w.declare_alive("world", "0")
        a.declare_alive("agent", 2)
        clock = w.publisher(keys.clock("t3"))
        stat = a.publisher(keys.status("t3", 2))
        stop = threading.Event()

        def chatter():
            k = 0
            while not stop.is_set():
                clock.put(messages.encode(Clock(k, k * 0.1)))
                stat.put(messages.encode(AgentStatus(
                    2, k, np.zeros(3), np.eye(3) * 0.01, 0.0, 0.0, "formation", 100,
                    np.zeros((0, 2)), 0.0, 0.001)))
                k += 1
                stop.wait(0.05)

        th = threading.Thread(target=chatter)
        th.start()
        try:
            rows = fleet_status(net, listen_s=1.0)
        finally:
            stop.set()
            th.join(timeout=10)
    by = {(r["role"], r["id"]): r for r in rows}
    assert set(by) == {("world", "0"), ("agent", "2")}
    assert by[("world", "0")]["last_tick"] > 0 and by[("agent", "2")]["last_tick"] > 0


def test_a_role_started_before_its_router_connects_once_the_router_is_up():
    """A role process's first connect is retried for the start-up timeout (a role once gave
    up on its only attempt to a router busy on a loaded machine); one that must fail fast
    (status, the supervisor's own loop) does so at once."""
    import time

    import pytest
    from netutil import RouterProc, free_port

    from dfcoa_net.net.scaffold import ProcessShell
    from dfcoa_net.net.session import SessionError

    port = free_port()
    net = NetworkConfig(connect=[f"tcp/127.0.0.1:{port}"], fleet="t7", startup_timeout_s=60.0)
    with pytest.raises(SessionError, match="nobody listens there"):
        ProcessShell("agent", 1, net, signals=False, telemetry=False, retry_s=0).__enter__()
    opened: list[ProcessShell] = []
    failed: list[BaseException] = []

    def dial():
        try:
            opened.append(ProcessShell("agent", 1, net, signals=False,
                                       telemetry=False).__enter__())
        except BaseException as exc:  # noqa: BLE001 - reported by the assertion below
            failed.append(exc)

    t = threading.Thread(target=dial, daemon=True)
    t.start()
    time.sleep(1.0)  # the role is dialling a port where nobody listens yet
    assert not opened and not failed
    router = RouterProc(port)
    try:
        t.join(60.0)
        assert not failed and len(opened) == 1
        assert opened[0].fs.routers(2.0)  # a session through the router that came up later
    finally:
        for sh in opened:
            sh.__exit__(None, None, None)
        router.stop()
