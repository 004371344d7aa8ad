"""Formation, velocity, safety and localisation figures of docs/design.md section 7 (paper Table 5).

Owns every figure of docs/design.md section 7 ("Metrics, exactly"), the definition, built on paper
section 3.3: FCE Eq. (6), FSE Eq. (7), FStE Eq. (8), VCE Eq. (9), RMS velocities Eq. (10) and the
collision risk Eq. (11) (its geometry lives in ``dfcoa_net.metrics.risk``). Everything here is a
pure function of recorded arrays: no I/O, no clock.

Input shapes (T ticks, N UGVs; SI units, map frame)::

    t_s (T,)  poses (T, N, 3) true [x, y, theta]  twists (T, N, 2) applied [v, omega]
    alive (T, N) bool  vl_pose (T, 3)  vl_twist (T, 2)  slots_xy (N, 2) in the VL frame (or
    (T, N, 2): an adapting formation's slots of every tick)
    est_poses (T, N, 3) estimated, nan where unknown

Choices the contract leaves open (documented once here):

- Desired slot p_i* = p_v + R(theta_v) s_i. Both centroids use the *live* UGVs only: X_c is the
  mean of their true positions and X_c* the mean of *their* slots, so a dead robot biases
  neither. A UGV is live at a tick when ``alive`` says so and its recorded pose is finite.
- FStE is the causal moving average of E_c over the samples with t - T < t_k <= t (the
  right-endpoint rectangle rule of Eq. 8, T/dt samples); early ticks average what is available.
- Stability counts ticks with FStE <= tau_c and E_s <= tau_s (inclusive) among ticks where both
  are defined (at least one live UGV).
- RMS velocities are per UGV over the ticks it is live, then averaged over UGVs (docs/design.md).
- Risk: ordered pairs i != j as Eq. (11) is written, so one pair at distance d contributes
  2 * lambda1 / d^2; with the default lambda1 = 0.5 one pair at d_crit scores exactly 1
  (R_n = min(1, R d_crit^2)), as does one obstacle component at d_crit (lambda2 = 1). d_ik is
  the distance from UGV i's centre to the nearest cell boundary of component k, counted within
  ``risk_sensing_range_m`` (inclusive). Risk and the minimum inter-vehicle distance use live
  UGVs only (a dead body that is hit still shows up in the collision count).
- Obstacle clearance is centre to the nearest blocked cell boundary or map edge (not minus the
  body radius).
- Goal and path length refer to the virtual leader (the formation's reference point, which
  stops inside the goal radius): goal reached when the VL comes within ``goal_radius_m``, time
  from the first recorded tick, path length travelled by the VL.
- ``window=(t0, t1)`` selects ticks with t0 <= t < t1 (half-open, so before/during/after windows
  do not share ticks). Time series are computed over the whole recording first, so FStE at the
  window's start still sees its history; goal figures always describe the whole run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dfcoa_net.config import MetricsConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.metrics.risk import (
    ObstacleIndex,
    min_clearance_series,
    normalised_risk,
    obstacle_inverse_square,
    vehicle_pair_terms,
)


def _checked(name: str, value: Any, shape: tuple[int | None, ...], dtype: type = float):
    a = np.asarray(value, dtype=dtype)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape,
                                                                            strict=True)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class RunArrays:
    """One recorded run (or any stretch of it) in the shapes of the module docstring."""

    t_s: np.ndarray
    poses: np.ndarray
    twists: np.ndarray
    alive: np.ndarray
    vl_pose: np.ndarray
    vl_twist: np.ndarray
    slots_xy: np.ndarray
    est_poses: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = _checked("t_s", self.t_s, (None,))
        if t.size == 0 or np.any(np.diff(t) <= 0):
            raise ValueError("t_s: must be non-empty and strictly increasing")
        nt = t.size
        # (N, 2), or (T, N, 2) when the formation's shape changed along the run
        slots = _checked("slots_xy", self.slots_xy, (None, 2) if np.ndim(self.slots_xy) == 2
                         else (nt, None, 2))
        n = slots.shape[-2]
        fixed = {
            "t_s": t, "slots_xy": slots,
            "poses": _checked("poses", self.poses, (nt, n, 3)),
            "twists": _checked("twists", self.twists, (nt, n, 2)),
            "alive": _checked("alive", self.alive, (nt, n), bool),
            "vl_pose": _checked("vl_pose", self.vl_pose, (nt, 3)),
            "vl_twist": _checked("vl_twist", self.vl_twist, (nt, 2)),
        }
        if self.est_poses is not None:
            fixed["est_poses"] = _checked("est_poses", self.est_poses, (nt, n, 3))
        for key, value in fixed.items():
            object.__setattr__(self, key, value)

    @property
    def n_ticks(self) -> int:
        return int(self.t_s.size)

    @property
    def n_agents(self) -> int:
        return int(self.slots_xy.shape[-2])

    @property
    def live(self) -> np.ndarray:
        """(T, N) alive and with a finite recorded position."""
        return self.alive & np.isfinite(self.poses[..., :2]).all(axis=-1)


# --------------------------------------------------------------------------- formation
def desired_slots(vl_pose: np.ndarray, slots_xy: np.ndarray) -> np.ndarray:
    """(T, N, 2) desired positions p_i* = p_v + R(theta_v) s_i; ``slots_xy`` (N, 2), or
    (T, N, 2) for a formation whose shape changed (``Recording.slots``)."""
    c, s = np.cos(vl_pose[:, 2])[:, None], np.sin(vl_pose[:, 2])[:, None]
    slots_xy = np.asarray(slots_xy, dtype=float)
    sx, sy = (slots_xy[None, :, 0], slots_xy[None, :, 1]) if slots_xy.ndim == 2 else (
        slots_xy[..., 0], slots_xy[..., 1])
    return np.stack([vl_pose[:, 0, None] + c * sx - s * sy,
                     vl_pose[:, 1, None] + s * sx + c * sy], axis=-1)


def _live_mean(values: np.ndarray, live: np.ndarray) -> np.ndarray:
    """Mean over axis 1 of (T, N, ...) values at live entries; nan where nothing is live."""
    mask = live.reshape(live.shape + (1,) * (values.ndim - 2))
    total = np.where(mask, values, 0.0).sum(axis=1)
    count = live.sum(axis=1).reshape((-1,) + (1,) * (values.ndim - 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / count


def centroids(
    positions_xy: np.ndarray, slots_world_xy: np.ndarray, live: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(actual X_c, desired X_c*), each (T, 2), both over the live UGVs only."""
    return _live_mean(positions_xy, live), _live_mean(slots_world_xy, live)


