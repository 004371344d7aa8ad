"""``dfcoa-net router``: this host's Zenoh router (router mode of the Python library, no external
binary; docs/design.md section 1).

One per host; clients of that host connect to it, and the routers of several hosts connect to
each other with ``--connect``. It declares its liveliness token ``dfcoa-routers/<zid>`` once it
listens (outside every fleet: a router serves them all; the supervisor waits for that token,
not for a log line), serves its admin space read-only, and runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.scaffold import ProcessShell


def run_router(net: NetworkConfig) -> int:
    if not net.listen:
        raise ValueError("a router needs at least one --listen endpoint")
    with ProcessShell("router", "0", net, mode="router", telemetry=False) as sh:
        zid = str(sh.fs.session.zid())
        sh.fs.declare_token(keys.router_alive(zid))
        sh.log.info("router %s listening on %s; %s", zid, ", ".join(net.listen),
                    "credentials and access control of the fleet's secrets "
                    f"({net.secrets})" if net.secrets else "INSECURE: no credentials, no "
                    "access control")
        while sh.running(0.5):
            pass
    return 0
