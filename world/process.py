"""``dfcoa-net world``: the world server as its own OS process (docs/design.md sections 1-4).

The only clock and the only holder of ground truth. Lockstep tick k: publish clock(k), publish
every live UGV's sensors(k) (overlapping the leader's VL(k), which the agents pair with their
sensors themselves), wait until every live agent answered cmd(k) (a deadline counts a miss and
holds that agent's last command), integrate once, publish truth(k) = the poses at the start of
tick k, the twists applied during it, alive flags, collisions, and each agent's loop latency.
Realtime: tick k starts at k dt/speed of wall time, uses the newest VL state, and its commands
must arrive before the period ends (else a miss: the newest command is applied).

Phases: configure (publishers, subscriptions, token), wait for ready (the tokens of the leader,
the recorder and every agent), run (until ``StopRule``), done (the ``done`` token: every process
then leaves).

Faults (docs/design.md sections 4, 8): an agent whose token goes away is no longer waited for
and gets no sensors; its UGV brakes to rest once it has had no command for ``cmd_timeout_s``
(``CommandHold``) and stays, an obstacle seen by the others' LiDAR. When the token comes back
the agent is served again. Each change is published as a presence ``Event``.
"""

from __future__ import annotations

import hashlib
import time

import numpy as np

from dfcoa_net.config import Mode, NetworkConfig, Scenario
from dfcoa_net.fleet import StopRule, fleet_setup, make_world, wall_timeout_s
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages, mission_check
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.state import Clock, Event, MissionEnd, TruthFrame
from dfcoa_net.world.commands import CommandHold
from dfcoa_net.world.inbox import Inbox


def run_world(scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig,
              mode: Mode = Mode.lockstep, speed: float = 1.0) -> int:
    lockstep = mode == Mode.lockstep
    setup = fleet_setup(scenario, grid)
    world = make_world(setup)
    n = scenario.formation.n_agents
    # how long a token may go without traffic: lockstep's answer deadline, realtime's braking
    traffic_s = (net.lockstep_deadline_s if lockstep
                 else wall_timeout_s(scenario.timeouts.cmd_timeout_s, speed))
    with ProcessShell("world", 0, net, messages.Limits.of(scenario)) as sh:
        box = Inbox(sh, lockstep, traffic_s)
        pubs = {"clock": sh.publisher(keys.clock(sh.fleet)),
                "truth": sh.publisher(keys.truth(sh.fleet)),
                "event": sh.publisher(keys.events(sh.fleet)),
                "end": sh.publisher(keys.mission_end(sh.fleet)),
                "sensors": [sh.publisher(keys.sensors(sh.fleet, i + 1), reliable_block=lockstep)
                            for i in range(n)]}
        sh.subscribe("vl_state", keys.vl_state(sh.fleet), box.on_vl)
        sh.subscribe("cmd", keys.all_cmds(sh.fleet), box.on_cmd)
        sh.watch_alive(box.on_alive)
        mission_check.announce(sh, setup.digest)
        sh.ready()
        needed = {("leader", "primary"), ("recorder", "0")} | {
            ("agent", str(i + 1)) for i in range(n)}
        # every token, and still every token a while later: a process of another mission
        # hears the digest and leaves in that time (net/mission_check.py)
        while True:
            if not box.wait(lambda: needed <= box.alive, net.startup_timeout_s):
                missing = ", ".join(f"{r} {i}" for r, i in sorted(needed - box.alive))
                sh.log.error("not alive after %.0f s: %s", net.startup_timeout_s, missing)
                return 3
            if sh.stop.wait(mission_check.SETTLE_S) or needed <= box.alive:
                break
        with box.cond:
            box.changes.clear()  # the start-up arrivals are not news
        end = _run(scenario, world, box, pubs, net.lockstep_deadline_s, speed)
        sh.flush_telemetry()  # its histograms reach the recorder before the mission ends
        pubs["end"].put(messages.encode(end))  # the last word, then the done token
        sh.log.info("end: tick %d (%s), %d collisions, %d deadline misses", end.last_tick,
                    end.reason, end.collisions, end.deadline_misses)
        sh.declare_done()
        time.sleep(min(0.5, net.lease_s))  # let the done token reach everyone before closing
    return 0


def _announce(box: Inbox, event_pub, k: int, dt: float) -> None:
    with box.cond:
        changes, box.changes = box.changes, []
    for role, ident, up, wall_s in changes:
        target = f"{role}{ident}" if role == "agent" else role
        event_pub.put(messages.encode(Event("world", "presence", target, "up" if up else "down",
                                            k, k * dt, wall_s)))
        box.sh.log.info("tick %d: %s %s %s", k, role, ident, "up" if up else "down")