def fce(actual_c: np.ndarray, desired_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (6): E_c(t) = |X_c - X_c*| (T,) and the error vector X_c - X_c* (T, 2)."""
    err = actual_c - desired_c
    return np.hypot(err[:, 0], err[:, 1]), err


def fse(positions_xy, slots_world_xy, actual_c, desired_c, live) -> np.ndarray:
    """Eq. (7): E_s(t) = mean over live i of |(p_i - X_c) - (p_i* - X_c*)| in metres, (T,)."""
    rel = (positions_xy - actual_c[:, None]) - (slots_world_xy - desired_c[:, None])
    return _live_mean(np.hypot(rel[..., 0], rel[..., 1]), live)


def fste(t_s: np.ndarray, e_c: np.ndarray, window_s: float) -> np.ndarray:
    """Eq. (8): causal moving average of E_c over (t - window_s, t]; nan samples are skipped."""
    t_s = np.asarray(t_s, dtype=float)
    ok = np.isfinite(e_c)
    csum = np.concatenate([[0.0], np.cumsum(np.where(ok, e_c, 0.0))])
    cnt = np.concatenate([[0], np.cumsum(ok)])
    # tolerance so that a sample exactly window_s old (up to rounding of k*dt) is left out
    tol = 1e-9 * max(1.0, float(np.abs(t_s).max(initial=0.0)))
    lo = np.searchsorted(t_s, t_s - window_s + tol, side="left")
    hi = np.arange(1, t_s.size + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (csum[hi] - csum[lo]) / (cnt[hi] - cnt[lo])


def stable_ticks(fste_m, e_s_m, tau_c_m: float, tau_s_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(counted, stable) masks: ticks where both are defined, and those within both limits."""
    fste_m, e_s_m = np.asarray(fste_m, dtype=float), np.asarray(e_s_m, dtype=float)
    counted = np.isfinite(fste_m) & np.isfinite(e_s_m)
    return counted, counted & (fste_m <= tau_c_m) & (e_s_m <= tau_s_m)


def stability_pct(fste_m, e_s_m, tau_c_m: float, tau_s_m: float) -> float:
    """Share (%) of ticks with FStE <= tau_c and E_s <= tau_s; nan when no tick counts."""
    counted, stable = stable_ticks(fste_m, e_s_m, tau_c_m, tau_s_m)
    if not counted.any():
        return math.nan
    return 100.0 * stable.sum() / counted.sum()


# --------------------------------------------------------------------------- velocity
def vce(twists: np.ndarray, vl_twist: np.ndarray, live: np.ndarray):
    """Eq. (9): (E_v, V_c, omega_c), each (T,); V_c, omega_c are means over live UGVs."""
    mean = _live_mean(twists, live)
    dv, dw = mean[:, 0] - vl_twist[:, 0], mean[:, 1] - vl_twist[:, 1]
    return np.hypot(dv, dw), mean[:, 0], mean[:, 1]


def velocity_rms(twists: np.ndarray, live: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (10) per UGV: RMS over its live ticks of v and of omega, each (N,) (nan if never)."""
    sq = np.where(live[..., None], twists**2, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ms = sq / live.sum(axis=0)[:, None]
    return np.sqrt(ms[:, 0]), np.sqrt(ms[:, 1])


# --------------------------------------------------------------------------- localisation, net
def localisation_errors(positions_xy, est_poses, live) -> np.ndarray:
    """(T, N) position error |estimate - truth|; nan where unknown or not live."""
    err = np.hypot(*np.moveaxis(est_poses[..., :2] - positions_xy, -1, 0))
    return np.where(live, err, np.nan)


def localisation_rms(errors_m: np.ndarray) -> tuple[np.ndarray, float]:
    """(RMS per agent (N,), RMS pooled over every known sample); nan where nothing is known."""
    ok = np.isfinite(errors_m)
    sq = np.where(ok, errors_m**2, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_agent = np.sqrt(sq.sum(axis=0) / ok.sum(axis=0))
    overall = math.sqrt(sq.sum() / ok.sum()) if ok.any() else math.nan
    return per_agent, overall


def latency_stats(latency_ms) -> dict[str, float] | None:
    """p50/p90/p99/max (ms, linear-interpolated percentiles) of the finite samples, or None."""
    a = np.asarray([] if latency_ms is None else latency_ms, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    return {"p50": float(p50), "p90": float(p90), "p99": float(p99), "max": float(a.max())}


# --------------------------------------------------------------------------- goal, path
def path_length_m(xy: np.ndarray) -> float:
    """Length of the polyline through (K, 2) points."""
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def goal_progress(t_s, vl_pose, goal_xy, goal_radius_m: float) -> tuple[bool, float]:
    """(reached, time to goal from the first tick; nan if never) for the VL position."""
    d = np.hypot(vl_pose[:, 0] - goal_xy[0], vl_pose[:, 1] - goal_xy[1])
    hit = np.flatnonzero(d <= goal_radius_m)
    return (True, float(t_s[hit[0]] - t_s[0])) if hit.size else (False, math.nan)


# --------------------------------------------------------------------------- assembly
def metric_series(
    run: RunArrays, cfg: MetricsConfig | None = None, grid: OccupancyGrid | None = None
) -> dict[str, np.ndarray]:
    """Every per-tick series, for plots and for ``compute_metrics``. Without a grid, obstacles
    contribute no risk and clearance is nan."""
    cfg = cfg or MetricsConfig()
    live, xy = run.live, run.poses[..., :2]
    slots_w = desired_slots(run.vl_pose, run.slots_xy)
    xc, xc_des = centroids(xy, slots_w, live)
    e_c, err = fce(xc, xc_des)
    c, s = np.cos(run.vl_pose[:, 2]), np.sin(run.vl_pose[:, 2])
    e_s = fse(xy, slots_w, xc, xc_des, live)
    e_v, v_c, w_c = vce(run.twists, run.vl_twist, live)
    min_pair, pair_inv_sq = vehicle_pair_terms(xy, live)
    # a zero weight switches its term off: 0 * inf (coincident bodies) must not become nan
    risk = cfg.risk_lambda1 * pair_inv_sq if cfg.risk_lambda1 > 0 else np.zeros(run.n_ticks)
    clearance = np.full(run.n_ticks, np.nan)
    if grid is not None:
        index = ObstacleIndex.from_grid(grid)
        if cfg.risk_lambda2 > 0:
            risk = risk + cfg.risk_lambda2 * obstacle_inverse_square(
                xy, live, index, cfg.risk_sensing_range_m)
        clearance = min_clearance_series(xy, live, index)
    est = run.est_poses if run.est_poses is not None else np.full(run.poses.shape, np.nan)
    return {
        "t_s": run.t_s, "centroid_xy": xc, "desired_centroid_xy": xc_des,
        "e_c": e_c, "e_c_x": err[:, 0], "e_c_y": err[:, 1],
        "e_c_lon": c * err[:, 0] + s * err[:, 1], "e_c_lat": -s * err[:, 0] + c * err[:, 1],
        "e_s": e_s, "fste": fste(run.t_s, e_c, cfg.fste_window_s),
        "e_v": e_v, "v_c": v_c, "w_c": w_c, "risk": risk,
        "risk_n": normalised_risk(risk, cfg.risk_d_crit_m),
        "min_inter_vehicle_m": min_pair, "min_clearance_m": clearance,
        "loc_err_m": localisation_errors(xy, est, live),
    }


def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _stats(x: np.ndarray, *kinds: str) -> list[float | None]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return [None] * len(kinds)
    funcs = {"rms": lambda a: np.sqrt(np.mean(a**2)), "mean": np.mean, "max": np.max,
             "min": np.min}
    return [_num(funcs[k](x)) for k in kinds]


def _count(value, sel: np.ndarray) -> int:
    """A scalar count as given, or the sum of a per-tick (T,) count array over the selection."""
    a = np.asarray(value)
    if a.ndim == 0:
        return int(a)
    if a.shape != sel.shape:
        raise ValueError(f"per-tick counts must have shape {sel.shape}, got {a.shape}")
    return int(a[sel].sum())


def window_mask(t_s: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    """(T,) ticks with t0 <= t < t1; every tick when ``window`` is None."""
    if window is None:
        return np.ones(len(t_s), dtype=bool)
    t0, t1 = window
    if not t0 < t1:
        raise ValueError(f"window: t0 must be before t1, got {window}")
    return (t_s >= t0) & (t_s < t1)


def compute_metrics(
    run: RunArrays,
    cfg: MetricsConfig | None = None,
    grid: OccupancyGrid | None = None,
    *,
    window: tuple[float, float] | None = None,
    series: dict[str, np.ndarray] | None = None,
    collisions=0,
    deadline_misses=0,
    invalid_messages=0,
    latency_ms=None,
    latency_t_s=None,
    goal_xy: tuple[float, float] | None = None,
    goal_radius_m: float = 0.5,
    scenario: str | None = None,
    seed: int | None = None,
    mode: str | None = None,
) -> dict[str, Any]:
    """The flat, JSON-ready ``metrics.json`` dict of docs/design.md section 7 (NaN becomes None).

    Counts (``collisions``, ``deadline_misses``, ``invalid_messages``) are ints, or (T,) per-tick
    arrays so a window can count its own. ``latency_t_s`` (same length as ``latency_ms``) lets a
    window pick its latency samples. Pass ``series=metric_series(...)`` to reuse it across
    windows.
    """
    cfg = cfg or MetricsConfig()
    s = series if series is not None else metric_series(run, cfg, grid)
    sel = window_mask(run.t_s, window)
    w = {k: v[sel] for k, v in s.items() if k != "t_s"}
    live = run.live[sel]
    fce_rms, fce_mean, fce_max = _stats(w["e_c"], "rms", "mean", "max")
    v_rms, w_rms = velocity_rms(run.twists[sel], live)
    loc_agent, loc_all = localisation_rms(w["loc_err_m"])
    lat = np.asarray([] if latency_ms is None else latency_ms, dtype=float).ravel()
    if latency_t_s is not None and window is not None:
        lat = lat[window_mask(np.asarray(latency_t_s, dtype=float).ravel(), window)]
    reached, t_goal = (None, math.nan) if goal_xy is None else goal_progress(
        run.t_s, run.vl_pose, goal_xy, goal_radius_m)
    _, stable = stable_ticks(w["fste"], w["e_s"], cfg.tau_c_m, cfg.tau_s_m)
    sel_t = run.t_s[sel]
    return {
        "scenario": scenario, "seed": seed, "mode": mode,
        "window_s": None if window is None else [_num(window[0]), _num(window[1])],
        "t_start_s": _num(sel_t[0]) if sel_t.size else None,
        "t_end_s": _num(sel_t[-1]) if sel_t.size else None,
        "ticks": int(sel.sum()), "agents": run.n_agents,
        "fce_rms_m": fce_rms, "fce_mean_m": fce_mean, "fce_max_m": fce_max,
        "fce_x_rms_m": _stats(w["e_c_x"], "rms")[0], "fce_y_rms_m": _stats(w["e_c_y"], "rms")[0],
        "fce_lon_rms_m": _stats(w["e_c_lon"], "rms")[0],
        "fce_lat_rms_m": _stats(w["e_c_lat"], "rms")[0],
        "fse_rms_m": _stats(w["e_s"], "rms")[0], "fse_mean_m": _stats(w["e_s"], "mean")[0],
        "stability_pct": _num(stability_pct(w["fste"], w["e_s"], cfg.tau_c_m, cfg.tau_s_m)),
        "stable_ticks": int(stable.sum()),
        "stability_tau_c_m": cfg.tau_c_m, "stability_tau_s_m": cfg.tau_s_m,
        "fste_window_s": cfg.fste_window_s,
        "vce_rms": _stats(w["e_v"], "rms")[0],
        "v_rms_mps": [_num(x) for x in v_rms], "w_rms_radps": [_num(x) for x in w_rms],
        "v_rms_mean_mps": _stats(v_rms, "mean")[0], "w_rms_mean_radps": _stats(w_rms, "mean")[0],
        "risk_mean": _stats(w["risk_n"], "mean")[0], "risk_max": _stats(w["risk_n"], "max")[0],
        "risk_lambda1": cfg.risk_lambda1, "risk_lambda2": cfg.risk_lambda2,
        "risk_d_crit_m": cfg.risk_d_crit_m,
        "min_inter_vehicle_m": _stats(w["min_inter_vehicle_m"], "min")[0],
        "min_obstacle_clearance_m": _stats(w["min_clearance_m"], "min")[0],
        "collisions": _count(collisions, sel),
        "deadline_misses": _count(deadline_misses, sel),
        "invalid_messages": _count(invalid_messages, sel),
        "loc_rms_m": _num(loc_all), "loc_rms_m_per_agent": [_num(x) for x in loc_agent],
        "goal_reached": reached, "time_to_goal_s": _num(t_goal),
        "path_length_m": path_length_m(run.vl_pose[sel, :2]),
        "latency_ms": latency_stats(lat),
    }
