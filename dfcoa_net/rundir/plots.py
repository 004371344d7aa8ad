"""The run's figures (paper Fig. 11-15 / 16-20) drawn from a Recording and its metric series.

- ``trajectories.png``: the map, the VL's planned path and driven path, each UGV's trajectory
  (Fig. 11 / 16);
- ``velocities.png``: linear and angular velocity and the safety layer's steering per UGV
  (Fig. 12-13 / 17-18);
- ``pose_errors.png``: e_x, e_y per UGV (Fig. 14 / 19);
- ``metrics.png``: E_c, E_s, FStE, E_v, normalised risk, minimum distance over time (Fig. 15 / 20).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.recording import Recording


def _plt():
    import matplotlib

    matplotlib.use("Agg")  # files only; never needs a display
    import matplotlib.pyplot as plt

    return plt


def _map_axes(grid: OccupancyGrid, width_in: float):
    """A figure with the occupancy grid drawn in map coordinates."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(width_in, width_in * grid.height_m / max(grid.width_m, 1e-9)))
    ox, oy = grid.origin_xy
    ax.imshow(grid.blocked, origin="lower", cmap="Greys", alpha=0.8,
              extent=(ox, ox + grid.width_m, oy, oy + grid.height_m))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    return plt, fig, ax


def plot_trajectories(rec: Recording, grid: OccupancyGrid, path: Path) -> None:
    plt, fig, ax = _map_axes(grid, 7)
    wp = rec.plan_waypoints
    ax.plot(wp[:, 0], wp[:, 1], "--", color="tab:gray", lw=1.2, label="VL plan (improved A*)")
    ax.plot(rec.vl_pose[:, 0], rec.vl_pose[:, 1], color="k", lw=1.5, label="VL")
    for i in range(rec.n_agents):
        p = rec.poses[:, i]
        ax.plot(p[:, 0], p[:, 1], lw=1.0, label=f"a{i + 1}")
        ax.plot(*p[0, :2], "o", ms=4, color=ax.lines[-1].get_color())
    ax.plot(*rec.goal, "r*", ms=12, label="goal")
    for tick, i, _kind in rec.collisions:
        ax.plot(*rec.poses[tick, i, :2], "rx", ms=8)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(f"{rec.scenario_name}: {rec.n_agents} UGVs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scenario(grid: OccupancyGrid, waypoints: np.ndarray, start, goal, title: str,
                  path: Path) -> None:
    """The map with the leader's planned path (the README's scenario figures)."""
    plt, fig, ax = _map_axes(grid, 6)
    ax.plot(waypoints[:, 0], waypoints[:, 1], "-", color="tab:red", lw=1.5,
            label="VL plan (improved A*)")
    ax.plot(*start, "go", ms=8, label="start")
    ax.plot(*goal, "r*", ms=12, label="goal")
    ax.legend(loc="best", fontsize=7)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_check(grid: OccupancyGrid, check, path: Path) -> None:
    """``validate --draw``: the map, the planning map's inflation, the plan (if any), the start
    slots (blocked ones crossed) and the narrowest passage (a ``ScenarioCheck``)."""
    sc = check.scenario
    plt, fig, ax = _map_axes(grid, 7)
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
    ax.legend(loc="best", fontsize=7)
    errors = [f.what for f in check.findings if f.level == "error"]
    ax.set_title(f"{sc.name}: " + (f"FAILS ({', '.join(errors)})" if errors else "ok")
                 + f"; inflation {sc.leader.plan_inflation_m} m shaded", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_velocities(rec: Recording, path: Path) -> None:
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = rec.t_s
    for i in range(rec.n_agents):
        axs[0].plot(t, rec.twists[:, i, 0], lw=0.8, label=f"a{i + 1}")
        axs[1].plot(t, rec.twists[:, i, 1], lw=0.8)
        axs[2].plot(t, rec.steer[:, i], lw=0.8)
    axs[0].plot(t, rec.vl_twist[:, 0], "k--", lw=0.8, label="VL")
    axs[1].plot(t, rec.vl_twist[:, 1], "k--", lw=0.8)
    axs[0].set_ylabel("v [m/s]")
    axs[1].set_ylabel("omega [rad/s]")
    axs[2].set_ylabel("steering [rad]")
    axs[2].set_xlabel("t [s]")
    axs[0].legend(fontsize=7, ncol=min(rec.n_agents + 1, 6))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_pose_errors(rec: Recording, path: Path) -> None:
    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for i in range(rec.n_agents):
        axs[0].plot(rec.t_s, rec.err[:, i, 0], lw=0.8, label=f"a{i + 1}")
        axs[1].plot(rec.t_s, rec.err[:, i, 1], lw=0.8)
    axs[0].set_ylabel("e_x [m]")
    axs[1].set_ylabel("e_y [m]")
    axs[1].set_xlabel("t [s]")
    axs[0].legend(fontsize=7, ncol=min(rec.n_agents, 6))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def plot_metric_series(t_s: np.ndarray, series: dict[str, np.ndarray], path: Path,
                       faults: list[tuple[str, float, float]] = ()) -> None:
    plt = _plt()
    names = [k for k in series if np.asarray(series[k]).shape == np.asarray(t_s).shape]
    fig, axs = plt.subplots(len(names), 1, figsize=(8, 1.6 * len(names) + 1), sharex=True,
                            squeeze=False)
    for ax, name in zip(axs[:, 0], names, strict=True):
        ax.plot(t_s, series[name], lw=0.9)
        ax.set_ylabel(name, fontsize=8)
        for _label, t0, t1 in faults:  # the fault windows, shaded, on every curve
            ax.axvspan(t0, max(t1, t0 + 0.1), color="tab:red", alpha=0.15, lw=0)
    for label, t0, _t1 in faults:
        axs[0, 0].annotate(label, (t0, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                           color="tab:red", va="bottom")
    axs[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_plots(rec: Recording, grid: OccupancyGrid, series: dict[str, np.ndarray],
                out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / n for n in ("trajectories.png", "velocities.png", "pose_errors.png",
                                    "metrics.png")]
    plot_trajectories(rec, grid, paths[0])
    plot_velocities(rec, paths[1])
    plot_pose_errors(rec, paths[2])
    t_end = float(rec.t_s[-1]) if rec.ticks else 0.0
    plot_metric_series(rec.t_s, series, paths[3], fault_windows(rec.events, t_end))
    return paths
