"""The run's figures (paper Fig. 11-15 / 16-20) drawn from a Recording and its metric series.

- ``trajectories.png``: the map, the VL's planned path and driven path, each UGV's trajectory
  (Fig. 11 / 16);
- ``velocities.png``: linear and angular velocity and the safety layer's steering direction per
  UGV (Fig. 12-13 / 17-18);
- ``pose_errors.png``: e_x, e_y per UGV (Fig. 14 / 19);
- ``metrics.png``: the formation, velocity, risk and distance figures over time (Fig. 15 / 20),
  one titled panel per quantity with its unit (``METRIC_PANELS``: the one place that names
  each series of ``metric_series`` for a reader).

The look (colours per robot, legends outside the map, the unwrapped steering) is
``plotstyle.py``'s; the animation of a run is ``animate.py``'s.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.plotstyle import (
    legend_outside,
    map_axes,
    pyplot,
    robot_styles,
    steering_series,
)
from dfcoa_net.rundir.report import saturated_share

# (title, y label, ((series key, legend label), ...)) of every panel of metrics.png, in order;
# a 2-D (T, N) series is drawn as its mean and maximum over the UGVs
METRIC_PANELS: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...] = (
    ("Formation centroid error (FCE, Eq. 6) and its moving average (FStE, Eq. 8)", "FCE [m]",
     (("e_c", "E_c = |X_c - X_c*|"), ("fste", "FStE"))),
    ("FCE components", "FCE component [m]",
     (("e_c_x", "x (map)"), ("e_c_y", "y (map)"), ("e_c_lon", "along the VL's heading"),
      ("e_c_lat", "across the VL's heading"))),
    ("Formation shape error (FSE, Eq. 7)", "E_s [m]", (("e_s", "E_s"),)),
    ("Velocity centroid error (VCE, Eq. 9)", "E_v [m/s, rad/s]",
     (("e_v", "|(V_c - v_VL, ω_c - ω_VL)|"),)),
    ("Fleet's mean velocity", "V_c [m/s], ω_c [rad/s]",
     (("v_c", "V_c, linear [m/s]"), ("w_c", "ω_c, angular [rad/s]"))),
    ("Collision risk (Eq. 11), inverse-square sum", "R [1/m²]", (("risk", "R"),)),
    ("Normalised collision risk", "R_n [-]", (("risk_n", "R_n = min(1, R d_crit²)"),)),
    ("Smallest distances, from robot centres", "distance [m]",
     (("min_inter_vehicle_m", "UGV to UGV, centre to centre"),
      ("min_clearance_m", "UGV centre to obstacle"))),
    ("MCL position error |estimate - truth|", "MCL error [m]", (("loc_err_m", "over the UGVs"),)),
)


@dataclass(frozen=True)
class Marks:
    """Reference lines on the metric curves (None: not drawn): the stability thresholds and
    the robot's body radius (where two bodies, or a body and an obstacle, touch)."""

    tau_c_m: float | None = None
    tau_s_m: float | None = None
    body_radius_m: float | None = None

    @classmethod
    def of(cls, scenario: Scenario | None) -> Marks:
        if scenario is None:
            return cls()
        m = scenario.metrics
        return cls(m.tau_c_m, m.tau_s_m, scenario.robot.body_radius_m)


def _save(plt, fig, path: Path, dpi: int) -> None:
    fig.savefig(path, dpi=dpi, bbox_inches="tight")  # legends sit outside the axes
    plt.close(fig)


