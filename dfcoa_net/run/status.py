"""``dfcoa-net status``: the live processes of a fleet (from liveliness) and their last tick.

It asks the router for every liveliness token of the fleet, then listens for ``listen_s`` to
the clock, the VL state and every agent's status to report the newest tick each one published.
"""

from __future__ import annotations

import threading
import time

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession


def fleet_status(net: NetworkConfig, listen_s: float = 1.0) -> list[dict]:
    last: dict[tuple[str, str], int] = {}
    lock = threading.Lock()

    def newest(role: str, ident: str, tick: int) -> None:
        with lock:
            last[(role, ident)] = max(tick, last.get((role, ident), -1))

    def on_clock(_k: str, p: bytes) -> None:
        try:
            newest("world", "0", messages.decode_clock(p).tick)
        except messages.DecodeError:
            pass

    def on_vl(_k: str, p: bytes) -> None:
        try:
            newest("leader", "primary", messages.decode_vl_state(p).tick)
        except messages.DecodeError:
            pass

    def on_status(_k: str, p: bytes) -> None:
        try:
            st = messages.decode_status(p)
        except messages.DecodeError:
            return
        newest("agent", str(st.agent_id), st.tick)

    with FleetSession(net) as fs:
        alive: set[tuple[str, str]] = set()
        replies = fs.session.liveliness().get(keys.all_alive(fs.fleet), timeout=listen_s)
        for reply in replies:
            if reply.ok is not None:
                parsed = keys.parse_alive(str(reply.ok.key_expr), fs.fleet)
                if parsed is not None:
                    alive.add(parsed)
        fs.subscribe(keys.clock(fs.fleet), on_clock)
        fs.subscribe(keys.vl_state(fs.fleet), on_vl)
        fs.subscribe(keys.all_status(fs.fleet), on_status)
        time.sleep(listen_s)
    order = {r: i for i, r in enumerate(keys.ROLES)}
    rows = [{"role": r, "id": i, "last_tick": last.get((r, i))} for r, i in alive]
    return sorted(rows, key=lambda x: (order.get(x["role"], 99),
                                       int(x["id"]) if x["id"].isdigit() else 0, x["id"]))
