"""How the run's figures look, shared by the plots (``plots.py``) and the animation
(``animate.py``): the file-only matplotlib backend, the map drawn in map coordinates, one colour
per robot that stays distinct for a large fleet, legends outside the map, and the steering
direction as a continuous curve (unwrapped, blank where it is undefined).
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.maps import OccupancyGrid

LINESTYLES = ("-", "--", ":", "-.")


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only; never needs a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _shade_major(cmap_name: str, group: int) -> list[tuple[float, ...]]:
    """A qualitative colormap's colours, darkest shade of every hue first: tab20's blue, orange,
    green, ... then their lighter shades, so that neighbouring robots differ in hue."""
    from matplotlib import colormaps

    colours = list(colormaps[cmap_name].colors)
    return [colours[i + s] for s in range(group) for i in range(0, len(colours), group)]


def robot_palette() -> list[tuple[float, ...]]:
    """60 distinct colours: tab20 (its first 10 are tab10, matplotlib's default cycle), then
    tab20b and tab20c, each hue's darkest shade first."""
    out: list[tuple[float, ...]] = []
    for name, group in (("tab20", 2), ("tab20b", 4), ("tab20c", 4)):
        out += [c for c in _shade_major(name, group) if c not in out]
    return out


def robot_styles(n_robots: int) -> list[dict]:
    """A matplotlib style (``color``, ``ls``) per robot: a colour of its own up to 60 robots;
    past that the colours repeat with another line style."""
    palette = robot_palette()
    return [{"color": palette[i % len(palette)],
             "ls": LINESTYLES[(i // len(palette)) % len(LINESTYLES)]} for i in range(n_robots)]


def map_axes(grid: OccupancyGrid, width_in: float):
    """(pyplot, figure, axes) with the occupancy grid drawn in map coordinates [m]."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(width_in, width_in * grid.height_m / max(grid.width_m, 1e-9)))
    draw_map(ax, grid)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    return plt, fig, ax


def draw_map(ax, grid: OccupancyGrid) -> None:
    ox, oy = grid.origin_xy
    ax.imshow(grid.blocked, origin="lower", cmap="Greys", alpha=0.8,
              extent=(ox, ox + grid.width_m, oy, oy + grid.height_m))


def legend_outside(ax, entries_per_column: int = 20, **kw):
    """The axes' legend to the right of them, outside the drawing, in as many columns as
    ``entries_per_column`` asks; the figure should then be saved with ``bbox_inches="tight"``."""
    n = len(ax.get_legend_handles_labels()[0])
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=7, ncol=max(1, -(-n // entries_per_column)), **kw)


def unwrap_nan(angles_rad: np.ndarray, axis: int = 0) -> np.ndarray:
    """``np.unwrap`` along ``axis`` over the finite samples only: no step between two finite
    samples exceeds pi; nan samples stay nan (and do not break the unwrapping)."""
    a = np.moveaxis(np.array(angles_rad, dtype=float), axis, 0)
    flat = a.reshape(a.shape[0], -1)
    for j in range(flat.shape[1]):
        ok = np.isfinite(flat[:, j])
        if ok.any():
            flat[ok, j] = np.unwrap(flat[ok, j])
    return np.moveaxis(flat.reshape(a.shape), 0, axis)


def steering_series(steer_rad: np.ndarray, cmd: np.ndarray, still_mps: float = 0.01,
                    still_radps: float = 0.01) -> np.ndarray:
    """(T, N) steering directions [rad, map frame] as plotted: blank (nan) where the robot is
    commanded to stand still (|v| <= ``still_mps`` and |omega| <= ``still_radps``: the
    direction of a zero motion is undefined and flips by pi on noise), then unwrapped."""
    steer = np.array(steer_rad, dtype=float)
    cmd = np.asarray(cmd, dtype=float)
    if cmd.shape == steer.shape + (2,):
        still = (np.abs(cmd[..., 0]) <= still_mps) & (np.abs(cmd[..., 1]) <= still_radps)
        steer[still] = np.nan
    return unwrap_nan(steer, axis=0)