def trajectories_figure(rec: Recording, grid: OccupancyGrid):
    """(pyplot, figure) of trajectories.png."""
    plt, fig, ax = map_axes(grid, 7)
    wp = rec.plan_waypoints
    ax.plot(wp[:, 0], wp[:, 1], "--", color="tab:gray", lw=1.2, label="VL plan (improved A*)")
    ax.plot(rec.vl_pose[:, 0], rec.vl_pose[:, 1], color="k", lw=1.5, label="VL, driven")
    for i, style in enumerate(robot_styles(rec.n_agents)):
        p = rec.poses[:, i]
        ax.plot(p[:, 0], p[:, 1], lw=1.0, label=f"a{i + 1}", **style)
        ax.plot(*p[0, :2], "o", ms=4, color=style["color"])
    ax.plot([], [], "o", ms=4, color="tab:gray", label="start (dots)")
    ax.plot(*rec.goal, "r*", ms=12, label="goal")
    for n, (tick, i, _kind) in enumerate(rec.collisions):
        ax.plot(*rec.poses[tick, i, :2], "rx", ms=8, label=None if n else "collision")
    legend_outside(ax)
    ax.set_title(f"{rec.scenario_name}: {rec.n_agents} UGVs, trajectories")
    return plt, fig


def plot_trajectories(rec: Recording, grid: OccupancyGrid, path: Path) -> None:
    _save(*trajectories_figure(rec, grid), path, 110)


def plot_scenario(grid: OccupancyGrid, waypoints: np.ndarray, start, goal, title: str,
                  path: Path) -> None:
    """The map with the leader's planned path (the README's scenario figures)."""
    plt, fig, ax = map_axes(grid, 6)
    ax.plot(waypoints[:, 0], waypoints[:, 1], "-", color="tab:red", lw=1.5,
            label="VL plan (improved A*)")
    ax.plot(*start, "go", ms=8, label="start")
    ax.plot(*goal, "r*", ms=12, label="goal")
    legend_outside(ax)
    ax.set_title(title)
    _save(plt, fig, path, 90)


def plot_check(grid: OccupancyGrid, check, path: Path) -> None:
    """``validate --draw``: the map, the planning map's inflation, the plan (if any), the start
    slots (blocked ones crossed) and the narrowest passage (a ``ScenarioCheck``)."""
    sc = check.scenario
    plt, fig, ax = map_axes(grid, 7)
    ox, oy = grid.origin_xy
    infl = grid.inflate(sc.leader.plan_inflation_m)
    ax.imshow(np.ma.masked_where(~(infl.blocked & ~grid.blocked), infl.blocked),
              origin="lower", cmap="Oranges", alpha=0.35, vmin=0, vmax=1.5,
              extent=(ox, ox + grid.width_m, oy, oy + grid.height_m))
    if check.plan is not None:
        wp = check.plan.waypoints
        ax.plot(wp[:, 0], wp[:, 1], "-", color="tab:red", lw=1.5, label="VL plan")
    r = sc.robot.body_radius_m
    for i, (x, y, _th) in enumerate(check.starts):
        bad = i in check.blocked
        ax.add_patch(plt.Circle((x, y), r, fill=False, color="red" if bad else "tab:green"))
        if bad:
            ax.plot(x, y, "rx", ms=8)
    if check.narrowest_at is not None:
        ax.add_patch(plt.Circle(check.narrowest_at, check.narrowest_m / 2, fill=False,
                                color="tab:purple", ls="--",
                                label=f"narrowest {check.narrowest_m:.2f} m"))
    ax.plot(*sc.start, "go", ms=5, label="start")
    ax.plot(*sc.goal, "r*", ms=12, label="goal")
    legend_outside(ax)
    errors = [f.what for f in check.findings if f.level == "error"]
    ax.set_title(f"{sc.name}: " + (f"FAILS ({', '.join(errors)})" if errors else "ok")
                 + f"; inflation {sc.leader.plan_inflation_m} m shaded", fontsize=9)
    _save(plt, fig, path, 90)


