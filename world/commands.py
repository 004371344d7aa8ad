"""Which twist the world applies to each UGV in a tick: the cmd_timeout defence
(docs/design.md section 4).

Owns ``CommandHold``: per UGV the last command received and how many ticks ago a fresh one
came. A UGV keeps its last command (a late or missing answer holds it, docs/design.md section 3)
until its agent has sent nothing for ``cmd_timeout_s``; then it brakes to rest at ``max_decel_mps2``
(no turning) and stays there, an obstacle for the others, until commands come again. Pure: the
shell reports arrivals and asks for the tick's twists.
"""

from __future__ import annotations

import numpy as np


class CommandHold:
    def __init__(self, n_agents: int, dt_s: float, cmd_timeout_s: float, max_decel_mps2: float):
        self._cmd = np.zeros((n_agents, 2))
        self._since = np.zeros(n_agents, dtype=np.int64)  # ticks since the last fresh command
        self._timeout_ticks = max(1, int(round(cmd_timeout_s / dt_s)))
        self._dv = max_decel_mps2 * dt_s

    def received(self, agent_index: int, v_mps: float, w_radps: float) -> None:
        """A fresh command of this tick for UGV ``agent_index`` (0-based)."""
        self._cmd[agent_index] = (v_mps, w_radps)
        self._since[agent_index] = -1  # becomes 0 when this tick's twists are taken

    def braking(self) -> np.ndarray:
        """(N,) bool: UGVs that are braking (or at rest) for lack of commands."""
        return self._since >= self._timeout_ticks

    def twists(self) -> np.ndarray:
        """(N, 2) the twists to apply this tick; then one more tick has passed."""
        self._since += 1
        brake = self.braking()
        if brake.any():
            v = self._cmd[brake, 0]
            self._cmd[brake, 0] = np.sign(v) * np.maximum(np.abs(v) - self._dv, 0.0)
            self._cmd[brake, 1] = 0.0
        return self._cmd.copy()
