"""From the fleet's messages to a ``Recording``: the per-tick store the recorder fills live and
``dfcoa-net report`` refills from the run's MCAP files (docs/design.md section 9).

``Collector`` keeps, per tick, the world's truth, VL(k), each agent's command and status, the
events and the world's last word (``MissionEnd``); ``recording`` assembles the complete ticks
into the same ``Recording`` the in-process engine builds, with the ticks it misses and the
digest of the truth frames it kept, so that the verdict can compare its view with the world's.
A message whose tick lies beyond what the world's clock makes possible (more than
``horizon_ticks`` past the newest clock tick, or past the mission's last tick) is refused, so
one forged far-future frame cannot take the place of the world's own.
"""

from __future__ import annotations

import functools
import hashlib
import threading
from dataclasses import asdict
from pathlib import Path

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.metrics.latency import decode
from dfcoa_net.net import keys, messages
from dfcoa_net.net.gate import Horizon
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.mcap_log import read_messages, read_metadata
from dfcoa_net.state import MODES


class Collector:
    """Per-tick store of decoded messages; ``recording()`` assembles the complete ticks."""

    KINDS = ("clock", "truth", "vl_state", "cmd", "status", "event", "end", "hdr")

    def __init__(self, n_agents: int, n_ticks: int, horizon_ticks: int = 5):
        self.n, self.n_ticks, self.horizon = n_agents, n_ticks, horizon_ticks
        self.lock = threading.Lock()
        self.clock = -1  # the newest plausible clock tick
        self._clock_ahead = Horizon(horizon_ticks)
        self.truth: dict[int, object] = {}
        self.vl: dict[int, object] = {}
        self.cmds: dict[int, dict[int, object]] = {}
        self.status: dict[int, dict[int, object]] = {}
        self.events: list = []
        self.end = None  # the world's MissionEnd
        self.loop_latency = None  # every control-loop histogram added up (one histogram)
        self._intervals: set = set()  # (source, start) of those added: a repeat adds nothing

    def add(self, kind: str, msg) -> str | None:
        """Store a message; None when kept, else why not ("repeat": the first one per (kind,
        tick, agent) wins, so a replayed old message changes nothing; "future": a tick the
        clock does not allow yet)."""
        with self.lock:
            if kind == "hdr":
                return self._add_latency(msg)
            if kind == "event":
                if msg in self.events:
                    return "repeat"
                self.events.append(msg)
                return None
            if kind == "end":
                if self.end is not None:
                    return "repeat"
                self.end = msg
                return None
            if kind == "clock":  # the world's clock cannot jump, nor pass the mission's end
                if msg.tick >= self.n_ticks or not self._clock_ahead.allows(
                        msg.tick, None if self.clock < 0 else self.clock):
                    return "future"
                self.clock = max(self.clock, msg.tick)
                return None
            if msg.tick > min(self.clock + self.horizon, self.n_ticks - 1 + self.horizon):
                return "future"
            if kind == "truth":
                store, key = self.truth, msg.tick
            elif kind == "vl_state":
                store, key = self.vl, msg.tick
            else:
                store = (self.cmds if kind == "cmd" else self.status).setdefault(msg.tick, {})
                key = msg.agent_id
            if key in store:
                return "repeat"
            store[key] = msg
            return None

    def _add_latency(self, msg) -> str | None:
        if msg.metric != "control_loop":
            return None
        if (msg.source, msg.start_s) in self._intervals:
            return "repeat"
        self._intervals.add((msg.source, msg.start_s))
        h = decode(msg.histogram)
        if self.loop_latency is None:
            self.loop_latency = h
        else:
            self.loop_latency.add(h)
        return None

    def next_segment(self) -> None:
        """A restarted recorder's file follows: its clock picks up where that recorder joined,
        so the clock's reference starts over (as it did for that recorder, live)."""
        with self.lock:
            self.clock = -1

    def complete(self) -> bool:
        """The world's last word is here and every tick up to it, from the first this
        collector holds (a restarted recorder's first), is held."""
        with self.lock:
            first = min(self.truth, default=0)
            return self.end is not None and all(
                k in self.truth for k in range(first, self.end.last_tick + 1))

    def recording(self, rec: Recording) -> Recording:
        with self.lock:
            first_vl = min(self.vl, default=None)
            vl = None
            digest = hashlib.blake2b(digest_size=16)
            for k in sorted(t for t in self.truth if first_vl is not None and t >= first_vl):
                # a tick without VL(k) (the leader cut off, or taken over) holds the last one
                vl = self.vl.get(k, vl)
                tr = self.truth[k]
                digest.update(messages.encode(tr))
                cmds = np.zeros((self.n, 2))
                for i, c in self.cmds.get(k, {}).items():
                    cmds[i - 1] = (c.v_mps, c.w_radps)
                rec.append(k * rec.dt_s, tr.poses, tr.twists, tr.alive, vl,
                           self.status.get(k, {}), cmds, tr.collisions, tr.latency_ms,
                           tr.deadline_misses, tick=k)
            rec.events = [dict(vars(e)) for e in sorted(self.events,
                                                        key=lambda e: (e.wall_s, e.tick))]
            last = self.end.last_tick if self.end is not None else max(self.truth, default=-1)
            held = set(rec.ticks_held)
            rec.missing_ticks = [k for k in range(last + 1) if k not in held]
            rec.end = asdict(self.end) if self.end is not None else None
            # a world stopped by a signal (up's Ctrl-C, SIGTERM) ended a mission it had not
            # finished: the run was interrupted, as a Ctrl-C of simulate is
            rec.interrupted = rec.end is not None and rec.end["reason"] == "stopped"
            rec.truth_digest = digest.hexdigest()
            if self.loop_latency is not None:
                rec.latency_hdr = self.loop_latency.encode().decode()
        return rec.finish(MODES)


