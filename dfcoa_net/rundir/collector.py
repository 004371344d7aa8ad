"""From the fleet's messages to a ``Recording``: the per-tick store the recorder fills live and
``dfcoa-net report`` refills from ``run.mcap`` (docs/design.md section 9).

``Collector`` keeps, per tick, the world's truth, VL(k), each agent's command and status, and
the events; ``recording`` assembles the complete ticks into the same ``Recording`` the
in-process engine builds. ``kind_of`` names the message kind of a key of the fleet.
"""

from __future__ import annotations

import functools
import threading
from pathlib import Path

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.mcap_log import read_messages, read_metadata
from dfcoa_net.state import MODES


class Collector:
    """Per-tick store of decoded messages; ``recording()`` assembles the complete ticks."""

    KINDS = ("truth", "vl_state", "cmd", "status", "event")

    def __init__(self, n_agents: int):
        self.n = n_agents
        self.lock = threading.Lock()
        self.truth: dict[int, object] = {}
        self.vl: dict[int, object] = {}
        self.cmds: dict[int, dict[int, object]] = {}
        self.status: dict[int, dict[int, object]] = {}
        self.events: list = []

    def add(self, kind: str, msg) -> bool:
        """Store a message; the first one per (kind, tick, agent) wins, so a replayed old
        message changes nothing. False when it was such a repeat."""
        with self.lock:
            if kind == "event":
                if msg in self.events:
                    return False
                self.events.append(msg)
                return True
            if kind == "truth":
                store, key = self.truth, msg.tick
            elif kind == "vl_state":
                store, key = self.vl, msg.tick
            else:
                store = (self.cmds if kind == "cmd" else self.status).setdefault(msg.tick, {})
                key = msg.agent_id
            if key in store:
                return False
            store[key] = msg
            return True

    def recording(self, rec: Recording) -> Recording:
        with self.lock:
            first_vl = min(self.vl, default=None)
            vl = None
            for k in sorted(t for t in self.truth if first_vl is not None and t >= first_vl):
                # a tick without VL(k) (the leader cut off, or taken over) holds the last one
                vl = self.vl.get(k, vl)
                tr = self.truth[k]
                cmds = np.zeros((self.n, 2))
                for i, c in self.cmds.get(k, {}).items():
                    cmds[i - 1] = (c.v_mps, c.w_radps)
                rec.append(k * rec.dt_s, tr.poses, tr.twists, tr.alive, vl,
                           self.status.get(k, {}), cmds, tr.collisions, tr.latency_ms,
                           tr.deadline_misses)
            rec.events = [dict(vars(e)) for e in sorted(self.events,
                                                        key=lambda e: (e.wall_s, e.tick))]
        return rec.finish(MODES)


@functools.lru_cache(maxsize=4096)  # a fleet has a few dozen keys: classify each once
def kind_of(key: str, fleet: str) -> str | None:
    """The message kind a key expression of this fleet carries (None: not one of ours)."""
    fixed = {keys.clock(fleet): "clock", keys.truth(fleet): "truth",
             keys.vl_state(fleet): "vl_state", keys.vl_plan(fleet): "vl_plan",
             keys.events(fleet): "event"}
    if key in fixed:
        return fixed[key]
    agent = keys.parse_agent_id(key, fleet)
    if agent is None:
        return None
    for kind, make in (("sensors", keys.sensors), ("cmd", keys.cmd), ("status", keys.status)):
        if key == make(fleet, agent):
            return kind
    return None


def recording_from_mcap(path: Path, scenario: Scenario,
                        grid: OccupancyGrid) -> tuple[Recording, int]:
    """Rebuild the Recording from ``run.mcap`` alone; returns it and the invalid-message count
    (the recorder's live count, stored in the file, plus anything undecodable now)."""
    meta = read_metadata(path)
    run_mode = meta.get("dfcoa.run", {}).get("mode", "lockstep")
    setup = fleet_setup(scenario, grid)
    limits = messages.Limits.of(scenario)
    col, bad = Collector(setup.n_agents), 0
    for _topic, kind, _t, payload in read_messages(path):
        if kind in Collector.KINDS:
            try:
                col.add(kind, messages.decode(kind, payload, limits))
            except messages.DecodeError:
                bad += 1
    rec = Recording.empty(scenario, setup.offsets, setup.plan, run_mode)
    live = int(meta.get("dfcoa.recorder", {}).get("invalid_messages", 0))
    return col.recording(rec), bad + live
