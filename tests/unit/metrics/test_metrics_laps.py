"""Per-lap figures online: laps close on the VL's counter, memory is one lap."""

from __future__ import annotations

import numpy as np
from smallworld import small_grid, small_scenario

from dfcoa_net.fleet import fleet_setup
from dfcoa_net.metrics.laps import LAP_FIELDS, LapMeter
from dfcoa_net.state import AgentStatus, Event, TruthFrame, VLState


def _feed(meter: LapMeter, setup, ticks, lap_of, skip=(), off=lambda k: 0.0):
    sc = setup.scenario
    n = setup.n_agents
    for k in ticks:
        t = k * sc.dt_s
        vl_pose = np.array([1.0 + 0.3 * t, 5.0, 0.0])
        vl = VLState(k, t, vl_pose, np.array([0.3, 0.0]), False, 0.5, lap_of(k), 0.0)
        # every UGV exactly in its slot behind the VL: a perfect formation
        slots = vl_pose[:2] + setup.offsets
        poses = np.column_stack([slots, np.zeros(n)])
        poses[0, 1] += off(k)  # agent 1 pushed out of its slot
        if k not in skip:
            meter.add("truth", TruthFrame(k, t, poses, np.tile([0.3, 0.0], (n, 1)),
                                          np.ones(n, bool), []))
        meter.add("vl_state", vl)
        for i in range(n):
            meter.add("status", AgentStatus(i + 1, k, poses[i], np.eye(3) * 0.01, 0.0, 0.0,
                                            "formation", 100, np.zeros((0, 2)), 0.0))


def test_laps_close_when_the_vl_counts_one_and_hold_only_the_current_lap():
    sc = small_scenario()
    setup = fleet_setup(sc, small_grid(sc))
    meter = LapMeter(sc, small_grid(sc), setup.offsets, setup.plan, lag_ticks=5)
    lap_of = lambda k: k // 100  # noqa: E731 - a lap every 100 ticks
    _feed(meter, setup, range(0, 250), lap_of, skip={120, 121})
    rows = meter.take()
    assert [r["lap"] for r in rows] == [0, 1]
    assert all(set(r) == set(LAP_FIELDS) for r in rows)
    assert rows[0]["ticks"] == 100 and rows[1]["ticks"] == 98 and rows[1]["missing_ticks"] == 2
    assert rows[0]["finished"] and rows[0]["lap_time_s"] == sc.dt_s * 100
    assert rows[0]["collisions"] == 0 and rows[0]["fce_rms_m"] < 1e-6
    assert len(meter._pending) <= 6  # settled ticks are let go: memory is the lag and a lap
    assert meter._rec.ticks == 250 - 200 - 5
    (last,) = meter.finish()
    assert last["lap"] == 2 and not last["finished"] and last["ticks"] == 50


def test_stability_outside_faults_leaves_the_fault_window_out():
    sc = small_scenario().with_overrides(**{"soak.recovery_s": 1.0})
    setup = fleet_setup(sc, small_grid(sc))
    meter = LapMeter(sc, small_grid(sc), setup.offsets, setup.plan, lag_ticks=5)
    meter.add("event", Event("supervisor", "freeze", "agent1", "start", 20, 2.0, 1.0))
    meter.add("event", Event("supervisor", "freeze", "agent1", "end", 40, 4.0, 3.0))
    # agent 1 is 2 m out of its slot while frozen (ticks 20-40): the formation breaks
    _feed(meter, setup, range(0, 160), lambda k: k // 150, off=lambda k: 2.0 * (20 <= k <= 40))
    (row,) = meter.take()
    # ticks from 2.0 s to 5.0 s (the end plus the recovery) are left out: 31 of 150
    assert row["clean_ticks"] == 119 and row["faults"] == 1
    assert row["stability_pct"] < 90.0 and row["stability_clean_pct"] == 100.0
