"""``dfcoa-net router``: a Zenoh session in router mode (the Python library, no external binary).

One per host; clients of that host connect to it, and routers of several hosts connect to each
other with ``--connect``. It prints one ``ready`` line once it listens, then waits for SIGINT or
SIGTERM and closes cleanly.
"""

from __future__ import annotations

import signal
import sys
import threading

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net.session import FleetSession


def run_router(net: NetworkConfig) -> int:
    if not net.listen:
        raise ValueError("a router needs at least one --listen endpoint")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    fs = FleetSession(net, mode="router")
    try:
        fs.declare_alive("router", str(fs.session.zid()))
        print(f"ready: router {fs.session.zid()} listening on {', '.join(net.listen)}",
              flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        ok = fs.close()
    if not ok:
        print("warning: zenoh session did not close in time", file=sys.stderr, flush=True)
    return 0