@functools.lru_cache(maxsize=4096)  # a fleet has a few dozen keys: classify each once
def kind_of(key: str, fleet: str) -> str | None:
    """The message kind a key expression of this fleet carries (None: not one of ours)."""
    fixed = {keys.clock(fleet): "clock", keys.truth(fleet): "truth",
             keys.vl_state(fleet): "vl_state", keys.vl_plan(fleet): "vl_plan",
             keys.events(fleet): "event", keys.mission_end(fleet): "end",
             keys.scenario(fleet): "scenario"}
    if key in fixed:
        return fixed[key]
    telemetry = keys.parse_telemetry(key, fleet)
    if telemetry is not None:
        return telemetry
    agent = keys.parse_agent_id(key, fleet)
    if agent is None:
        return None
    for kind, make in (("sensors", keys.sensors), ("cmd", keys.cmd), ("status", keys.status)):
        if key == make(fleet, agent):
            return kind
    return None


def recording_from_mcap(paths: list[Path], scenario: Scenario,
                        grid: OccupancyGrid) -> tuple[Recording, int]:
    """Rebuild the Recording from the run's MCAP files alone (``run.mcap`` and, after recorder
    restarts, ``run.1.mcap``, ...); returns it and the invalid-message count (the recorders'
    live counts, stored in the files, plus anything undecodable now)."""
    setup = fleet_setup(scenario, grid)
    limits = messages.Limits.of(scenario)
    col, bad, live, run_mode = Collector(setup.n_agents, scenario.n_ticks), 0, 0, "lockstep"
    for i, path in enumerate(paths):
        if i:
            col.next_segment()
        meta = read_metadata(path)
        run_mode = meta.get("dfcoa.run", {}).get("mode", run_mode)
        live += int(meta.get("dfcoa.recorder", {}).get("invalid_messages", 0))
        for _topic, kind, _t, payload in read_messages(path):
            if kind in Collector.KINDS:
                try:
                    col.add(kind, messages.decode(kind, payload, limits))
                except messages.DecodeError:
                    bad += 1
    rec = Recording.empty(scenario, setup.offsets, setup.plan, run_mode)
    return col.recording(rec), bad + live


def mcap_segments(run_dir: Path) -> list[Path]:
    """The run's MCAP files in the order they were written."""
    extra = sorted(run_dir.glob("run.*.mcap"), key=lambda p: int(p.stem.split(".")[1])
                   if p.stem.split(".")[1].isdigit() else 0)
    first = run_dir / "run.mcap"
    return ([first] if first.exists() else []) + extra
