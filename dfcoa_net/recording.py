"""A run's recorded arrays: what metrics, reports and plots are computed from.

One sample per tick k: the true poses at the start of tick k, the twists applied during it, the
alive flags, VL(k), and each agent's status and command for tick k. The engine appends as it
steps; ``finish`` freezes the lists into arrays. Pure data: ``dfcoa_net.rundir.files`` keeps it
as ``arrays.npz`` in the run directory (the networked run rebuilds the same arrays from its MCAP).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dfcoa_net.control.formation import adapted_offsets, column_offsets
from dfcoa_net.planning import WorldPlan
from dfcoa_net.state import AgentStatus, VLState


@dataclass
class Recording:
    scenario_name: str
    n_agents: int
    seed: int
    run_mode: str  # simulate | lockstep | realtime
    dt_s: float
    goal: np.ndarray
    offsets: np.ndarray
    plan_waypoints: np.ndarray
    plan_stats: dict
    t_s: list | np.ndarray = field(default_factory=list)
    poses: list | np.ndarray = field(default_factory=list)  # (T, N, 3)
    twists: list | np.ndarray = field(default_factory=list)  # (T, N, 2)
    alive: list | np.ndarray = field(default_factory=list)  # (T, N)
    vl_pose: list | np.ndarray = field(default_factory=list)  # (T, 3)
    vl_twist: list | np.ndarray = field(default_factory=list)  # (T, 2)
    vl_goal: list | np.ndarray = field(default_factory=list)  # (T,)
    # the formation's shape the VL announced: (T, 2) lateral scale, column share
    vl_shape: list | np.ndarray = field(default_factory=list)
    est_pose: list | np.ndarray = field(default_factory=list)  # (T, N, 3), nan = no status
    est_cov_diag: list | np.ndarray = field(default_factory=list)  # (T, N, 3)
    err: list | np.ndarray = field(default_factory=list)  # (T, N, 2) e_x, e_y
    mode: list | np.ndarray = field(default_factory=list)  # (T, N) index into mode_names
    steer: list | np.ndarray = field(default_factory=list)  # (T, N)
    n_particles: list | np.ndarray = field(default_factory=list)  # (T, N)
    cmd: list | np.ndarray = field(default_factory=list)  # (T, N, 2)
    latency_ms: list | np.ndarray = field(default_factory=list)  # (T, N) sensors->cmd, nan: none
    deadline_misses: list | np.ndarray = field(default_factory=list)  # (T,)
    compute_ms: list | np.ndarray = field(default_factory=list)  # (T, N) each agent's own step
    collisions: list = field(default_factory=list)  # (tick, agent index, kind)
    mode_names: tuple[str, ...] = ()
    interrupted: bool = False  # the run was stopped (Ctrl-C) before its end
    # faults started and ended, processes seen going down and up: ``state.Event`` fields
    events: list = field(default_factory=list)
    ticks_held: list = field(default_factory=list)  # the world tick of every row
    missing_ticks: list = field(default_factory=list)  # ticks the recorder does not hold
    end: dict | None = None  # the world's ``MissionEnd`` (fields), None: never received
    truth_digest: str = ""  # BLAKE2b-128 of the truth frames held, as ``MissionEnd`` has it
    # networked runs: every control-loop histogram the world sent (``hdr`` messages), added
    # up, as HdrHistogram's encoding; metrics.json's latency comes from it (design 12)
    latency_hdr: str | None = None
    column_spacing_m: float = 1.5  # formation.spacing_m: a column's slots, when it adapts

    @classmethod
    def empty(cls, scenario, offsets, plan: WorldPlan, run_mode: str):
        """An empty recording of ``scenario``'s fleet (its ``n_agents`` and ``seed``)."""
        st = plan.stats
        stats = {"expanded": int(st.expanded), "seconds": float(st.seconds),
                 "length_cells": float(st.length), "found": bool(st.found)}
        return cls(scenario.name, scenario.formation.n_agents, scenario.seed, run_mode,
                   scenario.dt_s,
                   np.asarray(scenario.goal, dtype=float), np.asarray(offsets, dtype=float),
                   np.asarray(plan.waypoints, dtype=float), stats,
                   column_spacing_m=scenario.formation.spacing_m)

    def append(self, t_s: float, poses, twists, alive, vl: VLState,
               statuses: dict[int, AgentStatus], cmds, collisions, latency_ms=None,
               deadline_misses: int = 0, tick: int | None = None) -> None:
        """One row; ``tick``: the world's tick (default: the row's index)."""
        n = self.n_agents
        nan3 = np.full(3, np.nan)
        self.t_s.append(t_s)
        self.poses.append(np.array(poses, dtype=float))
        self.twists.append(np.array(twists, dtype=float))
        self.alive.append(np.array(alive, dtype=bool))
        self.vl_pose.append(np.array(vl.pose, dtype=float))
        self.vl_twist.append(np.array(vl.twist, dtype=float))
        self.vl_goal.append(bool(vl.goal_reached))
        self.vl_shape.append((float(vl.lateral_scale), float(vl.column)))
        sts = [statuses.get(i + 1) for i in range(n)]
        self.est_pose.append(np.array([s.pose_est if s else nan3 for s in sts]))
        self.est_cov_diag.append(np.array([np.diag(s.cov) if s else nan3 for s in sts]))
        self.err.append(np.array([(s.e_x, s.e_y) if s else (np.nan, np.nan) for s in sts]))
        self.mode.append([s.mode if s else "" for s in sts])
        self.steer.append(np.array([s.steer_rad if s else np.nan for s in sts]))
        self.n_particles.append(np.array([s.n_particles if s else 0 for s in sts]))
        self.cmd.append(np.array(cmds, dtype=float))
        self.latency_ms.append(np.full(n, np.nan) if latency_ms is None
                               else np.array(latency_ms, dtype=float))
        self.deadline_misses.append(int(deadline_misses))
        self.compute_ms.append(np.array([s.compute_s * 1e3 if s else np.nan for s in sts]))
        row = len(self.t_s) - 1
        self.ticks_held.append(row if tick is None else int(tick))
        self.collisions.extend((row, int(i), str(kind)) for i, kind in collisions)

    def finish(self, mode_names: tuple[str, ...]) -> Recording:
        self.mode_names = tuple(mode_names)
        index = {m: i for i, m in enumerate(mode_names)}
        self.mode = np.array([[index.get(m, -1) for m in row] for row in self.mode], dtype=int)
        for name in ("t_s", "poses", "twists", "alive", "vl_pose", "vl_twist", "vl_goal",
                     "vl_shape", "est_pose", "est_cov_diag", "err", "steer", "n_particles", "cmd",
                     "latency_ms", "deadline_misses", "compute_ms"):
            setattr(self, name, np.asarray(getattr(self, name)))
        return self

    @property
    def ticks(self) -> int:
        return len(self.t_s)

    def slots(self) -> np.ndarray:
        """The slots the fleet was asked to hold: ``offsets`` (N, 2) while the shape stayed
        nominal, else (T, N, 2) in the shape of every tick (``formation.adapt``)."""
        shape = np.asarray(self.vl_shape, dtype=float).reshape(-1, 2)
        if len(shape) == 0 or (np.all(shape[:, 0] == 1.0) and np.all(shape[:, 1] == 0.0)):
            return self.offsets
        return adapted_offsets(self.offsets, column_offsets(self.offsets, self.column_spacing_m),
                               shape[:, 0], shape[:, 1])

    # the array fields, in the order ``arrays.npz`` keeps them
    ARRAYS = ("goal", "offsets", "plan_waypoints", "t_s", "poses", "twists", "alive", "vl_pose",
              "vl_twist", "vl_goal", "vl_shape", "est_pose", "est_cov_diag", "err", "mode", "steer",
              "n_particles", "cmd", "latency_ms", "deadline_misses", "compute_ms")
