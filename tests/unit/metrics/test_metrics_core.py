"""docs/design.md section 7 figures on tiny cases worked out by hand (paper Eq. 6-11)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dfcoa_net.config import MetricsConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.metrics import risk as metrics_risk
from dfcoa_net.metrics.core import (
    RunArrays,
    compute_metrics,
    desired_slots,
    fste,
    latency_stats,
    metric_series,
    stability_pct,
    window_mask,
)
from dfcoa_net.metrics.risk import (
    ObstacleIndex,
    clearance_m,
    component_distances,
    vehicle_pair_terms,
)

REQUIRED = ("fce_rms_m fce_mean_m fce_max_m fce_x_rms_m fce_y_rms_m fse_rms_m fse_mean_m "
            "stability_pct vce_rms v_rms_mean_mps w_rms_mean_radps risk_mean risk_max "
            "min_inter_vehicle_m min_obstacle_clearance_m collisions loc_rms_m goal_reached "
            "time_to_goal_s path_length_m latency_ms deadline_misses invalid_messages ticks "
            "agents scenario seed mode stability_tau_c_m stability_tau_s_m fste_window_s "
            "v_rms_mps w_rms_radps loc_rms_m_per_agent").split()


def _poses(xy, theta=0.0):
    xy = np.asarray(xy, dtype=float)
    return np.concatenate([xy, np.full(xy.shape[:-1] + (1,), theta)], axis=-1)


def hand_run(**over) -> RunArrays:
    """2 UGVs, 3 ticks 1 s apart; slots s1 = (1, 0), s2 = (-1, 0).

    tick 0: VL (0,0,0); UGVs on their slots (1,0), (-1,0)      -> E_c 0,   E_s 0
    tick 1: VL (0,0,0); UGVs (1.3,0.4), (-0.7,0.4): X_c = (0.3, 0.4) -> E_c 0.5, E_s 0
    tick 2: VL (0,0,pi/2): slots (0,1), (0,-1); UGVs (0,2), (0,-2)   -> E_c 0,   E_s 1
    v1 = [.2,.4,0], v2 = [.4,.2,0]; w1 = [.1,0,0], w2 = [-.1,0,.2]; VL twist (.3,0),(.3,0),(0,0)
    """
    fields = dict(
        t_s=[0.0, 1.0, 2.0],
        poses=_poses([[[1, 0], [-1, 0]], [[1.3, 0.4], [-0.7, 0.4]], [[0, 2], [0, -2]]]),
        twists=[[[0.2, 0.1], [0.4, -0.1]], [[0.4, 0.0], [0.2, 0.0]], [[0.0, 0.0], [0.0, 0.2]]],
        alive=np.ones((3, 2), dtype=bool),
        vl_pose=[[0, 0, 0], [0, 0, 0], [0, 0, math.pi / 2]],
        vl_twist=[[0.3, 0.0], [0.3, 0.0], [0.0, 0.0]],
        slots_xy=[[1.0, 0.0], [-1.0, 0.0]],
    )
    fields.update(over)
    return RunArrays(**fields)


def test_desired_slots_rotate_with_the_leader():
    slots = desired_slots(np.array([[2.0, 3.0, math.pi / 2]]), np.array([[1.0, 0.5]]))
    # R(90 deg) (1, 0.5) = (-0.5, 1) -> (1.5, 4)
    np.testing.assert_allclose(slots[0, 0], [1.5, 4.0], atol=1e-12)


def test_hand_case_formation_velocity_and_pair_figures():
    m = compute_metrics(hand_run(), MetricsConfig(fste_window_s=2.0, risk_lambda1=1.0))
    approx = lambda x: pytest.approx(x, abs=1e-9)  # noqa: E731
    assert m["fce_rms_m"] == approx(math.sqrt(0.25 / 3))  # E_c = 0, .5, 0
    assert m["fce_mean_m"] == approx(0.5 / 3)
    assert m["fce_max_m"] == approx(0.5)
    assert m["fce_x_rms_m"] == approx(math.sqrt(0.09 / 3))  # x error 0, .3, 0
    assert m["fce_y_rms_m"] == approx(math.sqrt(0.16 / 3))  # y error 0, .4, 0
    assert m["fse_rms_m"] == approx(math.sqrt(1 / 3))  # E_s = 0, 0, 1
    assert m["fse_mean_m"] == approx(1 / 3)
    # FStE over (t-2, t]: 0, (0+.5)/2, (.5+0)/2; tick 2 fails E_s = 1 > .5 -> 2 of 3 stable
    assert m["stability_pct"] == approx(200 / 3)
    assert m["stable_ticks"] == 2
    # V_c = .3, .3, 0 matches the VL; w_c = 0, 0, .1 vs 0 -> E_v = 0, 0, .1
    assert m["vce_rms"] == approx(math.sqrt(0.01 / 3))
    # v RMS: sqrt((.04+.16+0)/3) for both; w RMS: sqrt(.01/3) and sqrt((.01+.04)/3)
    assert m["v_rms_mps"] == [approx(math.sqrt(0.2 / 3))] * 2
    assert m["w_rms_radps"] == [approx(math.sqrt(0.01 / 3)), approx(math.sqrt(0.05 / 3))]
    assert m["w_rms_mean_radps"] == approx((math.sqrt(0.01 / 3) + math.sqrt(0.05 / 3)) / 2)
    # pair distance 2, 2, 4; ordered pairs: R = 2/4, 2/4, 2/16 -> R_n = R * .25
    assert m["min_inter_vehicle_m"] == approx(2.0)
    assert m["risk_max"] == approx(0.125)
    assert m["risk_mean"] == approx((0.125 + 0.125 + 0.03125) / 3)
    assert m["ticks"] == 3 and m["agents"] == 2
    assert m["min_obstacle_clearance_m"] is None  # no grid given
    assert m["loc_rms_m"] is None and m["latency_ms"] is None and m["goal_reached"] is None


def test_series_match_the_hand_case():
    s = metric_series(hand_run(), MetricsConfig(fste_window_s=2.0, risk_lambda1=1.0))
    np.testing.assert_allclose(s["e_c"], [0, 0.5, 0], atol=1e-12)
    np.testing.assert_allclose(s["e_s"], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(s["fste"], [0, 0.25, 0.25], atol=1e-12)
    np.testing.assert_allclose(s["e_v"], [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(s["risk_n"], [0.125, 0.125, 0.03125])
    np.testing.assert_allclose(s["min_inter_vehicle_m"], [2, 2, 4])


def test_dead_robot_is_excluded_everywhere():
    """A third UGV with an off-centre slot dies at tick 1 and is recorded at a wild pose.

    Live-slot centroids: X_c* stays the mean of slots 1 and 2, so every figure equals the
    two-robot hand case.
    """
    base = hand_run()
    poses = np.concatenate([base.poses, np.full((3, 1, 3), 50.0)], axis=1)
    poses[0, 2] = [0.0, 5.0, 0.0]  # on its slot while alive
    poses[2, 2] = np.nan
    twists = np.concatenate([base.twists, np.full((3, 1, 2), 9.0)], axis=1)
    twists[0, 2] = [0.3, 0.0]  # tick 0: V_c = (.2+.4+.3)/3 = .3, w_c = 0: VCE unchanged
    alive = np.ones((3, 3), dtype=bool)
    alive[1:, 2] = False
    run = hand_run(poses=poses, twists=twists, alive=alive,
                   slots_xy=[[1.0, 0.0], [-1.0, 0.0], [0.0, 5.0]])
    ref, m = compute_metrics(hand_run()), compute_metrics(run)
    for key in ("fce_rms_m", "fce_max_m", "fse_rms_m", "stability_pct", "vce_rms"):
        assert m[key] == pytest.approx(ref[key], abs=1e-9), key
    assert m["min_inter_vehicle_m"] == pytest.approx(2.0)
    assert m["v_rms_mps"][2] == pytest.approx(0.3)  # only its live tick counts
    assert m["agents"] == 3


def test_fste_is_causal_and_uses_the_samples_available_at_the_start():
    # window 2 s over (t-2, t]: 1, (1+2)/2, (2+3)/2, (3+4)/2
    out = fste(np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.0, 2.0, 3.0, 4.0]), 2.0)
    np.testing.assert_allclose(out, [1.0, 1.5, 2.5, 3.5])
    # 0.1 s ticks: exactly window/dt = 20 samples once enough history exists (k*dt rounding)
    t = np.arange(40) * 0.1
    out = fste(t, np.arange(40.0), 2.0)
    assert out[39] == pytest.approx(np.mean(np.arange(20, 40)))
    # nan (no live UGV) samples are skipped, not counted as zero
    np.testing.assert_allclose(fste(np.array([0.0, 1.0]), np.array([np.nan, 2.0]), 5.0),
                               [np.nan, 2.0])


def test_stability_thresholds_are_inclusive_at_the_boundary():
    # UGVs at (2, 0), (-1, 0) against slots (1, 0), (-1, 0) at the VL: X_c = (.5, 0) ->
    # E_c = .5 exactly, relative (1.5, 0), (-1.5, 0) vs (1, 0), (-1, 0) -> E_s = .5 exactly
    run = hand_run(poses=_poses([[[2.0, 0], [-1.0, 0]]] * 3), vl_pose=[[0, 0, 0]] * 3)
    s = metric_series(run)
    np.testing.assert_array_equal(s["fste"], 0.5)
    np.testing.assert_array_equal(s["e_s"], 0.5)
    assert compute_metrics(run, MetricsConfig(tau_c_m=0.5, tau_s_m=0.5))["stability_pct"] == 100
    assert compute_metrics(run, MetricsConfig(tau_c_m=0.4999))["stability_pct"] == 0
    assert compute_metrics(run, MetricsConfig(tau_s_m=0.4999))["stability_pct"] == 0
    assert math.isnan(stability_pct([np.nan], [np.nan], 0.5, 0.5))


def test_window_selects_half_open_ticks_and_keeps_fste_history():
    run = hand_run()
    m = compute_metrics(run, window=(1.0, 2.0))  # tick 1 only
    assert m["ticks"] == 1 and m["t_start_s"] == 1.0 and m["t_end_s"] == 1.0
    assert m["fce_rms_m"] == pytest.approx(0.5) and m["fce_mean_m"] == pytest.approx(0.5)
    # FStE at t = 1 averages ticks 0 and 1 (0.25) although tick 0 is outside the window
    assert m["stability_pct"] == 100
    after = compute_metrics(run, window=(1.0, math.inf))
    assert after["ticks"] == 2 and after["window_s"] == [1.0, None]
    np.testing.assert_array_equal(window_mask(run.t_s, (0.5, 1.5)), [False, True, False])
    with pytest.raises(ValueError, match="window"):
        window_mask(run.t_s, (2.0, 1.0))


def test_per_tick_counts_are_windowed_scalar_counts_passed_through():
    run = hand_run()
    m = compute_metrics(run, window=(1.0, 3.0), collisions=np.array([1, 0, 2]),
                        deadline_misses=5, invalid_messages=np.array([0, 1, 1]))
    assert (m["collisions"], m["deadline_misses"], m["invalid_messages"]) == (2, 5, 2)
    with pytest.raises(ValueError, match="per-tick"):
        compute_metrics(run, collisions=np.array([1, 2]))


def test_risk_normalisation_ordered_pairs():
    """Choice: Eq. (11) sums ordered pairs i != j, so one pair counts twice.

    With lambda1 = 1: one pair at 0.5 m: R = 2/0.25 = 8, R d_crit^2 = 2 -> saturates at 1. At
    sqrt(2)*0.5 m the pair scores exactly 1; at 1 m, 2/1 * .25 = 0.5; at 2 m, 2/4 * .25 = 0.125.
    (The default lambda1 = 0.5 halves these: see the test below.)
    """
    d = np.array([0.5, math.sqrt(2) * 0.5, 1.0, 2.0])
    xy = np.zeros((4, 2, 2))
    xy[:, 1, 0] = d
    min_d, inv_sq = vehicle_pair_terms(xy, np.ones((4, 2), dtype=bool))
    np.testing.assert_allclose(min_d, d)
    np.testing.assert_allclose(inv_sq, 2 / d**2)
    run = hand_run(t_s=np.arange(4.0), poses=_poses(xy), twists=np.zeros((4, 2, 2)),
                   alive=np.ones((4, 2), dtype=bool), vl_pose=np.zeros((4, 3)),
                   vl_twist=np.zeros((4, 2)))
    cfg1 = MetricsConfig(risk_lambda1=1.0)
    np.testing.assert_allclose(metric_series(run, cfg1)["risk_n"], [1.0, 1.0, 0.5, 0.125])
    # a dead partner contributes nothing
    alive = np.ones((4, 2), dtype=bool)
    alive[:, 1] = False
    assert vehicle_pair_terms(xy, alive)[1].tolist() == [0, 0, 0, 0]


def _one_cell_grid():
    """10 x 10 m, 1 m cells; one blocked cell (col 5, row 5) covering [5, 6] x [5, 6]."""
    b = np.zeros((10, 10), dtype=bool)
    b[5, 5] = True
    return OccupancyGrid(b, 1.0)


def test_obstacle_distance_is_to_the_cell_boundary():
    idx = ObstacleIndex.from_grid(_one_cell_grid())
    pts = np.array([[4.0, 5.5], [4.5, 5.5], [4.0, 4.0], [5.5, 5.5], [0.3, 2.0]])
    # 1 m to the left face; 0.5 m; diagonal corner (5, 5) at sqrt(2); inside; map edge 0.3
    np.testing.assert_allclose(clearance_m(idx, pts), [1.0, 0.5, math.sqrt(2), 0.0, 0.3])
    p, lab, d = component_distances(idx, pts[:3], range_m=3.5)
    np.testing.assert_array_equal(p, [0, 1, 2])
    np.testing.assert_array_equal(lab, [1, 1, 1])
    np.testing.assert_allclose(d, [1.0, 0.5, math.sqrt(2)])


def test_obstacle_risk_normalisation_and_sensing_range():
    grid = _one_cell_grid()
    # one UGV per tick at box distance .5, 1, 3.5 (range edge, counted), 4 (beyond range)
    xy = np.array([[4.5, 5.5], [4.0, 5.5], [1.5, 5.5], [1.0, 5.5]])[:, None, :]
    run = RunArrays(t_s=np.arange(4.0), poses=_poses(xy), twists=np.zeros((4, 1, 2)),
                    alive=np.ones((4, 1), dtype=bool), vl_pose=np.zeros((4, 3)),
                    vl_twist=np.zeros((4, 2)), slots_xy=np.zeros((1, 2)))
    s = metric_series(run, MetricsConfig(), grid)
    # R = 1/d^2, R_n = R * .25: 1, .25, .25/12.25, 0
    np.testing.assert_allclose(s["risk_n"], [1.0, 0.25, 0.25 / 3.5**2, 0.0])
    np.testing.assert_allclose(s["min_clearance_m"], [0.5, 1.0, 1.5, 1.0])  # last: map edge
    assert compute_metrics(run, grid=grid)["min_obstacle_clearance_m"] == pytest.approx(0.5)
    no_obstacle_term = metric_series(run, MetricsConfig(risk_lambda2=0.0), grid)
    np.testing.assert_array_equal(no_obstacle_term["risk_n"], 0.0)


def test_two_components_each_count_once():
    b = np.zeros((10, 10), dtype=bool)
    b[5, 5:7] = True  # component 1: two cells [5, 7] x [5, 6]
    b[5, 2] = True  # component 2: [2, 3] x [5, 6]
    idx = ObstacleIndex.from_grid(OccupancyGrid(b, 1.0))
    p, lab, d = component_distances(idx, np.array([[4.0, 5.5]]), 3.5)
    # both 1 m away; the two cells of component 1 give one entry
    assert sorted(lab.tolist()) == [1, 2] and p.tolist() == [0, 0]
    np.testing.assert_allclose(d, [1.0, 1.0])


def _brute_force(grid, pts):
    """Per point: box distance to every component (all its cells) and to the map edge."""
    labels, n = grid.components
    rows, cols = np.nonzero(grid.blocked)
    gap = np.maximum(np.abs(pts[:, None] - grid.cell_to_world(np.stack([cols, rows], -1))[None])
                     - 0.5 * grid.resolution_m, 0.0)
    box, lab = np.hypot(gap[..., 0], gap[..., 1]), labels[rows, cols]
    per_comp = np.stack([box[:, lab == k].min(axis=1) for k in range(1, n + 1)], axis=1)
    (x0, y0), w, h = grid.origin_xy, grid.width_m, grid.height_m
    edge = np.minimum.reduce([pts[:, 0] - x0, x0 + w - pts[:, 0], pts[:, 1] - y0,
                              y0 + h - pts[:, 1]])
    return per_comp, edge


@pytest.mark.parametrize("walls, range_m", [(False, 0.4), (True, 3.5)])
def test_distances_match_brute_force_on_a_cluttered_map(walls, range_m, monkeypatch):
    """Many small components, plus (second case) long walls seen from afar, which need the
    exact fallback beyond the 8 nearest cells of a component."""
    rng = np.random.default_rng(5)
    blocked = rng.random((80, 80)) < 0.03
    if walls:
        blocked[10:60, 40:44] = True
        blocked[55:60, 10:44] = True
    grid = OccupancyGrid(blocked, 0.1, (1.0, -2.0))
    idx = ObstacleIndex.from_grid(grid)
    pts = np.array([1.0, -2.0]) + rng.random((40, 2)) * 8.0
    pts = pts[~grid.is_blocked_world(pts)]
    per_comp, edge = _brute_force(grid, pts)
    np.testing.assert_allclose(clearance_m(idx, pts), np.minimum(per_comp.min(1), edge))
    refined = []
    real = metrics_risk._refine_min
    monkeypatch.setattr(metrics_risk, "_refine_min",
                        lambda *a: refined.append(len(a[3])) or real(*a))
    p, k, d = component_distances(idx, pts, range_m)
    assert refined or not walls  # the fallback path ran
    got = np.full(per_comp.shape, np.inf)
    got[p, k - 1] = d
    np.testing.assert_allclose(got, np.where(per_comp <= range_m, per_comp, np.inf))


def test_localisation_rms_per_agent_and_pooled():
    run = hand_run()
    est = run.poses.copy()
    est[:, 0, :2] += [0.3, 0.4]  # agent 1 off by 0.5 m at every tick
    est[1:, 1, 0] += 0.1  # agent 2 off by 0.1 m at ticks 1, 2 ...
    est[0, 1] = np.nan  # ... and unknown at tick 0
    m = compute_metrics(hand_run(est_poses=est))
    assert m["loc_rms_m_per_agent"] == [pytest.approx(0.5), pytest.approx(0.1)]
    assert m["loc_rms_m"] == pytest.approx(math.sqrt((3 * 0.25 + 2 * 0.01) / 5))


def test_latency_stats():
    stats = latency_stats(np.arange(1.0, 101.0))
    assert stats == pytest.approx({"p50": 50.5, "p90": 90.1, "p99": 99.01, "max": 100.0})
    assert latency_stats([]) is None and latency_stats(None) is None
    assert latency_stats([np.nan]) is None
    m = compute_metrics(hand_run(), window=(1.0, 3.0), latency_ms=[5.0, 7.0, 9.0],
                        latency_t_s=[0.0, 1.0, 2.0])
    assert m["latency_ms"]["max"] == 9.0 and m["latency_ms"]["p50"] == 8.0


def test_goal_time_and_vl_path_length():
    vl = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2.6, 0, 0]], dtype=float)
    run = RunArrays(t_s=np.arange(4.0) + 10.0, poses=np.zeros((4, 1, 3)),
                    twists=np.zeros((4, 1, 2)), alive=np.ones((4, 1), dtype=bool), vl_pose=vl,
                    vl_twist=np.zeros((4, 2)), slots_xy=np.zeros((1, 2)))
    m = compute_metrics(run, goal_xy=(3.0, 0.0), goal_radius_m=0.5)
    assert m["goal_reached"] is True and m["time_to_goal_s"] == pytest.approx(3.0)
    assert m["path_length_m"] == pytest.approx(2.6)
    m = compute_metrics(run, goal_xy=(3.0, 0.0), goal_radius_m=0.3)
    assert m["goal_reached"] is False and m["time_to_goal_s"] is None
    assert compute_metrics(run, window=(11.0, 13.0))["path_length_m"] == pytest.approx(1.0)


def _plain(x):
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_plain(v) for v in x)
    return x is None or type(x) in (bool, int, float, str)


def test_output_is_flat_json_without_nan_or_numpy_types():
    alive = np.ones((3, 2), dtype=bool)
    alive[:, 1] = False  # one robot only: no pairs -> min distance None
    m = compute_metrics(hand_run(alive=alive), grid=_one_cell_grid(), latency_ms=[1.0, 2.0],
                        goal_xy=(9.0, 9.0), scenario="s1", seed=7, mode="lockstep")
    assert set(REQUIRED) <= set(m)
    assert _plain(m)
    json.dumps(m, allow_nan=False)
    assert m["min_inter_vehicle_m"] is None and m["v_rms_mps"][1] is None
    assert (m["scenario"], m["seed"], m["mode"]) == ("s1", 7, "lockstep")
    assert set(m["latency_ms"]) == {"p50", "p90", "p99", "max"}
    assert m["stability_tau_c_m"] == 0.5 and m["fste_window_s"] == 2.0


def test_empty_window_and_bad_shapes():
    m = compute_metrics(hand_run(), window=(10.0, 20.0))
    assert m["ticks"] == 0 and m["fce_rms_m"] is None and m["stability_pct"] is None
    json.dumps(m, allow_nan=False)
    with pytest.raises(ValueError, match="poses"):
        hand_run(poses=np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match="t_s"):
        hand_run(t_s=[0.0, 0.0, 1.0])


def test_free_map_and_no_live_robot_with_a_grid():
    free = OccupancyGrid(np.zeros((10, 10), dtype=bool), 1.0, (-5.0, -5.0))
    m = compute_metrics(hand_run(), MetricsConfig(risk_lambda1=1.0), grid=free)
    # nearest to an edge: (0, +-2) at tick 2, 3 m from y = +-5
    assert m["min_obstacle_clearance_m"] == pytest.approx(3.0)
    assert m["risk_max"] == pytest.approx(0.125)  # pairs only
    dead = compute_metrics(hand_run(alive=np.zeros((3, 2), dtype=bool)), grid=_one_cell_grid())
    assert dead["risk_mean"] == 0.0 and dead["min_obstacle_clearance_m"] is None
    assert dead["fce_rms_m"] is None and dead["stability_pct"] is None
    json.dumps(dead, allow_nan=False)


def test_default_lambda1_scores_one_pair_at_d_crit_as_one():
    """docs/design.md section 7: one pair at d_crit = 0.5 m scores exactly 1 (ordered pairs,
    0.5)."""
    xy = np.array([[[0.0, 0.0], [0.5, 0.0]], [[0.0, 0.0], [1.0, 0.0]]])
    run = RunArrays(t_s=np.arange(2.0), poses=_poses(xy), twists=np.zeros((2, 2, 2)),
                    alive=np.ones((2, 2), dtype=bool), vl_pose=np.zeros((2, 3)),
                    vl_twist=np.zeros((2, 2)), slots_xy=np.zeros((2, 2)))
    s = metric_series(run, MetricsConfig())
    np.testing.assert_allclose(s["risk_n"], [1.0, 0.25])
