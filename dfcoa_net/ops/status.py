"""``dfcoa-net status``: the live processes of a fleet (from liveliness) and their last tick.

It asks the router for every liveliness token of the fleet, then listens for ``listen_s`` to
the clock, the VL state and every agent's status to report the newest tick each one published.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.rundir.files import write_atomic


def fleet_status(net: NetworkConfig, listen_s: float = 1.0) -> list[dict]:
    last: dict[tuple[str, str], int] = {}
    lock = threading.Lock()

    def newest(role: str, ident: str, tick: int) -> None:
        with lock:
            last[(role, ident)] = max(tick, last.get((role, ident), -1))

    with ProcessShell("supervisor", "status", net, signals=False, retry_s=0) as sh:
        alive: set[tuple[str, str]] = set()
        replies = sh.fs.session.liveliness().get(keys.all_alive(sh.fleet), timeout=listen_s)
        for reply in replies:
            if reply.ok is not None:
                parsed = keys.parse_alive(str(reply.ok.key_expr), sh.fleet)
                if parsed is not None:
                    alive.add(parsed)
        sh.subscribe("clock", keys.clock(sh.fleet), lambda _k, c: newest("world", "0", c.tick))
        sh.subscribe("vl_state", keys.vl_state(sh.fleet),
                     lambda _k, vl: newest("leader", "primary", vl.tick))
        sh.subscribe("status", keys.all_status(sh.fleet),
                     lambda _k, st: newest("agent", str(st.agent_id), st.tick))
        time.sleep(listen_s)
    order = {r: i for i, r in enumerate(keys.ROLES)}
    rows = [{"role": r, "id": i, "last_tick": last.get((r, i))} for r, i in alive]
    return sorted(rows, key=lambda x: (order.get(x["role"], 99),
                                       int(x["id"]) if x["id"].isdigit() else 0, x["id"]))


def write_fleet_file(run_dir: Path, fleet: str, endpoint: str, secrets: Path | None,
                     running: bool, processes: dict[str, int]) -> None:
    """``RUN_DIR/fleet.json``: how to reach a fleet while it runs (``dfcoa-net status``,
    ``logs``, ``stop`` read it): its endpoint, name, secrets directory, this supervisor's pid
    and every process's."""
    info = {"fleet": fleet, "endpoint": endpoint,
            "secrets": None if secrets is None else str(secrets),
            "supervisor_pid": os.getpid(), "running": running, "processes": processes}
    try:
        write_atomic(Path(run_dir) / "fleet.json", json.dumps(info, indent=2) + "\n")
    except OSError:
        pass  # a full disk is the recorder's to report: the fleet runs on without it


def read_fleet_file(run_dir: Path) -> dict:
    """A run directory's ``fleet.json`` (written by ``up``'s supervisor): ``fleet``,
    ``endpoint``, ``secrets``, ``supervisor_pid``, ``running``, ``processes``; ``ValueError``
    with a one-line reason when there is none."""
    f = Path(run_dir) / "fleet.json"
    if not Path(run_dir).is_dir():
        raise ValueError(f"{run_dir}: no such run directory")
    try:
        info = json.loads(f.read_text())
    except FileNotFoundError:
        raise ValueError(f"{run_dir}: no fleet.json in it (not a run of dfcoa-net up, or one "
                         "from before fleet.json)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{f}: unreadable ({exc})") from None
    if not isinstance(info, dict) or not {"fleet", "endpoint", "supervisor_pid"} <= set(info):
        raise ValueError(f"{f}: not a fleet file of dfcoa-net up")
    return info


def supervisor_alive(info: dict) -> bool:
    """Whether the fleet file's supervisor is still that ``dfcoa-net up`` (a pid can be reused:
    its command line must name dfcoa_net)."""
    pid = int(info["supervisor_pid"])
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    return b"dfcoa" in cmdline and bool(info.get("running", False))
