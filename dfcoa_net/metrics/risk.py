"""Safety geometry for the metrics: obstacle distances, clearance and collision risk.

Owns the distance part of docs/design.md section 7 and paper Eq. (11): the distance from a UGV
centre to each obstacle component of an ``OccupancyGrid``, the minimum obstacle clearance,
inter-vehicle centre distances and the normalised collision risk R_n. ``dfcoa_net.metrics`` builds
the formation figures on top of this; both are pure functions of recorded arrays (no I/O).

Distance to an obstacle means distance from the UGV centre to the nearest point of a blocked
cell's *square* (its boundary), not to the cell centre, so figures do not shift by half a cell
with the map resolution. An obstacle is an 8-connected component of blocked cells
(``OccupancyGrid.components``). Only cells on a component's boundary can be nearest to a point
in free space, so the index holds boundary cells only, grouped by component with a bounding box
each. Per-component KD-trees are built only for components whose box comes within sensing range
of the trajectories, so maps with hundreds of components stay cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from dfcoa_net.maps import OccupancyGrid


def _box_distance_m(points_xy: np.ndarray, centres_xy: np.ndarray, half_m: float) -> np.ndarray:
    """Distance from points to axis-aligned squares of half side ``half_m`` (0 inside)."""
    gap = np.maximum(np.abs(points_xy - centres_xy) - half_m, 0.0)
    return np.hypot(gap[..., 0], gap[..., 1])


def _refine_min(tree, centres_xy, pts, rows, radii, half_m, best) -> None:
    """Lower ``best[rows]`` to the nearest square among centres within ``radii`` of each row."""
    cand = tree.query_ball_point(pts[rows], radii)
    counts = np.fromiter((len(c) for c in cand), dtype=np.int64, count=len(rows))
    cells = np.concatenate([np.asarray(c, dtype=np.int64) for c in cand])
    owner = np.repeat(rows, counts)
    np.minimum.at(best, owner, _box_distance_m(pts[owner], centres_xy[cells], half_m))


def _nearest_box_m(tree: cKDTree, centres_xy: np.ndarray, pts: np.ndarray, half_m: float,
                   k: int = 8) -> np.ndarray:
    """(K,) exact distance from each point to the nearest of the squares centred at centres_xy.

    Checks the k nearest centres; a square further down the list is at least its centre
    distance minus half_m*sqrt2 away, so rows where that bound does not clear the best found
    are settled by a ball query (rare: far from large obstacles).
    """
    k = min(k, len(centres_xy))
    d_centre, idx = tree.query(pts, k=k)
    d_centre, idx = d_centre.reshape(len(pts), k), idx.reshape(len(pts), k)
    best = _box_distance_m(pts[:, None], centres_xy[idx], half_m).min(axis=1)
    if k < len(centres_xy):
        unsure = np.flatnonzero(d_centre[:, -1] - math.sqrt(2) * half_m < best)
        if unsure.size:
            _refine_min(tree, centres_xy, pts, unsure, best[unsure] + math.sqrt(2) * half_m,
                        half_m, best)
    return best


@dataclass(frozen=True, eq=False)
class ObstacleIndex:
    """Boundary cells of a grid's obstacle components, grouped by component label.

    ``centres_xy`` (M, 2) and ``labels`` (M,) are sorted by label; component c (0-based) owns
    rows ``spans[c, 0]:spans[c, 1]`` and lies inside the box ``box_lo[c]``..``box_hi[c]``.
    ``tree`` indexes all boundary cells (for clearance).
    """

    grid: OccupancyGrid
    centres_xy: np.ndarray
    labels: np.ndarray
    spans: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    tree: cKDTree | None

    @property
    def half_cell_m(self) -> float:
        return 0.5 * self.grid.resolution_m

    @classmethod
    def from_grid(cls, grid: OccupancyGrid) -> ObstacleIndex:
        # A blocked cell with no free 4-neighbour is never the nearest cell to a free point: the
        # nearest point lies on an edge shared with a free cell. Outside the map counts as blocked.
        cross = ndimage.generate_binary_structure(2, 1)
        interior = ndimage.binary_erosion(grid.blocked, structure=cross, border_value=1)
        rows, cols = np.nonzero(grid.blocked & ~interior)
        labels = grid.components[0][rows, cols]
        order = np.argsort(labels, kind="stable")
        centres = grid.cell_to_world(np.stack([cols, rows], axis=-1)).reshape(-1, 2)[order]
        labels = labels[order]
        if not len(labels):  # nothing blocked
            none = np.zeros((0, 2))
            return cls(grid, none, labels, np.zeros((0, 2), np.int64), none, none, None)
        starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
        spans = np.stack([starts, np.r_[starts[1:], len(labels)]], axis=-1)
        h = 0.5 * grid.resolution_m
        lo = np.minimum.reduceat(centres, starts) - h
        hi = np.maximum.reduceat(centres, starts) + h
        return cls(grid, centres, labels, spans, lo, hi, cKDTree(centres))


def clearance_m(index: ObstacleIndex, points_xy: np.ndarray) -> np.ndarray:
    """(K,) distance from each point to the nearest blocked cell boundary or the map edge.

    The map edge counts because the world treats everything outside the map as blocked. A point
    inside a blocked cell (or outside the map) has clearance 0.
    """
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    g = index.grid
    x0, y0 = g.origin_xy
    edge = np.minimum.reduce([pts[:, 0] - x0, x0 + g.width_m - pts[:, 0],
                              pts[:, 1] - y0, y0 + g.height_m - pts[:, 1]])
    out = np.maximum(edge, 0.0)
    if index.tree is not None and len(pts):
        h = index.half_cell_m
        d_centre, _ = index.tree.query(pts)
        # The nearest-centre cell's square is at most d_centre - h away, and any square nearer
        # than that has its centre within d_centre + (sqrt2 - 1) h: only those are candidates.
        best = np.full(len(pts), np.inf)
        _refine_min(index.tree, index.centres_xy, pts, np.arange(len(pts)),
                    d_centre + (math.sqrt(2) - 1) * h + 1e-9, h, best)
        out = np.minimum(out, best)
    out[g.is_blocked_world(pts)] = 0.0
    return out


def component_distances(
    index: ObstacleIndex, points_xy: np.ndarray, range_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (point, component) pair closer than ``range_m`` (inclusive).

    Returns ``(point_index, label, distance_m)``, one row per pair, distance to the component's
    nearest cell boundary.
    """
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    if index.tree is not None and len(pts):
        h = index.half_cell_m
        # only components whose bounding box comes within range of some point are examined
        mid = 0.5 * (index.box_lo + index.box_hi)
        reach = 0.5 * np.hypot(*(index.box_hi - index.box_lo).T) + range_m
        near_lists = cKDTree(pts).query_ball_point(mid, reach)
        for c, near in enumerate(near_lists):
            if not near:
                continue
            near = np.asarray(near, dtype=np.int64)
            gap = np.maximum(np.maximum(index.box_lo[c] - pts[near], pts[near] - index.box_hi[c]),
                             0.0)
            near = near[np.hypot(gap[:, 0], gap[:, 1]) <= range_m]
            if not near.size:
                continue
            s, e = index.spans[c]
            cells = index.centres_xy[s:e]
            d = _nearest_box_m(cKDTree(cells), cells, pts[near], h)
            ok = d <= range_m
            found.append((near[ok], np.full(int(ok.sum()), index.labels[s]), d[ok]))
    if not found:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    p_idx, lab, d = (np.concatenate(parts) for parts in zip(*found, strict=True))
    order = np.lexsort((lab, p_idx))
    return p_idx[order], lab[order], d[order]