def _run(scenario: Scenario, world, box: Inbox, pubs: dict, cmd_deadline_s: float,
         speed: float) -> MissionEnd:
    dt, n, lockstep = scenario.dt_s, scenario.formation.n_agents, box.lockstep
    stop_rule = StopRule(scenario)
    digest = hashlib.blake2b(digest_size=16)  # of every truth payload, for the recorder's check
    collisions = misses_total = 0
    hold = CommandHold(n, dt, scenario.timeouts.cmd_timeout_s,
                       scenario.controller.max_decel_mps2)
    applied: dict[int, tuple[int, int]] = {}  # agent id -> (tick, seq) of the last command taken
    box.start_clock()
    t_start = time.perf_counter()
    wall_start = time.time()  # the same instant on the Unix clock the other processes share
    box.sh.log.info("ticking")
    last = -1  # the last tick run to the end
    for k in range(scenario.n_ticks):
        if not lockstep:  # realtime: tick k starts at k * dt / speed of wall time
            delay = t_start + k * dt / speed - time.perf_counter()
            if delay > 0 and box.sh.stop.wait(delay):
                break
        if box.sh.stop.is_set():
            break
        began = time.perf_counter()
        # latencies count from when the tick was due, not from when it ran (design 12): a
        # stalled world shows as the lateness and loop latencies of every tick it delayed
        due = began if lockstep else t_start + k * dt / speed
        box.sh.record_ms("clock_lateness", (began - due) * 1e3)
        with box.cond:
            box.tick = k
            up = box.agents_up()
            now = time.perf_counter()
            waited = {i for i in up if box.present(i, now)}  # a token with traffic
            leader = box.leader_present(now)
            box.due_at[k] = due
            box.due_at.pop(k - 64, None)  # an answer later than that is no loop any more
        _announce(box, pubs["event"], k, dt)
        pubs["clock"].put(messages.encode(Clock(k, k * dt, wall_start + (due - t_start))))
        # sensing overlaps the leader's step: agents pair sensors(k) with VL(k) themselves,
        # and the world needs VL(k) only for its goal flag, so the results are the same
        frames = [f for f in world.sense() if f.agent_id in up]
        sent_at: dict[int, float] = {}
        for f in frames:
            # stamped before its own put: an answer cannot come before its question (one
            # clock, this process's, so the round trip is valid across hosts)
            sent_at[f.agent_id] = time.perf_counter()
            pubs["sensors"][f.agent_id - 1].put(messages.encode(f))
        live_ids = {f.agent_id for f in frames} & waited
        if lockstep and not box.wait(lambda k=k: k in box.vl,
                                     cmd_deadline_s if leader else 0.0):
            if leader:
                box.sh.log.warning("no VL state for tick %d", k)
        with box.cond:
            vl = box.vl.get(k) if lockstep else (box.vl[max(box.vl)] if box.vl else None)
        # every live agent has until the deadline to answer tick k: in lockstep a generous
        # bound (a miss means a dead or frozen agent), in realtime the end of this tick's period
        deadline_s = (cmd_deadline_s if lockstep
                      else t_start + (k + 1) * dt / speed - time.perf_counter())
        # an agent that goes down meanwhile is not waited for (its token left: killed or cut off)
        box.wait(lambda k=k, ids=live_ids: all(
            (box.cmds.get(i) is not None and box.cmds[i].tick >= k) or ("agent", str(i))
            not in box.alive for i in ids), max(deadline_s, 0.0))
        latency_ms = np.full(n, np.nan)
        misses = 0
        with box.cond:
            for i in live_ids:
                c = box.cmds.get(i)
                if c is not None and c.tick == k:
                    latency_ms[i - 1] = (box.cmd_arrival[i] - sent_at[i]) * 1e3
                else:
                    misses += 1  # no answer to tick k in time: the last command is held
                if c is not None and (not lockstep or c.tick == k) and (
                        applied.get(i) != (c.tick, c.seq)):
                    hold.received(i - 1, c.v_mps, c.w_radps)
                    applied[i] = (c.tick, c.seq)
            alive = np.array([i + 1 in waited for i in range(n)])
        poses_before = world.poses.copy()
        truth = world.step(hold.twists())
        payload = messages.encode(TruthFrame(k, k * dt, poses_before, truth.twists, alive,
                                             truth.collisions, latency_ms, misses))
        digest.update(payload)
        pubs["truth"].put(payload)
        collisions += len(truth.collisions)
        misses_total += misses
        box.sh.record_ms("tick", (time.perf_counter() - began) * 1e3)
        last = k
        if stop_rule.done_after(k, vl, truth.poses, alive):
            break
    wall = time.perf_counter() - t_start
    box.sh.log.info("finished: %d ticks in %.3f s = %.2fx real time", last + 1, wall,
                    (last + 1) * dt / max(wall, 1e-9))
    return MissionEnd(last, stop_rule.reason, collisions, misses_total, digest.hexdigest())
