"""``--chaos``: a seeded random schedule of the existing faults (docs/design.md section 12).

Faults arrive as a Poisson process of ``rate_per_h`` (exponential gaps, but never closer than
``min_gap_s`` and none before ``first_at_s``), each of a kind drawn from ``kinds`` and aimed at
a random agent (``leader-kill``: the primary leader, with a standby to take over). Windows and
magnitudes are drawn from the configured ranges. The result is an ordinary fault schedule
(``FaultConfig``s, times in simulated seconds), run by the same ``FaultRunner`` as ``--fault``;
the same seed gives the same schedule. Pure.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import ChaosConfig, FaultConfig


def chaos_schedule(cfg: ChaosConfig, duration_s: float, n_agents: int) -> list[FaultConfig]:
    rng = np.random.default_rng(cfg.seed)
    faults: list[FaultConfig] = []
    t = cfg.first_at_s
    mean_gap_s = 3600.0 / cfg.rate_per_h
    while True:
        t += max(cfg.min_gap_s, float(rng.exponential(mean_gap_s))) if faults else 0.0
        kind = str(cfg.kinds[int(rng.integers(len(cfg.kinds)))])
        agent = f"agent{int(rng.integers(1, n_agents + 1))}"

        def span(lo_hi: tuple[float, float]) -> float:
            return round(float(rng.uniform(*lo_hi)), 1)

        if kind == "leader-kill":
            f = dict(kind="kill", target="leader", at_s=t)
        elif kind == "kill":
            f = dict(kind="kill", target=agent, at_s=t)
        elif kind == "restart":
            f = dict(kind="restart", target=agent, at_s=t, duration_s=cfg.restart_gap_s)
        elif kind == "freeze":
            f = dict(kind="freeze", target=agent, at_s=t, duration_s=span(cfg.freeze_s))
        elif kind == "partition":
            f = dict(kind="partition", target=agent, at_s=t, duration_s=span(cfg.partition_s))
        else:
            f = dict(kind="delay", target=agent, at_s=t, duration_s=span(cfg.delay_s),
                     delay_ms=round(float(rng.uniform(*cfg.delay_ms))), jitter_ms=10.0)
        fault = FaultConfig.model_validate({**f, "at_s": round(t, 1)})
        if (fault.end_s or fault.at_s) >= duration_s:
            return faults
        faults.append(fault)
        t = fault.end_s or fault.at_s
