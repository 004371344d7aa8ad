"""A real Zenoh link through ``LinkProxy``: a router process, one session connected directly and
one (the faulted process) connected through the proxy. Delay shows up in arrival times; a
partition longer than the lease takes the faulted process's liveliness token away, and after
the heal its zenoh client reconnects by itself: the token, its publications and its
subscriptions come back without any action by the application."""

from __future__ import annotations

import struct
import threading
import time

import pytest
from netutil import wait_for

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.proxy import LinkProxy
from dfcoa_net.net.session import FleetSession


@pytest.fixture
def proxy(router):
    p = LinkProxy("127.0.0.1", router.port, seed=3)
    p.start()
    try:
        yield p
    finally:
        assert p.close()


class Inbox:
    """Payloads with their arrival time (``time.monotonic``), safe from zenoh's threads."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items: list[tuple[float, bytes]] = []

    def __call__(self, _key: str, payload: bytes) -> None:
        with self.lock:
            self.items.append((time.monotonic(), payload))

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)

    def since(self, n: int) -> list[tuple[float, bytes]]:
        with self.lock:
            return self.items[n:]


def _stamp(seq: int) -> bytes:
    return struct.pack("!Id", seq, time.monotonic())  # one process: one monotonic clock


def _latency_s(inbox: Inbox, seq: int, timeout_s: float = 10.0) -> float:
    found: list[float] = []

    def arrived() -> bool:
        for t, p in inbox.since(0):
            k, sent = struct.unpack("!Id", p)
            if k == seq:
                found.append(t - sent)
                return True
        return False

    assert wait_for(arrived, timeout_s), f"message {seq} never arrived"
    return found[0]


def test_publications_pass_the_proxy_in_order_and_are_delayed(router, proxy):
    fleet = "px1"
    key = keys.vl_state(fleet)
    inbox = Inbox()
    direct = FleetSession(NetworkConfig(connect=[router.endpoint], fleet=fleet))
    faulted = FleetSession(NetworkConfig(connect=[proxy.endpoint], fleet=fleet))
    try:
        direct.subscribe(key, inbox)
        pub = faulted.publisher(key)
        # the subscription reaches the publisher's side asynchronously: publish until one lands
        assert wait_for(lambda: (pub.put(_stamp(0)), len(inbox) > 0)[1])
        assert proxy.stats()["bytes_up"] > 0 and proxy.stats()["bytes_down"] > 0
        base_s = _latency_s(inbox, 0)

        proxy.set_delay(100)
        pub.put(_stamp(1))
        delayed_s = _latency_s(inbox, 1)
        print(f"one-way latency: {base_s * 1e3:.1f} ms direct-ish, {delayed_s * 1e3:.1f} ms "
              f"with 100 ms")
        assert delayed_s >= 0.100 - 0.005

        # jitter must not corrupt the stream: zenoh's reliable channel delivers all, in order
        proxy.set_delay(20, jitter_ms=20)
        n0 = len(inbox)
        for k in range(2, 52):
            pub.put(_stamp(k))
            time.sleep(0.002)
        assert wait_for(lambda: len(inbox) - n0 >= 50)
        seqs = [struct.unpack("!Id", p)[0] for _, p in inbox.since(n0)]
        assert seqs == list(range(2, 52))
        assert proxy.stats()["resets"] == 0
    finally:
        assert faulted.close()
        assert direct.close()


def test_partition_longer_than_the_lease_then_the_client_reconnects_by_itself(router, proxy):
    fleet = "px2"
    lease_s = NetworkConfig().lease_s
    up_key, down_key = keys.vl_state(fleet), keys.clock(fleet)
    from_faulted, to_faulted = Inbox(), Inbox()
    events: list[tuple[float, bool]] = []

    def on_alive(role: str, ident: str, up: bool) -> None:
        if (role, ident) == ("leader", "0"):
            events.append((time.monotonic(), up))

    direct = FleetSession(NetworkConfig(connect=[router.endpoint], fleet=fleet))
    faulted = FleetSession(NetworkConfig(connect=[proxy.endpoint], fleet=fleet))
    stop = threading.Event()
    threads: list[threading.Thread] = []
    try:
        direct.subscribe(up_key, from_faulted)
        direct.watch_alive(on_alive)
        faulted.subscribe(down_key, to_faulted)
        faulted.declare_alive("leader", "0")
        pubs = (faulted.publisher(up_key), direct.publisher(down_key))

        def chatter(pub) -> None:  # both ways at 20 Hz, as the fleet's traffic would be
            k = 0
            while not stop.is_set():
                pub.put(str(k).encode())
                k += 1
                stop.wait(0.05)

        threads = [threading.Thread(target=chatter, args=(p,)) for p in pubs]
        for th in threads:
            th.start()
        assert wait_for(lambda: events and events[-1][1])
        assert wait_for(lambda: len(from_faulted) > 0 and len(to_faulted) > 0)

        t_cut = time.monotonic()
        proxy.set_blackhole(True)
        assert wait_for(lambda: not events[-1][1], 10 * lease_s), "token survived the partition"
        gone_s = events[-1][0] - t_cut
        # hold the partition for 3 leases: long past the lease, the client must be cut off too
        time.sleep(max(0.0, t_cut + 3 * lease_s - time.monotonic()))
        n_up, n_down = len(from_faulted), len(to_faulted)
        dropped = proxy.stats()["bytes_dropped"]

        t_heal = time.monotonic()
        proxy.set_blackhole(False)
        assert proxy.stats()["resets"] >= 1  # the cut connection was reset at the heal
        assert wait_for(lambda: events[-1][1], 30), "the token did not come back by itself"
        back_s = events[-1][0] - t_heal
        assert wait_for(lambda: len(from_faulted) > n_up, 30), "publications did not resume"
        assert wait_for(lambda: len(to_faulted) > n_down, 30), "subscriptions did not resume"
        pubs_s = from_faulted.since(n_up)[0][0] - t_heal
        subs_s = to_faulted.since(n_down)[0][0] - t_heal
        st = proxy.stats()
        print(f"token gone {gone_s:.2f} s after the cut (lease {lease_s} s); after the heal: "
              f"token back in {back_s:.2f} s, publications in {pubs_s:.2f} s, subscription in "
              f"{subs_s:.2f} s; {dropped} bytes dropped; proxy {st}")
        assert gone_s >= 0.5 * lease_s  # not before the lease could expire
        assert st["accepted"] >= 2  # a new connection carries the restored session
    finally:
        stop.set()
        for th in threads:
            th.join(10)
        assert faulted.close()
        assert direct.close()
