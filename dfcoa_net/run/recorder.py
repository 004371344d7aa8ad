"""``dfcoa-net record``: collects what the fleet publishes and writes the run directory.

It subscribes to every topic of the fleet, decodes strictly (bad messages are dropped and
counted), and keeps per tick the world's truth, VL(k), each agent's command and status. When
the world's liveliness token goes away (the mission ended) or on SIGINT/SIGTERM, it assembles
the same ``Recording`` the in-process engine builds and writes ``arrays.npz``, ``metrics.json``,
``report.md`` and ``plots/``. Every valid message of every topic also goes, as received, into
``run.mcap`` (flushed as it goes); ``dfcoa-net report`` can rebuild everything from it alone.
"""

from __future__ import annotations

import functools
import threading
import time
from pathlib import Path

import numpy as np

from dfcoa_net.agent import MODES
from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, stop_on_signals
from dfcoa_net.run.engine import fleet_setup
from dfcoa_net.run.mcap_log import McapLog, read_messages, read_metadata
from dfcoa_net.run.recording import Recording
from dfcoa_net.run.rundir import write_outputs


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


def run_recorder(scenario: Scenario, grid: OccupancyGrid, n_agents: int, net: NetworkConfig,
                 run_dir: Path, run_mode: str = "lockstep", plots: bool = True) -> int:
    setup = fleet_setup(scenario, grid, n_agents, scenario.seed)
    limits = messages.Limits(max_agents=n_agents, max_beams=scenario.lidar.num_beams)
    drops = messages.DropCounter()
    col = Collector(n_agents)
    stop = stop_on_signals()
    run_dir.mkdir(parents=True, exist_ok=True)
    log = McapLog(run_dir / "run.mcap")
    log.metadata("dfcoa.run", {"mode": run_mode, "scenario": scenario.name,
                               "agents": n_agents, "seed": scenario.seed})
    log_lock = threading.Lock()

    def on_any(key: str, payload: bytes) -> None:
        kind = kind_of(key, fs.fleet)
        if kind is None:
            return
        try:
            msg = messages.decode(kind, payload, limits)
        except messages.DecodeError as exc:
            drops.note(exc)
            return
        with log_lock:  # every valid message of every topic, as received
            log.write(key, kind, payload, time.time_ns())
        if kind in Collector.KINDS and not col.add(kind, msg):
            drops.note(messages.DecodeError(kind, "stale", "repeated tick"))

    fs = FleetSession(net)
    try:
        fs.subscribe(keys.everything(fs.fleet), on_any)
        fs.leave_with_world(stop)  # the world finished (or died): the mission is over
        fs.declare_alive("recorder", "0")
        while not stop.wait(0.2):
            pass
    finally:
        print(drops.summary(), flush=True)
        fs.close()
        with log_lock:
            log.metadata("dfcoa.recorder", {"invalid_messages": drops.total})
            log.close()
    rec = Recording.empty(scenario, n_agents, scenario.seed, setup.offsets, setup.plan,
                          run_mode=run_mode)
    rec = col.recording(rec)
    if rec.ticks == 0:
        print("error: nothing was recorded", flush=True)
        return 4
    rec.save(run_dir / "arrays.npz")
    write_outputs(rec, grid, scenario, run_dir, plots=plots, invalid_messages=drops.total)
    return 0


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
    n = scenario.formation.n_agents
    setup = fleet_setup(scenario, grid, n, scenario.seed)
    limits = messages.Limits(max_agents=n, max_beams=scenario.lidar.num_beams)
    col, bad = Collector(n), 0
    for _topic, kind, _t, payload in read_messages(path):
        if kind in Collector.KINDS:
            try:
                col.add(kind, messages.decode(kind, payload, limits))
            except messages.DecodeError:
                bad += 1
    rec = Recording.empty(scenario, n, scenario.seed, setup.offsets, setup.plan, run_mode)
    live = int(meta.get("dfcoa.recorder", {}).get("invalid_messages", 0))
    return col.recording(rec), bad + live
