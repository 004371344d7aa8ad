"""Occupancy grids: the one map type every core shares, and its three sources.

Owns ``OccupancyGrid`` (a boolean grid with resolution and origin, world<->cell conversion,
inflation and distance fields) and the loaders for MovingAI ``.map`` files, ROS map_server
PGM+YAML pairs and the rectangles/circles/polygons of a scenario file.

Array convention (checked at the edges): ``blocked[row, col]``; row 0 is the *bottom* of the map
(smallest y), so the map frame is x right, y up, origin at the lower-left (REP-103). Cell
(col, row) covers ``[ox + col*res, ox + (col+1)*res) x [oy + row*res, oy + (row+1)*res)``.
MovingAI files put row 0 at the top; ``load_movingai_blocked`` returns the raw file orientation
for the planning benchmarks (``.scen`` cells are in that orientation) and
``OccupancyGrid.from_movingai`` flips it into the map frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy import ndimage


class MapError(ValueError):
    """A map file that cannot be read; the message names the file and the reason."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    blocked: np.ndarray
    resolution_m: float
    origin_xy: tuple[float, float] = (0.0, 0.0)
    source: str = field(default="", compare=False)
    # cells a ROS map marks unknown (map_server's -1); they are among the blocked ones for the
    # planner and the world, and no obstacle for a likelihood field (as AMCL treats them)
    unknown: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        b = np.asarray(self.blocked)
        if b.ndim != 2 or b.size == 0:
            raise MapError(f"{self.source or 'grid'}: blocked must be a non-empty 2-D array")
        if not (self.resolution_m > 0 and np.isfinite(self.resolution_m)):
            raise MapError(f"{self.source or 'grid'}: resolution_m must be > 0")
        b = np.ascontiguousarray(b, dtype=bool)
        b.setflags(write=False)
        object.__setattr__(self, "blocked", b)
        if self.unknown is not None:
            u = np.ascontiguousarray(self.unknown, dtype=bool)
            if u.shape != b.shape:
                raise MapError(f"{self.source or 'grid'}: unknown must have blocked's shape")
            u = u & b
            u.setflags(write=False)
            object.__setattr__(self, "unknown", u)
        object.__setattr__(self, "origin_xy", (float(self.origin_xy[0]), float(self.origin_xy[1])))

    @property
    def unknown_cells(self) -> int:
        return 0 if self.unknown is None else int(np.count_nonzero(self.unknown))

    def occupied(self) -> OccupancyGrid:
        """The grid of what is known to be an obstacle (blocked minus unknown): the input of a
        likelihood field. Itself when nothing is unknown."""
        if not self.unknown_cells:
            return self
        return OccupancyGrid(self.blocked & ~self.unknown, self.resolution_m, self.origin_xy,
                             source=f"{self.source}+occupied")

    # ----------------------------------------------------------------- geometry
    @property
    def rows(self) -> int:
        return int(self.blocked.shape[0])

    @property
    def cols(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def width_m(self) -> float:
        return self.cols * self.resolution_m

    @property
    def height_m(self) -> float:
        return self.rows * self.resolution_m

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) world points -> (..., 2) integer (col, row); may be out of bounds."""
        xy = np.asarray(xy, dtype=float)
        o = np.asarray(self.origin_xy)
        return np.floor((xy - o) / self.resolution_m).astype(np.int64)

    def cell_to_world(self, cr: np.ndarray) -> np.ndarray:
        """(..., 2) (col, row) cells -> (..., 2) world coordinates of the cell centres."""
        cr = np.asarray(cr, dtype=float)
        return np.asarray(self.origin_xy) + (cr + 0.5) * self.resolution_m

    def in_bounds(self, cr: np.ndarray) -> np.ndarray:
        cr = np.asarray(cr)
        return (cr[..., 0] >= 0) & (cr[..., 0] < self.cols) & (cr[..., 1] >= 0) & (
            cr[..., 1] < self.rows
        )

    def is_blocked_world(self, xy: np.ndarray) -> np.ndarray:
        """Occupancy at world points; anything outside the map counts as blocked."""
        cr = self.world_to_cell(xy)
        inside = self.in_bounds(cr)
        out = np.ones(cr.shape[:-1], dtype=bool)
        out[inside] = self.blocked[cr[inside][..., 1], cr[inside][..., 0]]
        return out

    # ------------------------------------------------------------ derived fields
    @cached_property
    def distance_m(self) -> np.ndarray:
        """Per cell: distance (m) from the cell centre to the nearest blocked cell centre.

        The map border counts as blocked (the grid is padded by one blocked cell), so the field
        is finite everywhere. Blocked cells hold 0.
        """
        padded = np.pad(~self.blocked, 1, constant_values=False)
        d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * self.resolution_m
        d.setflags(write=False)
        return d

    def distance_at(self, xy: np.ndarray) -> np.ndarray:
        """Nearest-cell lookup of ``distance_m`` at world points (0 outside the map)."""
        cr = self.world_to_cell(xy)
        inside = self.in_bounds(cr)
        out = np.zeros(cr.shape[:-1], dtype=float)
        sel = cr[inside]
        out[inside] = self.distance_m[sel[..., 1], sel[..., 0]]
        return out

    def inflate(self, radius_m: float) -> OccupancyGrid:
        """Every cell whose centre lies within ``radius_m`` of a blocked cell centre is blocked."""
        if radius_m <= 0:
            return self
        free_d = ndimage.distance_transform_edt(~self.blocked) * self.resolution_m
        return OccupancyGrid(free_d <= radius_m + 1e-9, self.resolution_m, self.origin_xy,
                             source=f"{self.source}+inflate({radius_m})")

    @cached_property
    def components(self) -> tuple[np.ndarray, int]:
        """8-connected obstacle components: (label array, count); label 0 is free space."""
        labels, n = ndimage.label(self.blocked, structure=np.ones((3, 3), dtype=int))
        return labels, int(n)

    # ------------------------------------------------------------------ loaders
    @classmethod
    def from_movingai(cls, path: str | Path, cell_m: float = 1.0,
                      max_cells: int = 16_000_000) -> OccupancyGrid:
        raw = load_movingai_blocked(path, max_cells)
        return cls(raw[::-1].copy(), cell_m, (0.0, 0.0), source=str(path))

    @classmethod
    def from_shapes(
        cls,
        width_m: float,
        height_m: float,
        resolution_m: float,
        rects: list[tuple[float, float, float, float]] = (),
        circles: list[tuple[float, float, float]] = (),
        polygons: list[list[tuple[float, float]]] = (),
        border_m: float = 0.0,
        source: str = "shapes",
    ) -> OccupancyGrid:
        """Rasterise shapes: a cell is blocked when its centre lies inside any shape."""
        cols = int(round(width_m / resolution_m))
        rows = int(round(height_m / resolution_m))
        if cols <= 0 or rows <= 0:
            raise MapError(f"{source}: map size must be positive")
        xs = (np.arange(cols) + 0.5) * resolution_m
        ys = (np.arange(rows) + 0.5) * resolution_m
        X, Y = np.meshgrid(xs, ys)  # [row, col]
        b = np.zeros((rows, cols), dtype=bool)
        for x0, y0, x1, y1 in rects:
            b |= (X >= min(x0, x1)) & (X <= max(x0, x1)) & (Y >= min(y0, y1)) & (Y <= max(y0, y1))
        for cx, cy, r in circles:
            b |= (X - cx) ** 2 + (Y - cy) ** 2 <= r * r
        for poly in polygons:
            b |= _points_in_polygon(X, Y, np.asarray(poly, dtype=float))
        if border_m > 0:
            b |= (X < border_m) | (X > width_m - border_m)
            b |= (Y < border_m) | (Y > height_m - border_m)
        return cls(b, resolution_m, (0.0, 0.0), source=source)


def _points_in_polygon(X: np.ndarray, Y: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule, vectorised over the grid, one pass per polygon edge."""
    inside = np.zeros(X.shape, dtype=bool)
    n = len(poly)
    for i in range(n):
        (xa, ya), (xb, yb) = poly[i], poly[(i + 1) % n]
        crosses = (ya > Y) != (yb > Y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = xa + (Y - ya) * (xb - xa) / (yb - ya)
        inside ^= crosses & (X < xint)
    return inside


def _text_lines(p: Path, what: str) -> list[str]:
    """The lines of a text file, or a one-line ``MapError`` naming it."""
    try:
        return p.read_text().splitlines()
    except OSError as exc:
        raise MapError(f"{p}: cannot read ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise MapError(f"{p}: not {what} (not UTF-8)") from exc


def load_movingai_blocked(path: str | Path, max_cells: int = 16_000_000) -> np.ndarray:
    """Raw MovingAI grid, file orientation: ``blocked[y, x]`` with row 0 the file's top line."""
    p = Path(path)
    lines = _text_lines(p, "a MovingAI text map")
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0]] = parts[1]
        i += 1
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError) as exc:
        raise MapError(f"{p}: MovingAI header needs 'height' and 'width'") from exc
    if not (0 < h * w <= max_cells and h > 0):
        raise MapError(f"{p}: {w} x {h} cells: must be positive and at most {max_cells} "
                       "(map.max_cells)")
    grid = lines[i + 1 : i + 1 + h]
    if len(grid) != h or any(len(r) < w for r in grid):
        raise MapError(f"{p}: expected {h} rows of {w} characters after 'map'")
    chars = np.array([list(r[:w]) for r in grid])
    return ~np.isin(chars, [".", "G", "S"])


