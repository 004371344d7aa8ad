"""The fault spelling (``--fault``), the timeline the supervisor executes, and checkpoints."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.agents import checkpoint as ckpt
from dfcoa_net.config import ExperimentConfig
from dfcoa_net.ops.experiment import summarise
from dfcoa_net.ops.faults import (
    FaultSpecError,
    FaultTimeline,
    disturbances,
    format_fault,
    parse_fault,
)

SPECS = ["kill:agent2@30s", "kill:leader@30s", "freeze:agent1@20s+5s", "restart:agent3@40s+3s",
         "delay:agent1=200ms~50ms@10s-60s", "partition:leader@25s+3s", "reset:agent2@30s",
         "disturb:agent1=0.2,0.5@0s-18s"]


@pytest.mark.parametrize("spec", SPECS)
def test_every_documented_spelling_parses_and_round_trips(spec):
    f = parse_fault(spec)
    assert parse_fault(format_fault(f)) == f
    assert format_fault(f) == spec


def test_fields_of_a_delay_and_a_freeze():
    d = parse_fault("delay:agent1=200ms~50ms@10s-60s")
    assert (d.kind, d.target, d.at_s, d.end_s, d.delay_ms, d.jitter_ms) == (
        "delay", "agent1", 10.0, 60.0, 200.0, 50.0)
    f = parse_fault("freeze:agent1@20+5")
    assert (f.at_s, f.end_s) == (20.0, 25.0)


@pytest.mark.parametrize("bad, says", [
    ("kill:agent2", "expected KIND:TARGET"), ("explode:agent1@3s", "kind"),
    ("kill:world@3s", "target"), ("freeze:agent1@3s", "needs duration_s"),
    ("delay:agent1@3s+2s", "needs '=MEANms"), ("delay:agent1=fast@3s+2s", "MEANms"),
    ("kill:agent1=3@3s", "takes no '=' value"), ("restart:agent1@5s-3s", "after at_s"),
    ("disturb:leader@0s-3s", "only an agent"), ("restart:leader@5s+3s", "--standby"),
])
def test_bad_spellings_say_what_is_wrong(bad, says):
    with pytest.raises(FaultSpecError, match=says):
        parse_fault(bad)


def test_timeline_orders_actions_and_hands_each_out_once():
    faults = [parse_fault(s) for s in ("freeze:agent1@20s+5s", "kill:agent2@10s",
                                       "delay:agent1=100ms@5s-25s", "disturb:agent1@0s-18s")]
    tl = FaultTimeline(faults)
    assert [(a.t_s, a.phase, a.fault.kind) for a in tl.due(9.99)] == [
        (0.0, "start", "disturb"), (5.0, "start", "delay")]
    assert tl.due(9.99) == []
    assert [(a.t_s, a.fault.kind) for a in tl.due(20.0)] == [
        (10.0, "kill"), (18.0, "disturb"), (20.0, "freeze")]
    # at 25 s the delay ends before the freeze's end: ends first, then by schedule order
    assert [(a.phase, a.fault.kind) for a in tl.due(100.0)] == [("end", "freeze"),
                                                                ("end", "delay")]
    assert tl.due(1e9) == []  # a kill has no end
    assert FaultTimeline.link_targets(faults) == ["agent1"]


def test_disturb_faults_become_world_disturbances():
    (d,) = disturbances([parse_fault("disturb:agent1=0.2,0.5@0s-18s"),
                         parse_fault("kill:agent2@3s")])
    assert (d.agent, d.t_start_s, d.t_end_s, d.v_mps, d.w_radps) == (1, 0.0, 18.0, 0.2, 0.5)


def test_checkpoint_round_trip_and_refusals(tmp_path):
    path = tmp_path / "agent3.json"
    c = ckpt.Checkpoint(3, 120, np.array([1.0, 2.0, 0.5]), np.diag([0.01, 0.02, 0.03]),
                        np.array([1.1, 2.1, 0.4]))
    c.save(path)
    back = ckpt.load(path, 3)
    assert back.tick == 120 and np.array_equal(back.pose, c.pose)
    assert np.array_equal(back.cov, c.cov) and np.array_equal(back.odom_pose, c.odom_pose)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    with pytest.raises(ckpt.CheckpointError, match="not 4"):
        ckpt.load(path, 4)
    with pytest.raises(ckpt.CheckpointError, match="no checkpoint"):
        ckpt.load(tmp_path / "none.json", 3)
    path.write_text('{"agent_id": 3, "tick": 1, "pose": [1, 2')  # a torn write
    with pytest.raises(ckpt.CheckpointError, match="unreadable"):
        ckpt.load(path, 3)
    path.write_text('{"agent_id": 3, "tick": 1, "pose": [1, 2, NaN], "cov": '
                    '[[1,0,0],[0,1,0],[0,0,1]], "odom_pose": [0, 0, 0]}')
    with pytest.raises(ckpt.CheckpointError, match="non-finite"):
        ckpt.load(path, 3)


def test_experiment_summary_takes_the_worst_seed():
    rows = [{"condition": "a", "seed": s, "rc": 0, "goal_reached": True, "collisions": c,
             "stability_pct": st, "detected_s": d, "fce_rms_m": 0.1}
            for s, c, st, d in ((1, 0, 99.0, 0.02), (2, 1, 96.0, 0.04))]
    for r in rows:
        for k in ("fse_rms_m", "min_inter_vehicle_m", "latency_p99_ms", "deadline_misses",
                  "rejoin_s", "restart_error_m", "no_leader_s", "takeover_s"):
            r[k] = None
    (s,) = summarise(rows)
    assert (s["runs"], s["collisions"], s["stability_pct"], s["detected_s"]) == (2, 1, 96.0,
                                                                                 0.04)
    with pytest.raises(ValueError):
        ExperimentConfig(name="x", conditions=[])
