"""``dfcoa-net world``: the world server as its own OS process (DESIGN.md sections 1-4).

The only clock and the only holder of ground truth. Lockstep tick k: publish clock(k), publish
every live UGV's sensors(k) (overlapping the leader's VL(k), which the agents pair with their
sensors themselves), wait until every live agent answered cmd(k) (a
deadline counts a miss and holds that agent's last command), integrate once, publish
truth(k) = the poses at the start of tick k, the twists applied during it, alive flags,
collisions, and each agent's loop latency. Realtime: tick k starts at k dt/speed of wall time,
uses the newest VL state, and its commands must arrive before the period ends (else a miss:
the newest command is applied).

Before tick 0 it waits for the liveliness tokens of the leader, the recorder and every agent, so
nothing is missed at the start. It ends settle_s after the VL reports the goal (or at the
duration cap), declares its ``done`` token (every process then leaves) and exits 0.

Faults (DESIGN.md sections 4, 8): an agent whose token goes away (killed, frozen past its lease,
cut off) is no longer waited for and gets no sensors; its UGV brakes to rest once it has had no
command for ``cmd_timeout_s`` (``CommandHold``) and stays, an obstacle seen by the others'
LiDAR. When the token comes back (a restart, a reconnect) the agent is served again. Each change
is published as a presence ``Event``; ``truth.alive`` says which agents were up in each tick.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, decoding, stop_on_signals
from dfcoa_net.run.engine import fleet_setup, make_world
from dfcoa_net.state import TruthFrame
from dfcoa_net.world.commands import CommandHold


class _Inbox:
    """What the world is waiting for, filled from zenoh's threads."""

    def __init__(self, n: int):
        self.cond = threading.Condition()
        self.vl: dict[int, object] = {}
        self.cmds: dict[int, object] = {}  # agent id -> newest Command
        self.cmd_arrival: dict[int, float] = {}  # agent id -> perf_counter at arrival
        self.alive: set[tuple[str, str]] = set()
        self.tick = 0  # the tick being run: commands for later ticks cannot be genuine
        self.n = n
        self.changes: list[tuple[str, str, bool, float]] = []  # presence changes to announce

    def agents_up(self) -> set[int]:
        return {int(i) for r, i in self.alive if r == "agent" and i.isdigit()}


