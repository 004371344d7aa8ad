"""``dfcoa-net agent --id N``: one UGV as its own OS process (DESIGN.md sections 1-3, 6).

A thin shell: it declares exactly two subscriptions, the VL state and its own sensors
(the decentralisation invariant), decodes them strictly (bad messages are dropped and counted),
calls ``AgentCore.step`` once per sensor frame and publishes the command and its status.

Lockstep: a sensor frame of tick k is answered once VL(k) is held (the two come from different
processes and may arrive in either order). Realtime: the newest VL state is used.

Faults (DESIGN.md section 6): every ``timeouts.checkpoint_every_ticks`` it writes its checkpoint
(estimate, covariance, odometry; atomically). Started with ``--resume`` it waits for its first
sensor frame and starts its filter at the checkpoint moved by the odometry since, instead of at
its initial pose. In realtime, when its sensors stop for ``timeouts.sensor_timeout_s`` it sends
one stop command (lockstep has no wall-clock timeouts: a slow world is not a dead one).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from dfcoa_net.config import NetworkConfig, Scenario
from dfcoa_net.localization import LikelihoodField
from dfcoa_net.localization.motion import apply_odometry_increment
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, decoding, stop_on_signals
from dfcoa_net.run import checkpoint as ckpt
from dfcoa_net.run.engine import agent_rng, fleet_setup, make_agent
from dfcoa_net.state import Command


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


def _resumed_core(setup, agent_id: int, field, saved: ckpt.Checkpoint, frame):
    """The agent's core started at its checkpoint moved by the odometry since it was written
    (the UGV braked on after its agent died); the covariance grows by the MCL's initial one
    to cover the odometry's error over that stretch."""
    from dfcoa_net.agent import AgentCore

    sc = setup.scenario
    pose = apply_odometry_increment(saved.pose, saved.odom_pose, frame.odom_pose)
    cov = saved.cov + np.diag(sc.mcl.initial_cov_diag)
    return AgentCore(agent_id, sc, setup.grid, setup.offsets[agent_id - 1], pose,
                     agent_rng(setup.seed, agent_id), likelihood_field=field, initial_cov=cov)


class _Answerer:
    """Answers each paired (sensors, VL) at once, in the zenoh thread that completed the pair:
    a hand-over to another thread costs a wake-up on every tick's critical path. It also
    writes the checkpoint and, from the main thread, sends the stop when sensors stop."""

    def __init__(self, agent_id, core, setup, field, saved, cmd_pub, status_pub, checkpoint,
                 every_ticks: int):
        self.lock = threading.Lock()  # one step at a time; the pairing is under it too
        self.agent_id, self.core, self.setup, self.field = agent_id, core, setup, field
        self.saved, self.cmd_pub, self.status_pub = saved, cmd_pub, status_pub
        self.checkpoint, self.every = checkpoint, every_ticks
        # stop commands reuse the last tick with a newer seq (so the world takes them); every
        # later command's seq is shifted past them
        self.steps, self.extra_seq, self.stopped = 0, 0, False
        self.last_frame_at: float | None = None
        self.last_tick = -1

    def answer(self, frame, vl) -> None:  # called with self.lock held
        if self.saved is not None:
            self.core = _resumed_core(self.setup, self.agent_id, self.field, self.saved, frame)
            self.saved = None
        cmd, status = self.core.step(frame, vl)
        if self.extra_seq:
            cmd = Command(cmd.agent_id, cmd.tick, cmd.seq + self.extra_seq, cmd.v_mps,
                          cmd.w_radps, cmd.compute_s)
        self.cmd_pub.put(messages.encode_cmd(cmd))
        self.status_pub.put(messages.encode_status(status))
        self.steps, self.stopped = self.steps + 1, False
        self.last_frame_at, self.last_tick = time.monotonic(), frame.tick
        # staggered by id: a fleet's agents do not all hit the disk in the same tick
        if self.checkpoint is not None and (frame.tick + self.agent_id) % self.every == 0:
            ckpt.Checkpoint(self.agent_id, frame.tick, status.pose_est, status.cov,
                            np.asarray(frame.odom_pose, dtype=float)).save(self.checkpoint)

    def stop_if_starved(self, timeout_s: float) -> None:
        with self.lock:
            if (self.stopped or self.last_frame_at is None
                    or time.monotonic() - self.last_frame_at <= timeout_s):
                return
            self.cmd_pub.put(messages.encode_cmd(Command(
                self.agent_id, self.last_tick, self.steps + self.extra_seq, 0.0, 0.0, 0.0)))
            self.extra_seq, self.stopped = self.extra_seq + 1, True
        print(f"warning: no sensors for {timeout_s} s after tick {self.last_tick}: stop sent",
              flush=True)


def run_agent(agent_id: int, scenario: Scenario, grid: OccupancyGrid, n_agents: int,
              net: NetworkConfig, lockstep: bool = True, checkpoint: Path | None = None,
              resume: bool = False) -> int:
    setup = fleet_setup(scenario, grid, n_agents, scenario.seed)
    field = LikelihoodField(grid, scenario.mcl)
    core = make_agent(setup, agent_id, field)
    saved = None
    if resume:
        try:
            saved = ckpt.load(checkpoint, agent_id)
            print(f"resume: checkpoint of tick {saved.tick} at "
                  f"({saved.pose[0]:.2f}, {saved.pose[1]:.2f})", flush=True)
        except ckpt.CheckpointError as exc:
            print(f"warning: {exc}; starting from the initial pose", flush=True)
    limits = messages.Limits(max_agents=n_agents, max_beams=scenario.lidar.num_beams)
    drops = messages.DropCounter()
    pairing = Pairing(lockstep)
    stop = stop_on_signals()

    fs = FleetSession(net)
    try:
        ans = _Answerer(
            agent_id, core, setup, field, saved, fs.publisher(keys.cmd(fs.fleet, agent_id)),
            fs.publisher(keys.status(fs.fleet, agent_id), reliable_block=lockstep), checkpoint,
            scenario.timeouts.checkpoint_every_ticks)

        def offer(add, msg, topic: str) -> None:
            """Pair ``msg`` (``add``: the pairing's method for it) and answer what is ready."""
            with ans.lock:
                ready = add(msg)
                for frame, vl in ready or ():
                    ans.answer(frame, vl)
            if ready is None:
                drops.note(messages.DecodeError(topic, "stale", "old or repeated tick"))

        def on_sensors(_key: str, frame) -> None:
            if frame.agent_id != agent_id:
                drops.note(messages.DecodeError("sensors", "agent", "another agent's frame"))
                return
            offer(pairing.add_sensors, frame, "sensors")

        fs.subscribe(keys.vl_state(fs.fleet), decoding(
            "vl_state", limits, drops, lambda _k, vl: offer(pairing.add_vl, vl, "vl_state")))
        fs.subscribe(keys.sensors(fs.fleet, agent_id),
                     decoding("sensors", limits, drops, on_sensors))
        fs.leave_with_world(stop)
        fs.declare_alive("agent", agent_id)  # after the subscriptions: ready means ready
        # the decentralisation invariant, stated where a test (and a user) can read it
        print(f"subscriptions: {' '.join(fs.subscriptions)}", flush=True)
        while not stop.wait(0.05):
            if not lockstep:  # lockstep has no wall-clock timeouts: slow is not dead
                ans.stop_if_starved(scenario.timeouts.sensor_timeout_s)
    finally:
        print(drops.summary(), flush=True)
        fs.close()
    return 0
