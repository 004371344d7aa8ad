"""The run's figures (``rundir/plots.py``, ``rundir/plotstyle.py``): the steering plotted
without jumps over pi, one colour per robot for a large fleet, legends outside the map, and a
titled panel with its unit for every metric series (no raw keys, no time against time)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_hex
from smallworld import small_grid, small_scenario

from dfcoa_net.engine import run_simulation
from dfcoa_net.geometry import wrap_angle
from dfcoa_net.metrics.run import run_metrics
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.plots import (
    METRIC_PANELS,
    metric_panels,
    plot_metric_series,
    trajectories_figure,
    velocities_figure,
)
from dfcoa_net.rundir.plotstyle import robot_styles, steering_series, unwrap_nan


def turning_recording(n_agents: int, ticks: int = 200, dt_s: float = 0.1) -> Recording:
    """A made-up fleet driving circles: headings (and so steering directions) cross +-pi."""
    t = np.arange(ticks) * dt_s
    th = (0.5 * t)[:, None] + np.linspace(0, 1, n_agents)[None, :]
    r = 1.0 + 0.2 * np.arange(n_agents)[None, :]
    poses = np.stack([10 + r * np.sin(th), 5 - r * np.cos(th), wrap_angle(th)], axis=-1)
    twists = np.stack([0.5 * r * np.ones_like(th), np.full_like(th, 0.5)], axis=-1)
    vl = np.stack([10 + np.sin(0.5 * t), 5 - np.cos(0.5 * t), wrap_angle(0.5 * t)], axis=-1)
    nan = np.full((ticks, n_agents), np.nan)
    return Recording(
        "turning", n_agents, 0, "simulate", dt_s, np.array([12.0, 5.0]),
        np.zeros((n_agents, 2)), vl[::20, :2], {}, t_s=t, poses=poses, twists=twists,
        alive=np.ones((ticks, n_agents), bool), vl_pose=vl, vl_twist=np.tile([0.5, 0.5],
                                                                              (ticks, 1)),
        vl_goal=np.zeros(ticks, bool), vl_shape=np.tile([1.0, 0.0], (ticks, 1)),
        est_pose=poses, est_cov_diag=np.zeros((ticks, n_agents, 3)),
        err=np.zeros((ticks, n_agents, 2)), mode=np.zeros((ticks, n_agents), int),
        steer=np.asarray(wrap_angle(th + 0.1)), n_particles=nan, cmd=twists, latency_ms=nan,
        deadline_misses=np.zeros(ticks, int), compute_ms=nan)


def test_the_steering_plotted_never_jumps_by_more_than_pi():
    rec = turning_recording(4)
    assert np.abs(np.diff(rec.steer, axis=0)).max() > np.pi  # the recorded one wraps
    plt, fig = velocities_figure(rec)
    try:
        lines = fig.axes[2].get_lines()
        assert len(lines) == 4
        for i, line in enumerate(lines):
            y = np.asarray(line.get_ydata(), dtype=float)
            assert np.abs(np.diff(y)).max() <= np.pi
            np.testing.assert_allclose(y, np.unwrap(rec.steer[:, i]))  # the same directions
    finally:
        plt.close(fig)


def test_steering_is_blank_while_standing_still_and_nan_does_not_break_unwrapping():
    steer = np.array([3.0, -3.1, 3.05, 0.0, -3.0])
    cmd = np.array([[0.3, 0.0], [0.3, 0.0], [0.3, 0.0], [0.0, 0.0], [0.3, 0.0]])
    out = steering_series(steer[:, None], cmd[:, None])[:, 0]
    assert np.isnan(out[3]) and np.isfinite(np.delete(out, 3)).all()
    assert np.abs(np.diff(np.delete(out, 3))).max() <= np.pi
    np.testing.assert_allclose(unwrap_nan(np.array([np.nan, 3.0, np.nan, -3.0])),
                               [np.nan, 3.0, np.nan, 2 * np.pi - 3.0])


def test_thirty_two_robots_get_thirty_two_colours_and_the_legend_sits_outside_the_map():
    styles = robot_styles(32)
    assert len({to_hex(s["color"]) for s in styles}) == 32
    assert robot_styles(70)[65]["ls"] != robot_styles(70)[5]["ls"]  # past 60: another dash
    rec = turning_recording(32)
    plt, fig = trajectories_figure(rec, small_grid(small_scenario()))
    try:
        ax = fig.axes[0]
        robots = [ln for ln in ax.get_lines() if ln.get_label().startswith("a")]
        assert len(robots) == 32 and len({to_hex(ln.get_color()) for ln in robots}) == 32
        fig.canvas.draw()
        legend = ax.get_legend().get_window_extent()
        assert legend.x0 >= ax.get_window_extent().x1  # right of the map, not on it
    finally:
        plt.close(fig)


def test_every_metric_series_has_a_titled_panel_with_a_unit(tmp_path):
    sc = small_scenario(duration_s=2.0)
    grid = small_grid(sc)
    rec = run_simulation(sc, grid)
    _, series = run_metrics(rec, grid, sc)
    per_tick = {k for k, v in series.items() if np.shape(v)[:1] == (rec.ticks,)}
    drawn = {key for _t, _y, curves in METRIC_PANELS for key, _label in curves}
    # every per-tick series is drawn except the time itself and the centroids' coordinates
    assert per_tick - drawn == {"t_s", "centroid_xy", "desired_centroid_xy"}
    panels = metric_panels(series, rec.ticks)
    assert len(panels) == len(METRIC_PANELS)
    for title, ylabel, _curves in panels:
        assert title not in series and "[" in ylabel and "]" in ylabel
    plot_metric_series(rec.t_s, series, tmp_path / "metrics.png")
    assert (tmp_path / "metrics.png").stat().st_size > 0
