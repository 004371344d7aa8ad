"""``dfcoa-net leader``: the virtual leader as its own OS process (DESIGN.md sections 1, 3, 5).

A thin shell around ``VirtualLeader``: on every world clock tick k it steps and publishes
VL(k) (reliable, blocking in lockstep; there one tick ahead, VL(k+1) with clock(k), as the VL is
open-loop); it publishes its plan on start and then every
``NetworkConfig.plan_every_ticks`` for late joiners (the recorder, a restarted agent).

``--standby`` (DESIGN.md section 5): a hot standby declares the ``leader/standby`` token, follows
the primary's VL states and the clock without publishing, and takes over when the primary's
token goes away (or when there is no primary at all, as after a restart): it declares the
primary token, resumes from the last VL state it saw (``VirtualLeader.resume``), catches up to
the newest clock tick and publishes from there. The takeover is announced as an ``Event``.
A leader restarted with nothing seen (no primary left) replays its open-loop trajectory from
tick 0 up to the clock: the VL is a function of time alone, so it lands where it would have been.
"""

from __future__ import annotations

import queue
import threading
import time

from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.leader import VirtualLeader
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, decoding, stop_on_signals
from dfcoa_net.run.engine import fleet_setup


class _Standby:
    """What a standby knows of the primary: its token, its newest VL state."""

    def __init__(self):
        self.lock = threading.Lock()
        self.primary_seen = False
        self.primary_gone = threading.Event()
        self.last = None

    def on_vl(self, _key: str, vl) -> None:
        with self.lock:
            if self.last is None or vl.tick > self.last.tick:
                self.last = vl

    def on_alive(self, role: str, ident: str, up: bool) -> None:
        if role == "leader" and ident == "primary":
            with self.lock:
                self.primary_seen |= up
            (self.primary_gone.clear if up else self.primary_gone.set)()


def run_leader(scenario: Scenario, grid: OccupancyGrid, n_agents: int, net: NetworkConfig,
               lockstep: bool = True, standby: bool = False) -> int:
    setup = fleet_setup(scenario, grid, n_agents, scenario.seed)
    limits = messages.Limits(max_agents=n_agents, max_beams=scenario.lidar.num_beams)
    drops = messages.DropCounter()
    ticks: queue.Queue = queue.Queue()
    stop = stop_on_signals()

    fs = FleetSession(net)
    try:
        state_pub = fs.publisher(keys.vl_state(fs.fleet), reliable_block=lockstep)
        plan_pub = fs.publisher(keys.vl_plan(fs.fleet))
        fs.subscribe(keys.clock(fs.fleet), decoding("clock", limits, drops,
                                                    lambda _k, clock: ticks.put(clock)))
        fs.leave_with_world(stop)
        vl = VirtualLeader(scenario, setup.plan)
        next_tick = 0
        if standby:
            taken = _stand_by(scenario, setup, fs, limits, drops, stop, ticks, net)
            if taken is None:
                return 0  # the mission ended with the primary in charge
            vl, next_tick = taken
        fs.declare_alive("leader", "primary")
        plan_msg = messages.encode_vl_plan(setup.plan.waypoints, setup.plan.stats.expanded,
                                           setup.plan.length_m, setup.plan.stats.seconds)
        plan_pub.put(plan_msg)
        while not stop.is_set():
            try:
                clock = ticks.get(timeout=0.2)
            except queue.Empty:
                continue
            # lockstep: the VL is open-loop (its states depend on nothing the fleet does), so
            # VL(k+1) goes out with clock(k) and is already there when sensors(k+1) arrive;
            # the same states, one hop less on every tick's critical path.
            # realtime: paced by the clock; a skipped clock still advances the VL through
            # every tick it missed, and only the newest state is sent.
            target = clock.tick + (1 if lockstep else 0)
            if target < next_tick:
                continue  # an old or repeated clock: its VL state was already published
            while next_tick <= target:
                state = vl.step(next_tick)
                next_tick += 1
                if state.tick >= clock.tick:  # catching up: only states not yet overdue
                    state_pub.put(messages.encode_vl_state(state))
            if clock.tick % net.plan_every_ticks == 0:
                plan_pub.put(plan_msg)
    finally:
        print(drops.summary(), flush=True)
        fs.close()
    return 0


def _stand_by(scenario, setup, fs, limits, drops, stop, ticks, net):
    """Wait as the standby; at takeover return (leader, next tick to publish), or None when
    the mission ended first."""
    sb = _Standby()
    fs.subscribe(keys.vl_state(fs.fleet), decoding("vl_state", limits, drops, sb.on_vl))
    fs.watch_alive(sb.on_alive)
    fs.declare_alive("leader", "standby")
    events = fs.publisher(keys.events(fs.fleet))
    started = time.monotonic()
    print("standby: following the primary", flush=True)
    while not stop.is_set():
        if sb.primary_gone.wait(0.05):
            break
        # no primary at all (this is a restarted leader): take over after one lease
        with sb.lock:
            alone = not sb.primary_seen
        if alone and time.monotonic() - started > net.lease_s:
            break
    else:
        return None
    wall = time.time()
    newest = None
    while True:  # the clock ticks seen so far: take over at the newest one
        try:
            newest = ticks.get_nowait()
        except queue.Empty:
            break
    with sb.lock:
        last = sb.last
    if last is None:
        vl, next_tick = VirtualLeader(scenario, setup.plan), 0
    else:
        vl, next_tick = VirtualLeader.resume(scenario, setup.plan, last), last.tick + 1
    if newest is not None and newest.tick >= next_tick:
        ticks.put(newest)  # the main loop publishes VL(newest) at once
    k = max(next_tick - 1, 0) if newest is None else newest.tick
    print(f"standby: taking over at tick {k} from VL({next_tick - 1})", flush=True)
    events.put(messages.encode_event(messages.Event(
        "leader", "takeover", "leader", "takeover", k, k * scenario.dt_s, wall,
        f"standby took over from VL({next_tick - 1})")))
    return vl, next_tick