def _live_points(positions_xy: np.ndarray, live: np.ndarray):
    """Live UGV centres flattened to unique points: (tick of each sample, unique pts, inverse)."""
    t_idx, a_idx = np.nonzero(live)
    pts = positions_xy[t_idx, a_idx]
    # stationary robots repeat the same point for many ticks: query each point once
    uniq, inverse = np.unique(pts, axis=0, return_inverse=True)
    return t_idx, uniq.reshape(-1, 2), inverse.reshape(-1)


def obstacle_inverse_square(
    positions_xy: np.ndarray, live: np.ndarray, index: ObstacleIndex, range_m: float
) -> np.ndarray:
    """(T,) sum over live UGVs i and components k within range of 1/d_ik^2 (inf when inside)."""
    out = np.zeros(live.shape[0])
    t_idx, pts, inverse = _live_points(positions_xy, live)
    if not len(pts):
        return out
    p_idx, _, d = component_distances(index, pts, range_m)
    per_point = np.zeros(len(pts))
    with np.errstate(divide="ignore"):
        np.add.at(per_point, p_idx, 1.0 / d**2)
    per_point[index.grid.is_blocked_world(pts)] = np.inf  # inside an obstacle: maximal risk
    np.add.at(out, t_idx, per_point[inverse])
    return out


def min_clearance_series(
    positions_xy: np.ndarray, live: np.ndarray, index: ObstacleIndex
) -> np.ndarray:
    """(T,) smallest obstacle clearance over live UGVs (nan where none is live)."""
    out = np.full(live.shape[0], np.inf)
    t_idx, pts, inverse = _live_points(positions_xy, live)
    if len(pts):
        np.minimum.at(out, t_idx, clearance_m(index, pts)[inverse])
    out[np.isinf(out)] = np.nan
    return out


def vehicle_pair_terms(positions_xy: np.ndarray, live: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per tick over live pairs: (min centre distance, nan with < 2 live; sum_{i!=j} 1/d_ij^2).

    The sum runs over *ordered* pairs, as Eq. (11) is written: each unordered pair counts twice.
    """
    n_ticks, n = live.shape
    min_d = np.full(n_ticks, np.nan)
    inv_sq = np.zeros(n_ticks)
    if n < 2:
        return min_d, inv_sq
    iu, ju = np.triu_indices(n, 1)
    chunk = max(1, 1_000_000 // len(iu))  # bounds memory for large fleets
    for a in range(0, n_ticks, chunk):
        xy, lv = positions_xy[a:a + chunk], live[a:a + chunk]
        d = np.linalg.norm(xy[:, iu] - xy[:, ju], axis=-1)
        ok = lv[:, iu] & lv[:, ju]
        m = np.where(ok, d, np.inf).min(axis=1)
        min_d[a:a + chunk] = np.where(np.isfinite(m), m, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_sq[a:a + chunk] = 2.0 * np.where(ok, 1.0 / d**2, 0.0).sum(axis=1)
    return min_d, inv_sq


def normalised_risk(risk: np.ndarray, d_crit_m: float) -> np.ndarray:
    """R_n = min(1, R * d_crit^2): one obstacle at d_crit scores exactly 1."""
    return np.minimum(1.0, np.asarray(risk, dtype=float) * d_crit_m**2)