def velocities_figure(rec: Recording):
    """(pyplot, figure) of velocities.png: v, omega and the steering direction (as
    ``steering_series`` gives it) per UGV."""
    plt = pyplot()
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = rec.t_s
    steer = steering_series(rec.steer, rec.cmd)
    for i, style in enumerate(robot_styles(rec.n_agents)):
        axs[0].plot(t, rec.twists[:, i, 0], lw=0.8, label=f"a{i + 1}", **style)
        axs[1].plot(t, rec.twists[:, i, 1], lw=0.8, **style)
        axs[2].plot(t, steer[:, i], lw=0.8, **style)
    axs[0].plot(t, rec.vl_twist[:, 0], "k--", lw=0.8, label="VL")
    axs[1].plot(t, rec.vl_twist[:, 1], "k--", lw=0.8)
    axs[0].set_title("Linear velocity v", loc="left", fontsize=9)
    axs[0].set_ylabel("v [m/s]")
    axs[1].set_title("Angular velocity ω", loc="left", fontsize=9)
    axs[1].set_ylabel("ω [rad/s]")
    axs[2].set_title("Safety layer's steering direction (map frame, unwrapped; blank while "
                     "a UGV stands still)", loc="left", fontsize=9)
    axs[2].set_ylabel("steering [rad]")
    axs[2].set_xlabel("t [s]")
    legend_outside(axs[0], entries_per_column=12)
    fig.suptitle(f"{rec.scenario_name}: velocities and steering per UGV", fontsize=10)
    fig.tight_layout()
    return plt, fig


def plot_velocities(rec: Recording, path: Path) -> None:
    _save(*velocities_figure(rec), path, 110)


def plot_pose_errors(rec: Recording, path: Path) -> None:
    plt = pyplot()
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i, style in enumerate(robot_styles(rec.n_agents)):
        axs[0].plot(rec.t_s, rec.err[:, i, 0], lw=0.8, label=f"a{i + 1}", **style)
        axs[1].plot(rec.t_s, rec.err[:, i, 1], lw=0.8, **style)
    axs[0].set_title("e_x: along the VL's heading", loc="left", fontsize=9)
    axs[0].set_ylabel("e_x [m]")
    axs[1].set_title("e_y: across the VL's heading", loc="left", fontsize=9)
    axs[1].set_ylabel("e_y [m]")
    axs[1].set_xlabel("t [s]")
    legend_outside(axs[0], entries_per_column=10)
    fig.suptitle(f"{rec.scenario_name}: each UGV's formation-law error e = l* - l (its "
                 "tracking point to its reference, VL frame)", fontsize=10)
    fig.tight_layout()
    _save(plt, fig, path, 110)


def fault_windows(events: list[dict], t_end_s: float) -> list[tuple[str, float, float]]:
    """(label, start, end) of every fault the supervisor announced (an instant or a kill
    without end: end = start or the run's end)."""
    sup = [e for e in events if e.get("source") == "supervisor"]
    out = []
    for s in (e for e in sup if e["phase"] == "start"):
        end = next((e["t_s"] for e in sup if e["phase"] == "end" and e["target"] == s["target"]
                    and e["what"] == s["what"] and e["wall_s"] >= s["wall_s"]), None)
        if end is None:
            end = s["t_s"] if s["what"] == "reset" else t_end_s
        out.append((f"{s['what']} {s['target']}", float(s["t_s"]), float(end)))
    return out


def _finite(a) -> bool:
    return bool(np.isfinite(np.asarray(a, dtype=float)).any())


def metric_panels(series: dict[str, np.ndarray], n_ticks: int):
    """The panels of ``METRIC_PANELS`` that have data: (title, y label, [(label, curve)])."""
    out = []
    for title, ylabel, curves in METRIC_PANELS:
        drawn = []
        for key, label in curves:
            a = np.asarray(series.get(key, []), dtype=float)
            if a.ndim == 2 and len(a) == n_ticks and _finite(a):
                with warnings.catch_warnings():  # a tick where no UGV is known: nan
                    warnings.simplefilter("ignore", RuntimeWarning)
                    drawn += [(f"mean {label}", np.nanmean(a, axis=1)),
                              (f"max {label}", np.nanmax(a, axis=1))]
            elif a.shape == (n_ticks,) and _finite(a):
                drawn.append((label, a))
        if drawn:
            out.append((title, ylabel, drawn))
    return out


