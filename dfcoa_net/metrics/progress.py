"""Robots that stop making progress (docs/design.md section 7): the ``stuck`` figures and the
verdict's ``stuck`` failure.

An agent is stuck over a window of ``MetricsConfig.stuck_window_s`` when, all through it, it
was alive, at least ``tau_c_m`` from its slot, and it drove less than ``stuck_move_m`` in
total: neither holding its place in the formation nor getting anywhere. A run in which a robot
is stuck is not a success, even where the others reach the goal (a deadlock, an avoidance that
never lets go, a robot pinned by a forged command).
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import MetricsConfig
from dfcoa_net.metrics.core import desired_slots


def stuck_spells(t_s: np.ndarray, poses: np.ndarray, alive: np.ndarray, vl_pose: np.ndarray,
                 offsets: np.ndarray, cfg: MetricsConfig) -> list[dict]:
    """Every spell (agent, start, length, distance from its slot at the start) in which an
    agent was stuck; spells of one agent that overlap are merged."""
    n_ticks, n = alive.shape
    if n_ticks < 2:
        return []
    dt = float(t_s[1] - t_s[0])
    w = max(int(round(cfg.stuck_window_s / dt)), 1)
    if n_ticks <= w:
        return []
    slots = desired_slots(vl_pose, offsets)  # offsets (N, 2), or (T, N, 2) when adapting
    off = np.hypot(*(poses[..., :2] - slots).transpose(2, 0, 1))
    step = np.zeros((n_ticks, n))
    step[1:] = np.hypot(*(np.diff(poses[..., :2], axis=0)).transpose(2, 0, 1))
    step[~np.isfinite(step)] = 0.0
    moved = np.concatenate([np.zeros((1, n)), np.cumsum(step, axis=0)])  # (T + 1, N)
    bad = alive & np.isfinite(off) & (off >= cfg.tau_c_m)
    spells: list[dict] = []
    for i in range(n):
        # windows [k, k + w) entirely bad, with little motion inside
        run = np.convolve(bad[:, i].astype(int), np.ones(w, dtype=int), "valid") == w
        little = (moved[w:n_ticks + 1, i] - moved[1:n_ticks - w + 2, i]) < cfg.stuck_move_m
        hit = np.flatnonzero(run & little[:len(run)])
        if len(hit) == 0:
            continue
        start = prev = hit[0]
        for k in [*hit[1:], None]:
            if k is not None and k <= prev + w:
                prev = k
                continue
            spells.append({"agent": i + 1, "start_s": float(t_s[start]),
                           "length_s": float((prev - start + w) * dt),
                           "slot_error_m": float(off[start, i])})
            if k is not None:
                start = prev = k
    return spells
