"""The animation of a run as a GIF (``dfcoa-net simulate --gif``, ``RunResult.gif``), for a
reader without Foxglove: the map, the virtual leader's plan and pose, the formation's slots,
and each UGV's body (a circle of its radius, a line to the rim for its heading) and trail.

Owns the choice of frames (the recording sampled at ``GifOptions.fps`` frames per simulated
second, at most ``max_frames``), the view (the part of the map the run used), the drawing of a
frame (matplotlib's Agg canvas, the static map drawn once and the moving parts blitted over it)
and the encoding (Pillow, one palette for every frame taken from the last, fullest frame; the
file written atomically with ``files.write_atomic``). No command-line work: progress goes to a
callback.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.files import write_atomic
from dfcoa_net.rundir.plotstyle import draw_map, robot_styles


@dataclass(frozen=True)
class GifOptions:
    """How a run is animated. ``fps``: frames per simulated second (at most one per tick);
    ``speed``: playback speed over simulated time (2: a 90 s run plays in 45 s); ``width_px``:
    the GIF's width (its height follows the view); ``trail_s``: how much of each trail is
    drawn (None: all of it); ``margin_m``: room around what the run used; ``max_frames``: a
    cap (a longer run gets fewer frames per second); ``hold_end_s``: how long the last frame
    stays before the GIF loops."""

    fps: float = 5.0
    speed: float = 4.0
    width_px: int = 600
    trail_s: float | None = None
    margin_m: float = 2.0
    max_frames: int = 500
    hold_end_s: float = 2.0

    def __post_init__(self) -> None:
        if not (self.fps > 0 and self.speed > 0 and self.margin_m >= 0 and self.max_frames >= 2
                and self.hold_end_s >= 0):
            raise ValueError("GifOptions: fps and speed must be > 0, margin_m and hold_end_s "
                             ">= 0, max_frames >= 2")
        if not 160 <= self.width_px <= 2000:
            raise ValueError(f"GifOptions: width_px must be in 160..2000, got {self.width_px}")
        if self.trail_s is not None and self.trail_s <= 0:
            raise ValueError("GifOptions: trail_s must be > 0 (or None: the whole trail)")


@dataclass(frozen=True)
class GifInfo:
    """What was written: the frame count, the size in pixels, the file's size, the
    playing time and the ticks drawn."""

    path: Path
    frames: int
    width_px: int
    height_px: int
    bytes: int
    duration_s: float
    ticks: np.ndarray


def frame_ticks(n_ticks: int, dt_s: float, fps: float, max_frames: int) -> np.ndarray:
    """The ticks drawn: every ``step``-th (``step`` ticks = 1/fps s, at least 1, more if the
    run would give over ``max_frames``) and always the last."""
    step = max(1, round(1.0 / (fps * dt_s)), math.ceil(n_ticks / max_frames))
    ticks = np.arange(0, n_ticks, step)
    return ticks if ticks[-1] == n_ticks - 1 else np.append(ticks, n_ticks - 1)


def frame_duration_ms(step_ticks: int, dt_s: float, speed: float) -> int:
    """One frame's display time: its simulated time over ``speed``, in the GIF's 10 ms units,
    at least 20 ms (viewers slow shorter frames down to 100 ms)."""
    return max(20, 10 * round(100.0 * step_ticks * dt_s / speed))


def view_box(rec: Recording, grid: OccupancyGrid, margin_m: float) -> tuple[float, ...]:
    """(x0, x1, y0, y1) [m]: every pose, the plan and the goal, with a margin, within the map;
    no taller than wide (a tall view is widened)."""
    xy = np.concatenate([rec.poses[..., :2].reshape(-1, 2), rec.vl_pose[:, :2],
                         rec.plan_waypoints[:, :2], np.reshape(rec.goal, (1, 2))])
    xy = xy[np.isfinite(xy).all(axis=1)]
    ox, oy = grid.origin_xy
    x0, y0 = np.maximum(xy.min(axis=0) - margin_m, (ox, oy))
    x1, y1 = np.minimum(xy.max(axis=0) + margin_m, (ox + grid.width_m, oy + grid.height_m))
    if y1 - y0 > x1 - x0:
        cx, half = (x0 + x1) / 2, (y1 - y0) / 2
        x0, x1 = cx - half, cx + half
    return float(x0), float(x1), float(y0), float(y1)


class _Frames:
    """The figure and its moving parts; ``draw(k)`` gives tick k's frame as RGB pixels."""

    def __init__(self, rec: Recording, grid: OccupancyGrid, body_radius_m: float,
                 options: GifOptions):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle, Polygon

        self.rec, self.r, self.opt = rec, body_radius_m, options
        x0, x1, y0, y1 = view_box(rec, grid, options.margin_m)
        left, right, bottom, top = 40, 8, 30, 36  # room for the labels, title, legend [px]
        w = options.width_px
        ax_w = w - left - right
        ax_h = max(80, round(ax_w * (y1 - y0) / (x1 - x0)))
        h = ax_h + bottom + top
        self.size = (w, h)
        dpi = 100
        self.fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((left / w, bottom / h, ax_w / w, ax_h / h))
        cy, half_h = (y0 + y1) / 2, (x1 - x0) * ax_h / ax_w / 2  # one scale on both axes
        draw_map(ax, grid)
        ax.set_xlim(x0, x1)
        ax.set_ylim(cy - half_h, cy + half_h)
        ax.set_aspect("auto")
        ax.tick_params(labelsize=6, length=2, pad=1)
        ax.set_xlabel("x [m]", fontsize=6, labelpad=1)
        ax.set_ylabel("y [m]", fontsize=6, labelpad=1)
        wp = rec.plan_waypoints
        ax.plot(wp[:, 0], wp[:, 1], "--", color="tab:gray", lw=1.0)
        ax.plot(*rec.goal, "r*", ms=9)
        styles = robot_styles(rec.n_agents)
        self.colours = [s["color"] for s in styles]
        self.trails = [ax.plot([], [], lw=0.9, animated=True, **s)[0] for s in styles]
        self.vl_trail = ax.plot([], [], color="k", lw=1.0, animated=True)[0]
        self.vl = ax.add_patch(Polygon(np.zeros((3, 2)), closed=True, color="k", animated=True))
        self.slots = ax.scatter([], [], s=14, marker="x", linewidths=0.9, animated=True)
        self.bodies = [ax.add_patch(Circle((0, 0), body_radius_m, facecolor=c, alpha=0.75,
                                           edgecolor="k", lw=0.4, animated=True))
                       for c in self.colours]
        self.headings = ax.add_collection(LineCollection([], colors="k", linewidths=0.8,
                                                         animated=True))
        self.hits = ax.scatter([], [], s=30, marker="x", color="red", linewidths=1.2,
                               animated=True)
        self.title = ax.text(0.0, 1.0 + 4 / ax_h, "", transform=ax.transAxes, fontsize=8,
                             va="bottom", animated=True)
        key = [Line2D([], [], ls="--", color="tab:gray", lw=1.0, label="VL plan"),
               Line2D([], [], color="k", lw=1.0, marker=">", ms=5, label="VL"),
               Line2D([], [], ls="", marker="x", color="0.3", label="slots"),
               Line2D([], [], ls="", marker="o", mfc="tab:blue", mec="k", label="UGVs"),
               Line2D([], [], ls="", marker="*", color="red", ms=7, label="goal")]
        if rec.collisions:
            key.append(Line2D([], [], ls="", marker="x", color="red", label="collision"))
        ax.legend(handles=key, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=len(key),
                  fontsize=6, frameon=False, borderaxespad=0.2, handlelength=1.5,
                  columnspacing=0.8)
        self.ax = ax
        self.slot_xy = self._slots_world()
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _slots_world(self) -> np.ndarray:
        """(T, N, 2) where each UGV is asked to be: the VL pose plus its rotated slot."""
        vl, slots = self.rec.vl_pose, np.asarray(self.rec.slots(), dtype=float)
        if slots.ndim == 2:
            slots = np.broadcast_to(slots, (len(vl),) + slots.shape)
        c, s = np.cos(vl[:, 2])[:, None], np.sin(vl[:, 2])[:, None]
        return np.stack([vl[:, 0, None] + c * slots[..., 0] - s * slots[..., 1],
                         vl[:, 1, None] + s * slots[..., 0] + c * slots[..., 1]], axis=-1)

    def draw(self, k: int) -> np.ndarray:
        rec, r = self.rec, self.r
        lo = 0 if self.opt.trail_s is None else max(0, k - round(self.opt.trail_s / rec.dt_s))
        for i, line in enumerate(self.trails):
            line.set_data(rec.poses[lo:k + 1, i, 0], rec.poses[lo:k + 1, i, 1])
        self.vl_trail.set_data(rec.vl_pose[lo:k + 1, 0], rec.vl_pose[lo:k + 1, 1])
        x, y, th = rec.vl_pose[k]
        tri = np.array([[1.6, 0.0], [-0.8, 0.8], [-0.8, -0.8]]) * r
        c, s = math.cos(th), math.sin(th)
        self.vl.set_xy(np.array([x, y]) + tri @ np.array([[c, s], [-s, c]]))
        self.slots.set_offsets(self.slot_xy[k])
        self.slots.set_color(self.colours)
        pose, alive = rec.poses[k], np.asarray(rec.alive[k], dtype=bool)
        segments = []
        for i, body in enumerate(self.bodies):
            ok = bool(np.isfinite(pose[i]).all())
            body.set_visible(ok)
            if ok:
                body.set_center(pose[i, :2])
                body.set_alpha(0.75 if alive[i] else 0.2)
                segments.append([pose[i, :2], pose[i, :2] + r * np.array(
                    [math.cos(pose[i, 2]), math.sin(pose[i, 2])])])
        self.headings.set_segments(segments)
        hit = [rec.poses[t, i, :2] for t, i, _kind in rec.collisions if t <= k]
        self.hits.set_offsets(np.reshape(hit, (-1, 2)))
        self.title.set_text(f"{rec.scenario_name}: {rec.n_agents} UGVs   "
                            f"t = {rec.t_s[k]:5.1f} s")
        self.canvas.restore_region(self.background)
        for artist in (*self.trails, self.vl_trail, self.slots, *self.bodies, self.headings,
                       self.vl, self.hits, self.title):
            self.fig.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def render_gif(rec: Recording, grid: OccupancyGrid, path: Path, body_radius_m: float,
               options: GifOptions | None = None,
               progress: Callable[[int, int], None] | None = None) -> GifInfo:
    """Animate ``rec`` on ``grid`` into the GIF ``path`` (written atomically; nothing is left
    behind if this fails); ``progress(done, total)`` is called after every frame."""
    from PIL import Image

    opt = options or GifOptions()
    if rec.ticks == 0:
        raise ValueError("render_gif: the recording has no tick")
    ticks = frame_ticks(rec.ticks, rec.dt_s, opt.fps, opt.max_frames)
    frames = _Frames(rec, grid, body_radius_m, opt)
    # the last frame holds every colour (all trails, every collision): the shared palette
    palette = Image.fromarray(frames.draw(int(ticks[-1]))).quantize(
        colors=128, method=Image.Quantize.MEDIANCUT)
    images = []
    for n, k in enumerate(ticks):
        images.append(Image.fromarray(frames.draw(int(k))).quantize(
            palette=palette, dither=Image.Dither.NONE))
        if progress is not None:
            progress(n + 1, len(ticks))
    steps = np.diff(np.append(ticks, ticks[-1] + 1))
    durations = [frame_duration_ms(int(s), rec.dt_s, opt.speed) for s in steps]
    durations[-1] = max(durations[-1], round(1000 * opt.hold_end_s))
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                   duration=durations, loop=0, optimize=False, disposal=1)
    data = buf.getvalue()
    write_atomic(Path(path), data)
    return GifInfo(Path(path), len(images), *frames.size, len(data), sum(durations) / 1000.0,
                   ticks)
