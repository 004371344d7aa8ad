"""The per-fault figures of a recording (``fault_table``), on a synthetic run with known
answers: a VL driving straight at 0.3 m/s, two UGVs on their slots, one of them killed,
frozen, restarted or cut off."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.config import Scenario
from dfcoa_net.metrics.faults import fault_markdown, fault_table
from dfcoa_net.metrics.run import run_arrays
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.plots import fault_windows

DT = 0.1
T = 200
SLOTS = np.array([[0.0, 1.0], [0.0, -1.0]])


def _scenario() -> Scenario:
    return Scenario(name="synthetic", start=(1.0, 5.0), goal=(9.0, 5.0))


def _recording(alive2=None, offset2=None, modes=None, est_err2=None, events=()) -> Recording:
    t = np.arange(T) * DT
    vl = np.column_stack([1.0 + 0.03 * np.arange(T), np.full(T, 5.0), np.zeros(T)])
    poses = np.stack([vl + [0.0, 1.0, 0.0], vl + [0.0, -1.0, 0.0]], axis=1)
    if offset2 is not None:
        poses[:, 1, 0] -= offset2  # agent 2 this far behind its slot
    alive = np.ones((T, 2), dtype=bool)
    if alive2 is not None:
        alive[:, 1] = alive2
    est = poses.copy()
    if est_err2 is not None:
        est[:, 1, 0] += est_err2
    est[~alive] = np.nan
    rec = Recording("synthetic", 2, 1, "realtime", DT, np.array([9.0, 5.0]), SLOTS,
                    vl[:, :2], {}, t_s=t, poses=poses, twists=np.tile([0.3, 0.0], (T, 2, 1)),
                    alive=alive, vl_pose=vl, vl_twist=np.tile([0.3, 0.0], (T, 1)),
                    vl_goal=np.zeros(T, bool), est_pose=est, mode=np.zeros((T, 2), int)
                    if modes is None else modes, mode_names=("formation", "no_leader"))
    rec.events = list(events)
    return rec


def _ev(source, what, target, phase, t_s, wall_s):
    return {"source": source, "what": what, "target": target, "phase": phase,
            "tick": int(round(t_s / DT)), "t_s": t_s, "wall_s": wall_s,
            "text": f"{what}:{target}@{t_s:g}s: test"}


def test_a_kill_is_detected_and_the_survivor_alone_is_measured():
    alive2 = np.arange(T) < 50
    rec = _recording(alive2=alive2, events=[
        _ev("supervisor", "kill", "agent2", "start", 5.0, 1000.0),
        _ev("world", "presence", "agent2", "down", 5.0, 1000.03)])
    (row,) = fault_table(rec, run_arrays(rec), _scenario(), None, _series(rec), 0)
    assert row["fault"] == "kill:agent2@5s" and row["end_s"] is None
    assert row["detected_s"] == pytest.approx(0.03)
    assert row["after"] is None  # a kill lasts to the end
    assert row["before"]["stability_pct"] == 100.0
    # the survivor is on its slot
    assert row["during"]["fce_rms_m"] == pytest.approx(0.0, abs=1e-12)
    assert "kill:agent2@5s" in fault_markdown([row])


def test_rejoin_is_the_first_lasting_return_to_the_slot():
    # agent 2 lags 1 m until 8 s, then sits on its slot: rejoined 3 s after the freeze ended
    offset = np.where(np.arange(T) * DT < 8.0 - 1e-9, 1.0, 0.0)
    rec = _recording(offset2=offset, events=[
        _ev("supervisor", "freeze", "agent2", "start", 2.0, 1000.0),
        _ev("world", "presence", "agent2", "down", 3.0, 1001.0),
        _ev("supervisor", "freeze", "agent2", "end", 5.0, 1003.0)])
    (row,) = fault_table(rec, run_arrays(rec), _scenario(), None, _series(rec), 0)
    assert row["end_s"] == 5.0 and row["detected_s"] == pytest.approx(1.0)
    assert row["rejoin_s"] == pytest.approx(3.0)


def test_restart_error_is_the_first_estimate_after_the_restart():
    alive2 = ~((np.arange(T) >= 40) & (np.arange(T) < 70))
    err = np.where(np.arange(T) >= 70, 0.12, 0.0)
    rec = _recording(alive2=alive2, est_err2=err, events=[
        _ev("supervisor", "restart", "agent2", "start", 4.0, 1000.0),
        _ev("supervisor", "restart", "agent2", "end", 7.0, 1003.0)])
    (row,) = fault_table(rec, run_arrays(rec), _scenario(), None, _series(rec), 0)
    assert row["restart_error_m"] == pytest.approx(0.12)
    assert row["rejoin_s"] == pytest.approx(0.0)


def test_no_leader_entry_per_agent():
    modes = np.zeros((T, 2), int)
    modes[56:90, 0] = 1  # agent 1: no_leader 0.6 s after the cut
    modes[55:90, 1] = 1
    rec = _recording(modes=modes, events=[
        _ev("supervisor", "partition", "leader", "start", 5.0, 1000.0),
        _ev("supervisor", "partition", "leader", "end", 8.0, 1003.0)])
    (row,) = fault_table(rec, run_arrays(rec), _scenario(), None, _series(rec), 0)
    assert row["no_leader_s"] == pytest.approx([0.6, 0.5])
    assert fault_windows(rec.events, 19.9) == [("partition leader", 5.0, 8.0)]


def _series(rec):
    from dfcoa_net.metrics.core import metric_series
    from dfcoa_net.metrics.run import run_arrays

    return metric_series(run_arrays(rec), _scenario().metrics, None)