def _reference_lines(ax, title: str, marks: Marks, series: dict) -> None:
    """The thresholds, the body radius and the risk's saturation, on the panels they concern."""
    line = {"color": "tab:red", "ls": ":", "lw": 0.9}
    if title.startswith("Formation centroid") and marks.tau_c_m is not None:
        ax.axhline(marks.tau_c_m, label=f"stability limit τ_c = {marks.tau_c_m:g} m", **line)
    if title.startswith("Formation shape") and marks.tau_s_m is not None:
        ax.axhline(marks.tau_s_m, label=f"stability limit τ_s = {marks.tau_s_m:g} m", **line)
    if title.startswith("Smallest distances") and marks.body_radius_m is not None:
        r = marks.body_radius_m
        ax.axhline(2 * r, label=f"2 r = {2 * r:g} m: two bodies touch", **line)
        ax.axhline(r, label=f"r = {r:g} m: a body touches an obstacle",
                   **{**line, "ls": "--"})
    if title.startswith("Normalised collision risk"):
        rn = np.asarray(series["risk_n"], dtype=float)
        share = saturated_share(rn)
        if share is not None:
            ax.fill_between(series["t_s"], 0, 1, where=rn >= 1.0, color="tab:red", alpha=0.12,
                            lw=0, label=f"saturated at 1: {100 * share:.1f} % of ticks")


def plot_metric_series(t_s: np.ndarray, series: dict[str, np.ndarray], path: Path,
                       faults: list[tuple[str, float, float]] = (), marks: Marks = Marks(),
                       title: str | None = None) -> None:
    """metrics.png: one panel per entry of ``METRIC_PANELS`` with data, over ``t_s`` [s];
    the fault windows shaded on every panel."""
    plt = pyplot()
    t_s = np.asarray(t_s, dtype=float)
    series = {**series, "t_s": t_s}
    panels = metric_panels(series, len(t_s))
    fig, axs = plt.subplots(len(panels), 1, figsize=(8, 1.7 * len(panels) + 0.8), sharex=True,
                            squeeze=False)
    for ax, (name, ylabel, curves) in zip(axs[:, 0], panels, strict=True):
        for label, y in curves:
            ax.plot(t_s, y, lw=0.9, label=label)
        _reference_lines(ax, name, marks, series)
        ax.set_title(name, loc="left", fontsize=9)
        ax.set_ylabel(ylabel, fontsize=8)
        for _label, t0, t1 in faults:  # the fault windows, shaded, on every curve
            ax.axvspan(t0, max(t1, t0 + 0.1), color="tab:red", alpha=0.15, lw=0)
        legend_outside(ax)
    for label, t0, _t1 in faults:
        axs[0, 0].annotate(label, (t0, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                           color="tab:red", va="bottom")
    axs[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save(plt, fig, path, 110)


def write_plots(rec: Recording, grid: OccupancyGrid, series: dict[str, np.ndarray],
                out_dir: Path, scenario: Scenario | None = None) -> list[Path]:
    """The four figures into ``out_dir``; ``scenario`` adds its thresholds and body radius
    to metrics.png."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / n for n in ("trajectories.png", "velocities.png", "pose_errors.png",
                                    "metrics.png")]
    plot_trajectories(rec, grid, paths[0])
    plot_velocities(rec, paths[1])
    plot_pose_errors(rec, paths[2])
    t_end = float(rec.t_s[-1]) if rec.ticks else 0.0
    plot_metric_series(rec.t_s, series, paths[3], fault_windows(rec.events, t_end),
                       Marks.of(scenario), f"{rec.scenario_name}: formation metrics over time")
    return paths
