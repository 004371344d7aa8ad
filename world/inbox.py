"""What the world process waits for, filled from Zenoh's threads (docs/design.md sections 3-4).

The VL states and each agent's newest command (through the shell's freshness gate: plausible
ticks and sequence numbers only), the liveliness tokens seen and the presence changes to
announce, and the rule of presence: an agent is waited for only while its token is up *and* it
answers (a command within ``traffic_s``, or a token newer than that); a token alone, stale or
forged, is not an agent that answers.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

from dfcoa_net.net import keys

if TYPE_CHECKING:  # the shell hands itself in; the inbox only asks it to gate and count
    from dfcoa_net.net.scaffold import ProcessShell


class Inbox:
    """What the world is waiting for, filled from Zenoh's threads under ``cond``."""

    def __init__(self, sh: ProcessShell, lockstep: bool, traffic_s: float):
        self.sh, self.lockstep, self.traffic_s = sh, lockstep, traffic_s
        self.cond = threading.Condition()
        self.vl: dict[int, object] = {}
        self.vl_at = 0.0  # perf_counter of the newest VL state
        self.cmds: dict[int, object] = {}  # agent id -> newest Command
        self.cmd_arrival: dict[int, float] = {}  # agent id -> perf_counter at arrival
        self.alive: set[tuple[str, str]] = set()
        self.up_at: dict[tuple[str, str], float] = {}  # perf_counter the token came up
        self.tick = 0  # the tick being run: commands for later ticks cannot be genuine
        self.due_at: dict[int, float] = {}  # perf_counter each recent tick was due
        self.changes: list[tuple[str, str, bool, float]] = []  # presence changes to announce

    def on_vl(self, _key: str, vl) -> None:
        with self.cond:
            # the first VL(k) wins; lockstep takes none for a tick already run, and none from
            # further ahead than the leader can be (it runs one tick ahead of the clock)
            if (self.lockstep and vl.tick < self.tick) or not self.sh.fresh(
                    "vl_state", "vl", vl.tick, horizon=self.tick + self.sh.net.tick_horizon):
                return
            self.vl[vl.tick] = vl
            self.vl_at = time.perf_counter()
            for t in [t for t in self.vl if t < vl.tick - 64]:
                del self.vl[t]
            self.cond.notify_all()

    def on_cmd(self, key: str, cmd) -> None:
        if keys.parse_agent_id(key, self.sh.fleet) != cmd.agent_id:
            self.sh.drop("cmd", "agent", "id does not match the key")
            return
        with self.cond:
            # an agent's seq counts its commands: one a tick, and a stop command between
            if not self.sh.fresh("cmd", cmd.agent_id, cmd.tick, cmd.seq, horizon=self.tick,
                                 seq_slack=2):
                return
            now = time.perf_counter()
            self.cmds[cmd.agent_id] = cmd
            self.cmd_arrival[cmd.agent_id] = now
            due = self.due_at.get(cmd.tick)
            self.cond.notify_all()
        if due is not None:  # the control loop: from when tick k was due to cmd(k) here
            self.sh.record_ms("control_loop", (now - due) * 1e3)

    def on_alive(self, role: str, ident: str, up: bool) -> None:
        with self.cond:
            if role != "world" and up != ((role, ident) in self.alive):
                self.changes.append((role, ident, up, time.time()))
            (self.alive.add if up else self.alive.discard)((role, ident))
            if up:
                self.up_at[(role, ident)] = time.perf_counter()
            self.cond.notify_all()

    def start_clock(self) -> None:
        """Tick 0: every token's grace for its first traffic starts now."""
        with self.cond:
            now = time.perf_counter()
            self.up_at = {who: now for who in self.up_at}
            self.vl_at = now

    def present(self, agent_id: int, now: float) -> bool:
        """Token up and traffic (a command) within ``traffic_s``, or the token newer than
        that: a token alone (stale, or forged) is not an agent that answers (call locked)."""
        who = ("agent", str(agent_id))
        if who not in self.alive:
            return False
        last = max(self.cmd_arrival.get(agent_id, -1e18), self.up_at.get(who, -1e18))
        return now - last <= self.traffic_s

    def leader_present(self, now: float) -> bool:
        return ("leader", "primary") in self.alive and now - self.vl_at <= self.traffic_s

    def wait(self, pred, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        with self.cond:
            while not pred():
                left = end - time.monotonic()
                if left <= 0 or self.sh.stop.is_set():
                    return pred()
                self.cond.wait(min(left, 0.2))
            return True

    def agents_up(self) -> set[int]:
        """Agents whose token is up: they get sensors (a stalled one can come back)."""
        return {int(i) for r, i in self.alive if r == "agent" and i.isdigit()}
