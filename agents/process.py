"""``dfcoa-net agent --id N``: one UGV as its own OS process (DESIGN.md sections 1-3, 6).

A thin shell: it declares exactly two subscriptions, the VL state and its own sensors
(the decentralisation invariant), decodes them strictly (bad messages are dropped and counted),
calls ``AgentCore.step`` once per sensor frame and publishes the command and its status.

Lockstep: a sensor frame of tick k is answered once VL(k) is held (the two come from different
processes and may arrive in either order). Realtime: the newest VL state is used.
"""

from __future__ import annotations

import queue
import threading

from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.localization import LikelihoodField
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, decoding, stop_on_signals
from dfcoa_net.run.engine import fleet_setup, make_agent


class Pairing:
    """Pairs sensor frames with the VL state of the same tick (lockstep) or the newest one.

    Ticks only move forward: a frame no newer than the last one answered, or a VL state of a
    tick already held, is refused (``add_*`` return None), so a replayed old message can
    neither be answered nor disturb the filter.
    """

    def __init__(self, lockstep: bool, keep_ticks: int = 64):
        self.lockstep = lockstep
        self._vl: dict[int, object] = {}
        self._newest = None
        self._pending = None
        self._answered = -1
        self._keep = keep_ticks

    def add_vl(self, vl) -> list | None:
        if vl.tick in self._vl or (self._newest is not None
                                   and vl.tick < self._newest.tick - self._keep):
            return None
        self._vl[vl.tick] = vl
        if self._newest is None or vl.tick > self._newest.tick:
            self._newest = vl
        for t in [t for t in self._vl if t < self._newest.tick - self._keep]:
            del self._vl[t]
        return self._ready()

    def add_sensors(self, frame) -> list | None:
        if frame.tick <= self._answered or (self._pending is not None
                                            and frame.tick <= self._pending.tick):
            return None
        # a newer frame replaces an unanswered older one: answering stale ticks helps no one
        self._pending = frame
        return self._ready()

    def _ready(self) -> list:
        f = self._pending
        if f is None:
            return []
        vl = self._vl.get(f.tick) if self.lockstep else self._newest
        if vl is None and self.lockstep:
            return []
        self._pending = None
        self._answered = f.tick
        return [(f, vl)]


def run_agent(agent_id: int, scenario: Scenario, grid: OccupancyGrid, n_agents: int,
              net: NetworkConfig, lockstep: bool = True) -> int:
    setup = fleet_setup(scenario, grid, n_agents, scenario.seed)
    core = make_agent(setup, agent_id, LikelihoodField(grid, scenario.mcl))
    limits = messages.Limits(max_agents=n_agents, max_beams=scenario.lidar.num_beams)
    drops = messages.DropCounter()
    work: queue.Queue = queue.Queue()
    pairing = Pairing(lockstep)
    lock = threading.Lock()
    stop = stop_on_signals()

    def on_vl(_key: str, vl) -> None:
        with lock:
            ready = pairing.add_vl(vl)
        if ready is None:
            drops.note(messages.DecodeError("vl_state", "stale", "old or repeated tick"))
        for item in ready or ():
            work.put(item)

    def on_sensors(_key: str, frame) -> None:
        if frame.agent_id != agent_id:
            drops.note(messages.DecodeError("sensors", "agent", "another agent's frame"))
            return
        with lock:
            ready = pairing.add_sensors(frame)
        if ready is None:
            drops.note(messages.DecodeError("sensors", "stale", "old or repeated tick"))
        for item in ready or ():
            work.put(item)

    fs = FleetSession(net)
    try:
        cmd_pub = fs.publisher(keys.cmd(fs.fleet, agent_id))
        status_pub = fs.publisher(keys.status(fs.fleet, agent_id), reliable_block=lockstep)
        fs.subscribe(keys.vl_state(fs.fleet), decoding("vl_state", limits, drops, on_vl))
        fs.subscribe(keys.sensors(fs.fleet, agent_id),
                     decoding("sensors", limits, drops, on_sensors))
        fs.leave_with_world(stop)
        fs.declare_alive("agent", agent_id)  # after the subscriptions: ready means ready
        # the decentralisation invariant, stated where a test (and a user) can read it
        print(f"subscriptions: {' '.join(fs.subscriptions)}", flush=True)
        while not stop.is_set():
            try:
                frame, vl = work.get(timeout=0.2)
            except queue.Empty:
                continue
            cmd, status = core.step(frame, vl)
            cmd_pub.put(messages.encode_cmd(cmd))
            status_pub.put(messages.encode_status(status))
    finally:
        print(drops.summary(), flush=True)
        fs.close()
    return 0
