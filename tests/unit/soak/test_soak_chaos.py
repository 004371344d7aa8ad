"""The chaos schedule: seeded, spaced, made of faults the supervisor already runs."""

from __future__ import annotations

from dfcoa_net.config import ChaosConfig
from dfcoa_net.soak.chaos import chaos_schedule


def test_the_same_seed_gives_the_same_schedule_and_another_seed_another():
    cfg = ChaosConfig(enabled=True, rate_per_h=12, seed=7)
    a = chaos_schedule(cfg, 3600.0, 4)
    assert a == chaos_schedule(cfg, 3600.0, 4)
    assert a != chaos_schedule(cfg.model_copy(update={"seed": 8}), 3600.0, 4)


def test_faults_are_spaced_start_late_enough_and_end_inside_the_soak():
    cfg = ChaosConfig(enabled=True, rate_per_h=30, seed=3, first_at_s=200, min_gap_s=60)
    faults = chaos_schedule(cfg, 7200.0, 4)
    assert faults[0].at_s == 200.0
    ends = [f.end_s or f.at_s for f in faults]
    assert all(b.at_s - a_end >= 60.0 - 1e-9 for a_end, b in zip(ends, faults[1:], strict=False))
    assert max(ends) < 7200.0
    # about rate x duration of them, fewer as the minimum gap and the windows take their share
    assert 25 <= len(faults) <= 60


def test_every_kind_asked_for_appears_and_only_those():
    cfg = ChaosConfig(enabled=True, rate_per_h=60, seed=1, min_gap_s=30)
    faults = chaos_schedule(cfg, 4 * 3600.0, 3)
    kinds = {("leader-kill" if f.target == "leader" else f.kind) for f in faults}
    assert kinds == {"kill", "freeze", "restart", "delay", "partition", "leader-kill"}
    assert all(f.target == "leader" or 1 <= int(f.target[5:]) <= 3 for f in faults)
    only = chaos_schedule(cfg.model_copy(update={"kinds": ["freeze"]}), 3600.0, 3)
    assert {f.kind for f in only} == {"freeze"}
    assert all(cfg.freeze_s[0] <= f.duration_s <= cfg.freeze_s[1] for f in only)


def test_a_soak_shorter_than_the_first_fault_gets_none():
    assert chaos_schedule(ChaosConfig(first_at_s=120), 100.0, 4) == []