def load_movingai_scen(path: str | Path) -> list[dict]:
    """Rows of a ``.scen`` file: map, width, height, start (x, y), goal (x, y), optimal length."""
    p = Path(path)
    lines = _text_lines(p, "a MovingAI .scen text file")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) < 9:
            continue
        try:
            rows.append({
                "bucket": int(f[0]), "map": f[1], "width": int(f[2]), "height": int(f[3]),
                "start": (int(f[4]), int(f[5])), "goal": (int(f[6]), int(f[7])),
                "optimal_length": float(f[8]),
            })
        except ValueError as exc:
            raise MapError(f"{p}:{n}: expected 'bucket map width height start_x start_y goal_x "
                           f"goal_y optimal_length', got {line.strip()!r}") from exc
    return rows


def read_image(path: Path, max_cells: int) -> np.ndarray:
    """A map image (PGM, PNG or any format Pillow reads) as grey levels 0..255 (float), rows
    top first; ``MapError`` for anything that is not a readable image or exceeds ``max_cells``
    pixels (checked on the header, before the pixels are decoded)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            w, h = im.size
            if w * h > max_cells:
                raise MapError(f"{path}: {w} x {h} pixels is over the limit of {max_cells} "
                               "cells (map.max_cells)")
            if w * h == 0:
                raise MapError(f"{path}: an image with no pixels")
            mode = im.mode
            arr = np.asarray(im.convert("I") if mode.startswith("I;16") else im.convert("L"))
    except UnidentifiedImageError as exc:
        raise MapError(f"{path}: not an image Pillow can read") from exc
    except FileNotFoundError as exc:
        raise MapError(f"{path}: cannot read image (file not found)") from exc
    except (OSError, ValueError, SyntaxError) as exc:  # truncated or corrupt pixel data
        raise MapError(f"{path}: cannot read image ({exc})") from exc
    scale = 255.0 / 65535.0 if mode.startswith("I;16") else 1.0
    return arr.astype(float) * scale


def load_ros_map(path: str | Path, max_cells: int = 16_000_000) -> OccupancyGrid:
    """ROS map_server YAML + image, in its ``mode`` (trinary, scale or raw; ``_occupancy``).
    Unknown cells are blocked for the planner and the world, and marked ``unknown``.

    The origin's yaw must be 0 (map_server's maps are axis-aligned; a rotated origin is refused
    rather than silently ignored).
    """
    import yaml  # map_server's metadata is YAML; PyYAML is only needed for this loader

    p = Path(path)
    try:
        meta = yaml.safe_load(p.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise MapError(f"{p}: cannot read map YAML ({exc})") from exc
    if not isinstance(meta, dict):
        raise MapError(f"{p}: not a map_server YAML (a mapping of image, resolution, origin)")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapError(f"{p}: field '{key}' is missing")
    origin = list(meta["origin"]) + [0.0] * 3
    if abs(float(origin[2])) > 1e-9:
        raise MapError(f"{p}: field 'origin': a yaw of {origin[2]} is not supported (only 0)")
    try:
        res = float(meta["resolution"])
        ox, oy = float(origin[0]), float(origin[1])
    except (TypeError, ValueError) as exc:
        raise MapError(f"{p}: fields 'resolution' and 'origin' must be numbers") from exc
    if not (math.isfinite(res) and res > 0 and math.isfinite(ox) and math.isfinite(oy)):
        raise MapError(f"{p}: field 'resolution' must be > 0 and 'origin' finite")
    img = read_image((p.parent / str(meta["image"])).resolve(), max_cells)
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(f"{p}: field 'mode': {mode!r} is not one of trinary, scale, raw")
    blocked, unknown = _occupancy(img, meta, mode, p)
    return OccupancyGrid(blocked[::-1].copy(), res, (ox, oy), source=str(p),
                         unknown=unknown[::-1].copy())


def _occupancy(img: np.ndarray, meta: dict, mode: str, p: Path) -> tuple[np.ndarray, np.ndarray]:
    """(blocked, unknown) from the grey levels as map_server reads them: ``trinary`` and
    ``scale`` turn the pixel into an occupancy p (negate applies) and call it free below
    ``free_thresh``, occupied above ``occupied_thresh`` and, between, unknown (``trinary``) or
    partly occupied (``scale``: blocked here, for the planner and the world, but known);
    ``raw`` takes the value as the occupancy in percent (0 free, 100 occupied, 255 unknown)."""
    try:
        free_t = float(meta.get("free_thresh", 0.196))
        occ_t = float(meta.get("occupied_thresh", 0.65))
    except (TypeError, ValueError):
        raise MapError(f"{p}: fields 'free_thresh' and 'occupied_thresh' must be numbers") from None
    if mode == "raw":
        unknown = img >= 254.5
        return (img >= occ_t * 100.0) | unknown, unknown
    occ = img / 255.0 if int(meta.get("negate", 0)) else (255.0 - img) / 255.0
    free = occ < free_t
    unknown = ~free & (occ <= occ_t) if mode == "trinary" else np.zeros_like(free)
    return ~free, unknown


def grid_from_config(cfg, base_dir: str | Path = ".") -> OccupancyGrid:
    """Build the grid a scenario's ``[map]`` table describes (``cfg`` is a ``MapConfig``)."""
    base = Path(base_dir)
    if cfg.source == "shapes":
        return OccupancyGrid.from_shapes(cfg.width_m, cfg.height_m, cfg.resolution_m, cfg.rects,
                                         cfg.circles, cfg.polygons, cfg.border_m)
    path = Path(cfg.path)
    if not path.is_absolute():
        path = base / path
    if cfg.source == "ros":
        return load_ros_map(path, cfg.max_cells)
    return OccupancyGrid.from_movingai(path, cfg.cell_m, cfg.max_cells)
