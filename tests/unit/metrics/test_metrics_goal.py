"""The formation's time to goal (dfcoa_net.metrics.run.formation_time_to_goal): when the live
UGVs' centroid came within the radius for good."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.metrics.run import formation_time_to_goal
from dfcoa_net.recording import Recording

DT, T = 0.1, 100


def _recording(x_of_t: np.ndarray, alive: np.ndarray | None = None) -> Recording:
    """Two UGVs 1 m either side of a centroid at (x(t), 5), goal at (9, 5)."""
    t = np.arange(T) * DT
    c = np.column_stack([x_of_t, np.full(T, 5.0), np.zeros(T)])
    poses = np.stack([c + [0.0, 1.0, 0.0], c + [0.0, -1.0, 0.0]], axis=1)
    alive = np.ones((T, 2), bool) if alive is None else alive
    return Recording("g", 2, 1, "simulate", DT, np.array([9.0, 5.0]),
                     np.array([[0.0, 1.0], [0.0, -1.0]]), c[:, :2], {}, t_s=t, poses=poses,
                     twists=np.zeros((T, 2, 2)), alive=alive, vl_pose=c,
                     vl_twist=np.zeros((T, 2)), vl_goal=np.zeros(T, bool), est_pose=poses,
                     mode=np.zeros((T, 2), int), mode_names=("formation",))


def test_the_centroid_arrives_and_stays():
    rec = _recording(np.linspace(0.0, 10.0, T))  # passes x = 8 at t = 7.92 s, ends at 10
    assert formation_time_to_goal(rec, 1.0 + 1e-9) == pytest.approx(rec.t_s[
        np.argmax(np.linspace(0.0, 10.0, T) >= 8.0)])


def test_a_centroid_that_passes_through_and_leaves_never_arrived():
    x = np.concatenate([np.linspace(0.0, 9.0, T // 2), np.linspace(9.0, 0.0, T // 2)])
    assert formation_time_to_goal(_recording(x), 1.0) is None


def test_only_the_live_ugvs_count():
    # UGV 2 dies at t = 5 s; UGV 1 alone sits 1 m off the axis: its own position is the centroid
    alive = np.ones((T, 2), bool)
    alive[50:, 1] = False
    rec = _recording(np.full(T, 9.0), alive)
    assert formation_time_to_goal(rec, 0.5) is None  # alone, 1 m from the goal
    assert formation_time_to_goal(rec, 1.01) == 0.0  # the pair's centroid, then UGV 1's


def test_a_run_with_collisions_fails_its_verdict():
    from dfcoa_net.metrics.verdict import verdict

    rec = _recording(np.linspace(0.0, 10.0, T))
    clean = verdict(rec, {"goal_reached": True})
    rec.collisions = [(5, 0, "obstacle"), (6, 0, "obstacle"), (7, 1, "map")]
    hit = verdict(rec, {"goal_reached": True})
    assert "collided" not in clean["codes"] and "collided" in hit["codes"]
    assert "3 collisions (1 map, 2 obstacle)" in hit["failures"]


def test_an_agent_that_stops_making_progress_is_stuck_and_fails_the_verdict():
    from dfcoa_net.config import MetricsConfig
    from dfcoa_net.metrics.progress import stuck_spells
    from dfcoa_net.metrics.verdict import verdict

    cfg = MetricsConfig(stuck_window_s=3.0, stuck_move_m=0.2)
    rec = _recording(np.linspace(0.0, 10.0, T))  # both on their slots all the way
    args = (rec.t_s, rec.poses, rec.alive, rec.vl_pose, rec.offsets, cfg)
    assert stuck_spells(*args) == []
    rec.poses[30:, 1, :2] = rec.poses[30, 1, :2]  # agent 2 stops at t = 3 s, the VL goes on
    spells = stuck_spells(*args)
    (sp,) = spells
    assert sp["agent"] == 2 and 3.0 <= sp["start_s"] <= 4.5 and sp["length_s"] >= 3.0
    assert sp["slot_error_m"] >= cfg.tau_c_m
    v = verdict(rec, {"goal_reached": True, "stuck": spells})
    assert "stuck" in v["codes"]
    assert any(f.startswith("agent 2 made no progress") for f in v["failures"])
    # a dead agent is not stuck
    rec.alive[30:, 1] = False
    assert stuck_spells(*args) == []
