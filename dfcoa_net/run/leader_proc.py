"""``dfcoa-net leader``: the virtual leader as its own OS process (DESIGN.md sections 1, 3, 5).

A thin shell around ``VirtualLeader``: on every world clock tick k it steps once and publishes
VL(k) (reliable, blocking in lockstep); it publishes its plan on start and then every
``NetworkConfig.plan_every_ticks`` for late joiners (the recorder, a restarted agent).
"""

from __future__ import annotations

import queue

from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.leader import VirtualLeader
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, decoding, stop_on_signals
from dfcoa_net.run.engine import fleet_setup


def run_leader(scenario: Scenario, grid: OccupancyGrid, n_agents: int, net: NetworkConfig,
               lockstep: bool = True) -> int:
    setup = fleet_setup(scenario, grid, n_agents, scenario.seed)
    vl = VirtualLeader(scenario, setup.plan)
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
        fs.declare_alive("leader", "primary")
        plan_msg = messages.encode_vl_plan(setup.plan.waypoints, setup.plan.stats.expanded,
                                           setup.plan.length_m, setup.plan.stats.seconds)
        plan_pub.put(plan_msg)
        next_tick = 0
        while not stop.is_set():
            try:
                clock = ticks.get(timeout=0.2)
            except queue.Empty:
                continue
            if clock.tick < next_tick:
                continue  # an old or repeated clock: VL(k) was already published
            # realtime: a skipped clock still advances the VL through every tick it missed
            while next_tick <= clock.tick:
                state = vl.step(next_tick)
                next_tick += 1
            state_pub.put(messages.encode_vl_state(state))
            if clock.tick % net.plan_every_ticks == 0:
                plan_pub.put(plan_msg)
    finally:
        print(drops.summary(), flush=True)
        fs.close()
    return 0
