"""Zenoh's shared-memory payloads through a real router on loopback (``ShmPayloads``, what
``dfcoa-net bench shm`` measures against TCP): a payload placed in the pool arrives intact,
stamped like any other, and a pool smaller than what passes through it is collected and reused."""

from __future__ import annotations

import threading
import time

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.session import FleetSession, ShmPayloads


def test_shared_memory_payloads_arrive_intact_and_the_pool_is_reused(router):
    net = NetworkConfig(fleet="shm", connect=[router.endpoint])
    got: list[bytes] = []
    done = threading.Event()
    n, size = 40, 100_000  # 4 MB through a 1 MB pool
    with FleetSession(net, name="rx") as rx, FleetSession(net, name="tx") as tx:
        key = keys.bench("shm", "ping/shm")
        rx.subscribe(key, lambda _k, d: (got.append(d), len(got) == n and done.set()))
        pub = tx.publisher(key)
        shm = ShmPayloads(1 << 20)
        time.sleep(0.5)  # the subscription reaches the router
        for i in range(n):
            pub.put(shm(bytes([i]) * size))
            time.sleep(0.01)
        assert done.wait(20), f"{len(got)} of {n} arrived"
    assert got == [bytes([i]) * size for i in range(n)]  # each intact, in order
    # stamped and counted as every other publication: all received, no gap
    assert [row[3:5] for row in rx.seqs.take()] == [(n, 0)] and rx.seqs.unstamped == 0