def run_world(scenario: Scenario, grid: OccupancyGrid, n_agents: int, net: NetworkConfig,
              lockstep: bool = True, speed: float = 1.0, need_recorder: bool = True) -> int:
    setup = fleet_setup(scenario, grid, n_agents, scenario.seed)
    world = make_world(setup)
    limits = messages.Limits(max_agents=n_agents, max_beams=scenario.lidar.num_beams)
    drops = messages.DropCounter()
    box = _Inbox(n_agents)
    stop = stop_on_signals()

    def on_vl(_key: str, vl) -> None:
        with box.cond:
            if vl.tick in box.vl or (lockstep and vl.tick < box.tick):
                drops.note(messages.DecodeError("vl_state", "stale", "old or repeated tick"))
                return  # the first VL(k) wins
            box.vl[vl.tick] = vl
            box.cond.notify_all()

    def on_cmd(key: str, cmd) -> None:
        if keys.parse_agent_id(key, fs.fleet) != cmd.agent_id:
            drops.note(messages.DecodeError("cmd", "agent", "id does not match the key"))
            return
        with box.cond:
            prev = box.cmds.get(cmd.agent_id)
            if prev is not None and (cmd.tick, cmd.seq) <= (prev.tick, prev.seq):
                drops.note(messages.DecodeError("cmd", "stale", "old tick or seq"))
                return
            if cmd.tick > box.tick:
                drops.note(messages.DecodeError("cmd", "range", "answers a tick not yet sent"))
                return
            box.cmds[cmd.agent_id] = cmd
            box.cmd_arrival[cmd.agent_id] = time.perf_counter()
            box.cond.notify_all()

    def on_alive(role: str, ident: str, up: bool) -> None:
        with box.cond:
            if role != "world" and up != ((role, ident) in box.alive):
                box.changes.append((role, ident, up, time.time()))
            (box.alive.add if up else box.alive.discard)((role, ident))
            box.cond.notify_all()

    def wait(pred, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        with box.cond:
            while not pred():
                left = end - time.monotonic()
                if left <= 0 or stop.is_set():
                    return pred()
                box.cond.wait(min(left, 0.2))
            return True

    fs = FleetSession(net)
    try:
        clock_pub = fs.publisher(keys.clock(fs.fleet))
        truth_pub = fs.publisher(keys.truth(fs.fleet))
        event_pub = fs.publisher(keys.events(fs.fleet))
        sensor_pubs = [fs.publisher(keys.sensors(fs.fleet, i + 1), reliable_block=lockstep)
                       for i in range(n_agents)]
        fs.subscribe(keys.vl_state(fs.fleet), decoding("vl_state", limits, drops, on_vl))
        fs.subscribe(keys.all_cmds(fs.fleet), decoding("cmd", limits, drops, on_cmd))
        fs.watch_alive(on_alive)
        fs.declare_alive("world", "0")
        needed = {("leader", "primary")} | {("agent", str(i + 1)) for i in range(n_agents)}
        if need_recorder:
            needed.add(("recorder", "0"))
        if not wait(lambda: needed <= box.alive, net.startup_timeout_s):
            missing = ", ".join(f"{r} {i}" for r, i in sorted(needed - box.alive))
            print(f"error: not alive after {net.startup_timeout_s:.0f} s: {missing}",
                  flush=True)
            return 3
        with box.cond:
            box.changes.clear()  # the start-up arrivals are not news
        rc = _loop(scenario, world, n_agents, lockstep, speed, net.lockstep_deadline_s, box, wait,
                   stop, clock_pub, truth_pub, sensor_pubs, event_pub)
        fs.declare_done()
        time.sleep(min(0.5, net.lease_s))  # let the done token reach everyone before closing
        return rc
    finally:
        print(drops.summary(), flush=True)
        fs.close()


def _announce(box: _Inbox, event_pub, k: int, dt: float) -> None:
    with box.cond:
        changes, box.changes = box.changes, []
    for role, ident, up, wall_s in changes:
        event_pub.put(messages.encode_event(messages.Event(
            "world", "presence", f"{role}{ident}" if role == "agent" else role,
            "up" if up else "down", k, k * dt, wall_s)))
        print(f"tick {k}: {role} {ident} {'up' if up else 'down'}", flush=True)


def _loop(scenario, world, n_agents, lockstep, speed, cmd_deadline_s, box, wait, stop,
          clock_pub, truth_pub, sensor_pubs, event_pub) -> int:
    dt = scenario.dt_s
    settle_ticks = int(round(scenario.settle_s / dt))
    goal_tick = None
    hold = CommandHold(n_agents, dt, scenario.timeouts.cmd_timeout_s,
                       scenario.controller.max_decel_mps2)
    applied: dict[int, tuple[int, int]] = {}  # agent id -> (tick, seq) of the last command taken
    t_start = time.perf_counter()
    print(f"ticking: t0 {time.time():.3f}", flush=True)  # start-up ends here (bench up reads it)
    k = -1
    for k in range(scenario.n_ticks):
        if stop.is_set():
            break
        if not lockstep:  # realtime: tick k starts at k * dt / speed of wall time
            delay = t_start + k * dt / speed - time.perf_counter()
            if delay > 0 and stop.wait(delay):
                break
        with box.cond:
            box.tick = k
            up = box.agents_up()
        _announce(box, event_pub, k, dt)
        clock_pub.put(messages.encode_clock(k, k * dt))
        # sensing overlaps the leader's step: agents pair sensors(k) with VL(k) themselves,
        # and the world needs VL(k) only for its goal flag, so the results are the same
        frames = [f for f in world.sense() if f.agent_id in up]
        sent_at = time.perf_counter()
        for f in frames:
            sensor_pubs[f.agent_id - 1].put(messages.encode_sensors(f))
        live_ids = {f.agent_id for f in frames}
        if lockstep and not wait(lambda k=k: k in box.vl, cmd_deadline_s):
            print(f"warning: no VL state for tick {k}", flush=True)
        with box.cond:
            vl = box.vl.get(k) if lockstep else (box.vl[max(box.vl)] if box.vl else None)
            for t in [t for t in box.vl if t < k - 64]:
                del box.vl[t]
        # every live agent has until the deadline to answer tick k: in lockstep a generous
        # bound (a miss means a dead or frozen agent), in realtime the end of this tick's period
        deadline_s = (cmd_deadline_s if lockstep
                      else t_start + (k + 1) * dt / speed - time.perf_counter())
        # an agent that goes down meanwhile is not waited for (its token left: killed or cut off)
        wait(lambda k=k, ids=live_ids: all(
            (box.cmds.get(i) is not None and box.cmds[i].tick >= k) or ("agent", str(i))
            not in box.alive for i in ids), max(deadline_s, 0.0))
        latency_ms = np.full(n_agents, np.nan)
        misses = 0
        with box.cond:
            for i in live_ids:
                c = box.cmds.get(i)
                if c is not None and c.tick == k:
                    # one clock (this process's), so the round trip is valid across hosts
                    latency_ms[i - 1] = (box.cmd_arrival[i] - sent_at) * 1e3
                else:
                    misses += 1  # no answer to tick k in time: the last command is held
                if c is not None and (not lockstep or c.tick == k) and (
                        applied.get(i) != (c.tick, c.seq)):
                    hold.received(i - 1, c.v_mps, c.w_radps)
                    applied[i] = (c.tick, c.seq)
            alive = np.array([("agent", str(i + 1)) in box.alive for i in range(n_agents)])
        poses_before = world.poses.copy()
        truth = world.step(hold.twists())
        truth_pub.put(messages.encode_truth(TruthFrame(k, k * dt, poses_before, truth.twists,
                                                        alive, truth.collisions, latency_ms,
                                                        misses)))
        if vl is not None and vl.goal_reached and goal_tick is None:
            goal_tick = k
        if goal_tick is not None and k - goal_tick >= settle_ticks:
            break
    wall = time.perf_counter() - t_start
    ticks = k + 1
    print(f"finished: {ticks} ticks in {wall:.3f} s = {ticks * dt / max(wall, 1e-9):.2f}x "
          "real time", flush=True)
    return 0
