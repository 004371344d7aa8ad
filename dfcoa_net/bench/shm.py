"""Benchmark: Zenoh's shared-memory transport against TCP between two processes of one host
(issue 14: "if the Python package supports it here, measure; keep TCP where it does not help").

A ping-pong through one router on loopback (``dfcoa-net router --insecure``): this process
publishes a payload, an echo process (``python -m dfcoa_net.bench.shm ENDPOINT``) publishes it
back, both with the project's own session wrapper (``FleetSession``, ``StampedPublisher``).
The baseline side by side is the same round trip with plain bytes over TCP; the other side
places each payload in the sender's shared-memory pool (``ShmPayloads``). The two alternate
message by message, so a slow spell of the machine falls on both. Sizes: a LiDAR scan of 360
beams as the world sends it (about 1.7 kB), 64 kB and 512 kB.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.session import FleetSession, SessionError, ShmPayloads

FLEET = "shmbench"
SIZES = (1_700, 65_536, 524_288)
POOL_BYTES = 64 << 20  # many payloads in flight at the largest size before a collection
MODES = ("tcp", "shm")


def _publishers(fs: FleetSession, side: str) -> dict:
    return {m: fs.publisher(keys.bench(FLEET, f"{side}/{m}")) for m in MODES}


def echo(endpoint: str, stop_after_s: float = 600.0) -> int:
    """The echo process: every ping goes back on the same transport it came by."""
    shm = ShmPayloads(POOL_BYTES)
    with _session(endpoint, "echo") as fs:
        pong = _publishers(fs, "pong")
        for m in MODES:
            fs.subscribe(keys.bench(FLEET, f"ping/{m}"),
                         lambda _k, data, m=m: pong[m].put(shm(data) if m == "shm" else data))
        time.sleep(stop_after_s)  # the benchmark stops it by its pid when done
    return 0


def run_shm_bench(rounds: int = 400, sizes: tuple[int, ...] = SIZES) -> list[dict]:
    """Round-trip times (µs, p50 and p90) of each size over TCP and over SHM."""
    from dfcoa_net.ops.procs import free_port, stop_process

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "router", "--insecure",
                               "--listen", endpoint], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    peer = None
    try:
        peer = subprocess.Popen([sys.executable, "-m", "dfcoa_net.bench.shm", endpoint],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                stdin=subprocess.DEVNULL)
        return _ping(endpoint, rounds, sizes, peer)
    finally:
        for p in (peer, router):
            if p is not None:
                stop_process(p, 10.0)


def _session(endpoint: str, name: str, wait_s: float = 60.0) -> FleetSession:
    """A session on the benchmark's router, which may not listen yet."""
    try:
        return FleetSession.dial(NetworkConfig(fleet=FLEET, connect=[endpoint]), name=name,
                                 wait_s=wait_s, every_s=0.1)
    except SessionError:
        raise RuntimeError(f"no router at {endpoint}") from None


def _ping(endpoint: str, rounds: int, sizes, peer: subprocess.Popen) -> list[dict]:
    fs = _session(endpoint, "ping")
    shm = ShmPayloads(POOL_BYTES)
    back = threading.Event()
    got: list[bytes] = []
    with fs:
        ping = _publishers(fs, "ping")
        for m in MODES:
            fs.subscribe(keys.bench(FLEET, f"pong/{m}"), lambda _k, d: (got.append(d), back.set()))

        def one(mode: str, data: bytes, wait_s: float) -> float | None:
            back.clear()
            t0 = time.perf_counter()
            ping[mode].put(shm(data) if mode == "shm" else data)
            return time.perf_counter() - t0 if back.wait(wait_s) else None

        end = time.monotonic() + 60.0
        while not all(one(m, b"x", 0.2) for m in MODES):  # until the echo answers both
            if time.monotonic() > end or peer.poll() is not None:
                raise RuntimeError("the echo process did not answer")
        rows = []
        for size in sizes:
            data = bytes(range(256)) * (size // 256) + bytes(size % 256)
            times: dict[str, list[float]] = {m: [] for m in MODES}
            for _ in range(rounds):
                for m in MODES:
                    t = one(m, data, 5.0)
                    if t is None or got[-1] != data:
                        raise RuntimeError(f"{m}: a {size}-byte ping came back wrong or not")
                    times[m].append(t * 1e6)
            rows.append({"bytes": size, **{f"{m}_{q}": float(np.percentile(times[m], q))
                                           for m in MODES for q in (50, 90)}})
    return rows


def shm_table(rows: list[dict], rounds: int):
    from dfcoa_net.tables import TextTable

    return TextTable(
        ("payload", "TCP p50 µs", "SHM p50 µs", "SHM / TCP p50", "TCP p90 µs", "SHM p90 µs"),
        [(f"{r['bytes']:,} B", f"{r['tcp_50']:.1f}", f"{r['shm_50']:.1f}",
          f"{r['shm_50'] / r['tcp_50']:.2f}", f"{r['tcp_90']:.1f}", f"{r['shm_90']:.1f}")
         for r in rows],
        title=f"Round trip through one router on loopback, {rounds} each, alternating",
        align="lrrrrr")


if __name__ == "__main__":
    sys.exit(echo(sys.argv[1]))
