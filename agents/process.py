"""``dfcoa-net agent --id N``: one UGV as its own OS process (docs/design.md sections 1-3, 6).

Open, subscribe, step, publish: exactly two subscriptions, the VL state and its own sensors (the
decentralisation invariant); each sensor frame paired with its VL state (``Pairing``) is
answered at once, in the Zenoh thread that completed the pair (a hand-over to another thread
costs a wake-up on every tick's critical path), by ``AgentCore.step``; the command and the
status go out. It watches only the world's liveliness tokens (to leave with the mission).

Faults (docs/design.md section 6): every ``timeouts.checkpoint_every_ticks`` it writes its
checkpoint. Started with ``--resume`` it waits for its first sensor frame and starts its filter
at the checkpoint moved by the odometry since. In realtime, when its sensors stop for
``timeouts.sensor_timeout_s`` (``fleet.wall_timeout_s``: longer in a run slower than real time)
it sends one stop command (lockstep has no wall-clock timeouts: a slow world is not a dead one).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from dfcoa_net.agents import checkpoint as ckpt
from dfcoa_net.agents.pairing import Pairing
from dfcoa_net.config import Mode, NetworkConfig, Scenario
from dfcoa_net.fleet import Setup, fleet_setup, make_agent, wall_timeout_s
from dfcoa_net.localization import LikelihoodField
from dfcoa_net.localization.motion import apply_odometry_increment
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages, mission_check
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.state import Command


class _Answerer:
    """The agent between ticks: its core, its publishers, its checkpoint, the stop it sends
    when starved. ``lock`` serialises steps (the two subscriptions' threads meet here)."""

    def __init__(self, sh: ProcessShell, agent_id: int, setup: Setup, field,
                 saved: ckpt.Checkpoint | None, checkpoint: Path | None, lockstep: bool):
        self.lock = threading.Lock()
        self.sh, self.agent_id, self.setup, self.field = sh, agent_id, setup, field
        self.core = make_agent(setup, agent_id, field)
        self.saved, self.checkpoint = saved, checkpoint
        self.every = setup.scenario.timeouts.checkpoint_every_ticks
        self.pairing = Pairing(lockstep, sh.net.tick_horizon, setup.scenario.n_ticks)
        self.cmd_pub = sh.publisher(keys.cmd(sh.fleet, agent_id))
        self.status_pub = sh.publisher(keys.status(sh.fleet, agent_id), reliable_block=lockstep)
        # stop commands reuse the last tick with a newer seq (so the world takes them); every
        # later command's seq is shifted past them
        self.steps, self.extra_seq, self.stopped = 0, 0, False
        self.last_frame_at: float | None = None
        self.last_tick = -1

    def offer(self, add, msg, topic: str) -> None:
        """Pair ``msg`` (``add``: the pairing's method for it) and answer what is ready."""
        with self.lock:
            ready = add(msg)
            for frame, vl in ready or ():
                self._answer(frame, vl)
        if ready is None:
            self.sh.drop(topic, "stale", "old or repeated tick")

    def _answer(self, frame, vl) -> None:
        if self.saved is not None:  # the first frame after a restart: resume from the file
            s = self.saved
            pose = apply_odometry_increment(s.pose, s.odom_pose, frame.odom_pose)
            # the covariance grows by the MCL's initial one to cover the odometry since
            cov = s.cov + np.diag(self.setup.scenario.mcl.initial_cov_diag)
            self.core = make_agent(self.setup, self.agent_id, self.field, pose=pose, cov=cov)
            self.saved = None
        cmd, status = self.core.step(frame, vl)
        self.sh.record_ms("compute", cmd.compute_s * 1e3)
        if self.extra_seq:
            cmd = Command(cmd.agent_id, cmd.tick, cmd.seq + self.extra_seq, cmd.v_mps,
                          cmd.w_radps, cmd.compute_s)
        self.cmd_pub.put(messages.encode(cmd))
        self.status_pub.put(messages.encode(status))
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
            self.cmd_pub.put(messages.encode(Command(
                self.agent_id, self.last_tick, self.steps + self.extra_seq, 0.0, 0.0, 0.0)))
            self.extra_seq, self.stopped = self.extra_seq + 1, True
        self.sh.log.warning("no sensors for %s s after tick %d: stop sent", timeout_s,
                            self.last_tick)


def run_agent(agent_id: int, scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig,
              mode: Mode = Mode.lockstep, checkpoint: Path | None = None,
              resume: bool = False, speed: float = 1.0) -> int:
    lockstep = mode == Mode.lockstep
    starved_s = wall_timeout_s(scenario.timeouts.sensor_timeout_s, speed)
    setup = fleet_setup(scenario, grid)
    field = LikelihoodField(grid, scenario.mcl)
    with ProcessShell("agent", agent_id, net, messages.Limits.of(scenario)) as sh:
        saved = None
        if resume:
            try:
                saved = ckpt.load(checkpoint, agent_id)
                sh.log.info("resume: checkpoint of tick %d at (%.2f, %.2f)", saved.tick,
                            saved.pose[0], saved.pose[1])
            except ckpt.CheckpointError as exc:
                sh.log.warning("%s; starting from the initial pose", exc)
        ans = _Answerer(sh, agent_id, setup, field, saved, checkpoint, lockstep)

        def on_vl(_key: str, vl) -> None:
            if vl.due_s > 0:  # VL(k) here, from when tick k was due (one host's Unix clock)
                sh.record_ms("vl_receipt", (time.time() - vl.due_s) * 1e3)
            ans.offer(ans.pairing.add_vl, vl, "vl_state")

        sh.subscribe("vl_state", keys.vl_state(sh.fleet), on_vl)
        sh.subscribe("sensors", keys.sensors(sh.fleet, agent_id),
                     lambda _k, f: ans.offer(ans.pairing.add_sensors, f, "sensors"),
                     agent_id=agent_id)
        sh.leave_with_world()
        refused = mission_check.watch(sh, setup.digest, scenario.name)
        sh.ready()  # after the subscriptions: ready means ready
        while sh.running(0.05):
            if not lockstep:  # lockstep has no wall-clock timeouts: slow is not dead
                ans.stop_if_starved(starved_s)
    return mission_check.EXIT_MISMATCH if refused.is_set() else 0
