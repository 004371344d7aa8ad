"""``dfcoa-net leader``: the virtual leader as its own OS process (docs/design.md sections 1, 3, 5).

Open, subscribe to the world's clock, step ``VirtualLeader``, publish VL(k) (reliable, blocking
in lockstep; there one tick ahead, VL(k+1) with clock(k), as the VL is open-loop). It publishes
its plan on start and then every ``NetworkConfig.plan_every_ticks`` for late joiners (the
recorder, a restarted agent).

``--standby`` (docs/design.md section 5): a hot standby declares the ``leader/standby`` token,
follows the primary's VL states and the clock without publishing, and takes over when the
primary's token goes away (or when there is no primary at all, as after a restart): it declares
the primary token, resumes from the last VL state it saw (``VirtualLeader.resume``), catches up
to the newest clock tick and publishes from there. The takeover is announced as an ``Event``.
A leader with nothing seen replays its open-loop trajectory from tick 0 up to the clock: the VL
is a function of time alone, so it lands where it would have been.
"""

from __future__ import annotations

import queue
import threading
import time

from dfcoa_net.config import Mode, NetworkConfig, Scenario
from dfcoa_net.fleet import Setup, fleet_setup
from dfcoa_net.leader.core import VirtualLeader
from dfcoa_net.leader.shaper import shaper_for
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages, mission_check
from dfcoa_net.net.gate import Horizon
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.state import Event, Plan


def run_leader(scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig,
               mode: Mode = Mode.lockstep, standby: bool = False) -> int:
    lockstep = mode == Mode.lockstep
    setup = fleet_setup(scenario, grid)
    ticks: queue.Queue = queue.Queue()
    newest = [-1]  # the newest plausible clock tick
    with ProcessShell("leader", "standby" if standby else "primary", net,
                      messages.Limits.of(scenario)) as sh:
        state_pub = sh.publisher(keys.vl_state(sh.fleet), reliable_block=lockstep)
        plan_pub = sh.publisher(keys.vl_plan(sh.fleet))
        ahead = Horizon(net.tick_horizon)

        def on_clock(_key: str, clock) -> None:
            # a clock past the mission, or further ahead of the last one than the world can
            # move, is forged: adopting it would run the VL ahead and stall it there
            plausible = ahead.allows(clock.tick, None if newest[0] < 0 else newest[0])
            if not plausible:
                sh.drop("clock", "future", f"tick {clock.tick}")
            elif sh.fresh("clock", "world", clock.tick, horizon=scenario.n_ticks - 1):
                newest[0] = clock.tick
                ticks.put(clock)

        sh.subscribe("clock", keys.clock(sh.fleet), on_clock)
        sh.leave_with_world()
        refused = mission_check.watch(sh, setup.digest, scenario.name)
        vl, next_tick = VirtualLeader(scenario, setup.plan,
                                      shaper=shaper_for(scenario, grid, setup.plan)), 0
        if standby:
            taken = _stand_by(sh, setup, ticks)
            if taken is None:  # the mission ended with the primary in charge
                return mission_check.EXIT_MISMATCH if refused.is_set() else 0
            vl, next_tick = taken
        sh.ready("primary")
        st = setup.plan.stats
        plan_msg = messages.encode(Plan(setup.plan.waypoints, st.expanded, setup.plan.length_m,
                                        st.seconds))
        plan_pub.put(plan_msg)
        while sh.running(0):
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
                state = vl.step(next_tick, clock.due_s)
                next_tick += 1
                if state.tick >= clock.tick:  # catching up: only states not yet overdue
                    state_pub.put(messages.encode(state))
            if clock.tick % net.plan_every_ticks == 0:
                plan_pub.put(plan_msg)
    return mission_check.EXIT_MISMATCH if refused.is_set() else 0


class _Primary:
    """What a standby knows of the primary: its token, its newest VL state."""

    def __init__(self, sh: ProcessShell):
        self.sh = sh
        self.lock = threading.Lock()
        self.seen = False
        self.gone = threading.Event()
        self.last = None

    def on_vl(self, _key: str, vl) -> None:
        with self.lock:
            if self.sh.fresh("vl_state", "primary", vl.tick):
                self.last = vl

    def on_alive(self, _role: str, ident: str, up: bool) -> None:
        if ident == "primary":
            with self.lock:
                self.seen |= up
            (self.gone.clear if up else self.gone.set)()


def _newest(ticks: queue.Queue, newest):
    """Empty the queue of clock ticks; the newest of them (or ``newest`` when it was empty)."""
    while True:
        try:
            newest = ticks.get_nowait()
        except queue.Empty:
            return newest


def _stand_by(sh: ProcessShell, setup: Setup, ticks: queue.Queue):
    """Wait as the standby; at takeover return (leader, next tick to publish), or None when
    the mission ended first."""
    primary = _Primary(sh)
    sh.subscribe("vl_state", keys.vl_state(sh.fleet), primary.on_vl)
    sh.watch_alive(primary.on_alive, role="leader")
    sh.ready()
    events = sh.publisher(keys.events(sh.fleet))
    started = time.monotonic()
    sh.log.info("standby: following the primary")
    newest = None  # the newest clock tick seen: a standby keeps no backlog (it may wait hours)
    while sh.running(0):
        newest = _newest(ticks, newest)
        if primary.gone.wait(0.05):
            break
        # no primary at all (this is a restarted leader): take over after one lease
        with primary.lock:
            alone = not primary.seen
        if alone and time.monotonic() - started > sh.net.lease_s:
            break
    else:
        return None
    wall = time.time()
    newest = _newest(ticks, newest)  # take over at the newest tick
    with primary.lock:
        last = primary.last
    sc = setup.scenario
    if last is None:
        vl, next_tick = VirtualLeader(sc, setup.plan,
                                      shaper=shaper_for(sc, setup.grid, setup.plan)), 0
    else:
        vl, next_tick = VirtualLeader.resume(sc, setup.plan, last, shaper_for(
            sc, setup.grid, setup.plan, last)), last.tick + 1
    if newest is not None and newest.tick >= next_tick:
        ticks.put(newest)  # the main loop publishes VL(newest) at once
    k = max(next_tick - 1, 0) if newest is None else newest.tick
    sh.log.info("standby: taking over at tick %d from VL(%d)", k, next_tick - 1)
    events.put(messages.encode(Event("leader", "takeover", "leader", "takeover", k,
                                     k * sc.dt_s, wall,
                                     f"standby took over from VL({next_tick - 1})")))
    return vl, next_tick
