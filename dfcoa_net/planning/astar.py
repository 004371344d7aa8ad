"""Classic and improved A* on a boolean grid (paper Eq. 12-13, Fig. 7; docs/design.md section 5).

Owns the planning API on cells: ``plan`` (one call), ``GridPlanner`` (one grid, many plans; it
caches the padded mask, the o(n) fields and the clearance lookup so repeated plans on the same
map recompute nothing), ``PlanResult`` and ``warmup`` (compiles the kernels ahead of any timing).

Cells are (col, row) as in MovingAI ``.scen`` files; ``blocked`` is indexed [row, col]. The grid's
orientation does not matter here (the world wrapper in ``world.py`` handles map frames).

- classic: 8-connected, straight 1, diagonal sqrt(2), no corner cutting, octile heuristic;
  exactly optimal.
- improved: f = g + h (1 - (alpha/c2)(R - r)/R) + o, early exit once the expanded node sees the
  goal, diagonals preferred on ties, line-of-sight pruning of the result. alpha is signed: a
  negative alpha raises the heuristic weight above 1. ``weight_from`` picks what r is measured
  from: "goal" (docs/design.md's literal r(n) = |n - goal|, the weight ramps up towards the goal) or
  "start" (Pohl's dynamic weighting: heavy near the start, 1 from distance R on). Measured (see
  ``dfcoa_net.bench.plan``): with "goal" only a small negative alpha ever saves nodes, and only
  on maze-like maps; a positive alpha always costs nodes; most of the saving comes from the
  early exit.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from ..config import PlannerConfig
from . import kernels
from .penalty import obstacle_penalty

Cell = tuple[int, int]

_IMPROVED_KEYS = frozenset({
    "alpha", "weight_from", "c2", "beta", "c1", "influence_radius_cells", "influence_radius_m",
    "eps_cells", "eps_m", "penalty_in_g", "los_early_exit", "shorten", "penalty",
})
_CLASSIC_KEYS = frozenset({"shorten"})


@dataclass(frozen=True)
class PlanResult:
    """One plan. ``length`` is Euclidean along ``path`` (cells); ``seconds`` covers the search,
    path reconstruction and shortening (not input checks, not the per-grid precomputation, not
    the clearance measurement). ``min_clearance_cells`` is measured when it is first read
    (``clearance_of(path)``, then kept): it needs a feature transform of the whole grid, which
    costs several plans' time on a large map, so a caller that only wants the path does not
    pay for it. (``clearance_of`` is the planner's ``clearance``: a result keeps its planner's
    arrays alive.)"""

    path: list[Cell]
    length: float
    expanded: int
    seconds: float
    found: bool
    method: str = "classic"
    saw_goal: bool = field(default=False)  # improved: ended by the line-of-sight early exit
    clearance_of: Callable[[list[Cell]], float] | None = field(default=None, repr=False,
                                                                compare=False)

    @functools.cached_property
    def min_clearance_cells(self) -> float:
        """Minimum distance (cells) from the path to a blocked cell centre (``GridPlanner.
        clearance``); NaN without a path."""
        if not self.found or self.clearance_of is None:
            return math.nan
        return float(self.clearance_of(self.path))


def path_length(path: list[Cell] | np.ndarray) -> float:
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    d = p[1:] - p[:-1]
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


class GridPlanner:
    """Plans on one fixed grid; per-grid work is done once and cached on the instance."""

    def __init__(self, blocked: np.ndarray, resolution_m: float = 1.0):
        b = np.asarray(blocked)
        if b.ndim != 2 or b.size == 0:
            raise ValueError("blocked must be a non-empty 2-D array indexed [row, col]")
        if not (resolution_m > 0 and math.isfinite(resolution_m)):
            raise ValueError("resolution_m must be a positive finite number")
        self.blocked = np.array(b, dtype=bool)  # a private copy: the caches depend on it
        self.blocked.setflags(write=False)
        self.resolution_m = float(resolution_m)
        self.rows, self.cols = self.blocked.shape
        self.width = self.cols + 2  # padded: one blocked ring removes bounds checks
        # the padded flat free mask (uint8) and its move mask, in one compiled pass
        self._free, self._moves = kernels.prepare(self.blocked)
        self._penalties: dict[tuple, np.ndarray] = {}
        self._features: np.ndarray | None = None
        self._no_penalty = np.empty(0, dtype=np.float64)

    # ------------------------------------------------------------------ caches
    def penalty_field(self, beta: float, c1: float, influence_radius_cells: float,
                      eps_cells: float) -> np.ndarray:
        """o(n) on the grid (unpadded, [row, col], cell-cost units); cached per parameter set."""
        flat = self._penalty_cached(beta, c1, influence_radius_cells, eps_cells)
        view = flat.reshape(self.rows + 2, self.width)[1:-1, 1:-1]
        view.setflags(write=False)  # the cached array itself stays writable: one numba type
        return view

    def _penalty_cached(self, beta: float, c1: float, influence_radius_cells: float,
                        eps_cells: float) -> np.ndarray:
        key = (float(beta), float(c1), float(influence_radius_cells), float(eps_cells))
        if key not in self._penalties:
            o = obstacle_penalty(self.blocked, beta, c1, influence_radius_cells, eps_cells,
                                 self.resolution_m)
            self._penalties[key] = np.pad(o, 1).ravel()
        return self._penalties[key]

    def _penalty_flat(self, params: dict) -> np.ndarray:
        given = params.get("penalty")
        if given is not None:
            o = np.asarray(given, dtype=np.float64)
            if o.shape != self.blocked.shape:
                raise ValueError(f"penalty field shape {o.shape} != grid shape "
                                 f"{self.blocked.shape}")
            return np.ascontiguousarray(np.pad(o, 1)).ravel()
        if params["beta"] == 0.0 or params["influence_radius_cells"] <= 0.0:
            return self._no_penalty
        return self._penalty_cached(params["beta"], params["c1"],
                                    params["influence_radius_cells"], params["eps_cells"])

    def clearance(self, path: list[Cell] | np.ndarray, step_cells: float = 0.25) -> float:
        """Minimum distance (cells) from the polyline ``path`` to a blocked cell centre.

        Sampled every ``step_cells`` along each segment; the map border counts as blocked. Each
        sample is compared with the nearest blocked cells (feature transform) of the 3x3 cells
        around it, which is exact to a small fraction of a cell.
        """
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        if len(p) == 0:
            return math.nan
        if self._features is None:
            free_pad = self._free.reshape(self.rows + 2, self.width).astype(bool)
            self._features = ndimage.distance_transform_edt(
                free_pad, return_distances=False, return_indices=True).astype(np.float64)
        pts = sample_polyline(p, step_cells) + 1.0  # padded frame (col, row)
        return float(kernels.nearest_feature_distance(pts, self._features[0],
                                                      self._features[1]))

    # ------------------------------------------------------------------ checks
    def _node(self, cell, what: str) -> int:
        try:
            c, r = cell  # unpacked, then converted: a generator cost 0.13 us more per cell
            c, r = int(c), int(r)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{what} must be a (col, row) pair of integers, got {cell!r}") from exc
        if not (0 <= c < self.cols and 0 <= r < self.rows):
            raise ValueError(f"{what} (col={c}, row={r}) is outside the grid "
                             f"({self.cols} cols x {self.rows} rows)")
        if self.blocked[r, c]:
            raise ValueError(f"{what} (col={c}, row={r}) is on a blocked cell")
        return (r + 1) * self.width + (c + 1)

    def _cells(self, nodes: np.ndarray) -> tuple[list[Cell], float]:
        """The path as (col, row) cells, and its length in cells (``path_length``'s figure)."""
        cols, rows, seg = kernels.path_cells(nodes, self.width)
        # an empty path's sum is 0.0: no case of its own
        return list(zip(cols.tolist(), rows.tolist(), strict=True)), float(seg.sum())

    def visible(self, a: Cell, b: Cell) -> bool:
        """Line of sight between two free cells (supercover, no corner cutting)."""
        na, nb = self._node(a, "a"), self._node(b, "b")
        ra, rb = divmod(na, self.width), divmod(nb, self.width)
        return bool(kernels.line_of_sight(self._free, self.width, ra[1], ra[0], rb[1], rb[0]))

    def path_visible(self, path: list[Cell]) -> bool:
        """Every segment of ``path`` is line-of-sight free and every vertex is a free cell."""
        nodes = np.array([self._node(p, "path vertex") for p in path], dtype=np.int64)
        return bool(kernels.segments_visible(self._free, self.width, nodes))

    # ------------------------------------------------------------------ planning
    def search_args(self, start: Cell, goal: Cell, method: str = "classic", **params) -> tuple:
        """The arguments of one plan's compiled search: ``kernels.search(*args)`` is the search
        alone (no checks, no conversions), what ``dfcoa-net bench plan`` times as the kernel."""
        return self._search_args(start, goal, method, params)

    def _search_args(self, start: Cell, goal: Cell, method: str, params: dict) -> tuple:
        s = self._node(start, "start")
        g = self._node(goal, "goal")
        if method == "classic":
            _check_keys(params, _CLASSIC_KEYS, method)
            alpha_c2, penalty, in_g, los, shorten = 0.0, self._no_penalty, False, False, bool(
                params.get("shorten", False))
            ref = g
        elif method == "improved":
            _check_keys(params, _IMPROVED_KEYS, method)
            p = improved_params(params, self.resolution_m)
            alpha_c2 = p["alpha"] / p["c2"]
            penalty = self._penalty_flat(p)
            in_g, los, shorten = p["penalty_in_g"], p["los_early_exit"], p["shorten"]
            ref = s if p["weight_from"] == "start" else g
        else:
            raise ValueError(f"method must be 'classic' or 'improved', got {method!r}")
        return (self._free, self._moves, self.width, s, g, alpha_c2, penalty, in_g, los,
                shorten, ref)

    def plan(self, start: Cell, goal: Cell, method: str = "classic", **params) -> PlanResult:
        """Plan from ``start`` to ``goal`` (cells). See ``plan`` for the parameters."""
        args = self._search_args(start, goal, method, params)
        t0 = time.perf_counter()
        nodes, expanded, code = kernels.search(*args)
        path, length = self._cells(nodes)
        seconds = time.perf_counter() - t0
        return PlanResult(
            path=path, length=length, expanded=int(expanded), seconds=seconds,
            found=code != kernels.NOT_FOUND, method=method, saw_goal=code == kernels.SAW_GOAL,
            clearance_of=self.clearance,
        )


def _check_keys(params: dict, allowed: frozenset, method: str) -> None:
    unknown = set(params) - allowed
    if unknown:
        raise ValueError(f"unknown parameter(s) for method '{method}': {sorted(unknown)}; "
                         f"allowed: {sorted(allowed)}")


def improved_params(params: dict, resolution_m: float = 1.0) -> dict:
    """Resolve improved-A* parameters: PlannerConfig defaults, metres converted to cells."""
    d = _defaults()
    res = float(resolution_m)
    out = {
        "alpha": float(params.get("alpha", d.alpha)),
        "weight_from": params.get("weight_from", d.weight_from),
        "c2": float(params.get("c2", d.c2)),
        "beta": float(params.get("beta", d.beta)),
        "c1": float(params.get("c1", d.c1)),
        "penalty_in_g": bool(params.get("penalty_in_g", d.penalty_in_g)),
        "los_early_exit": bool(params.get("los_early_exit", d.los_early_exit)),
        "shorten": bool(params.get("shorten", d.shorten)),
        "penalty": params.get("penalty"),
    }
    for name, default_m in (("influence_radius", d.influence_radius_m), ("eps", d.eps_m)):
        cells, metres = params.get(f"{name}_cells"), params.get(f"{name}_m")
        if cells is not None and metres is not None:
            raise ValueError(f"give {name}_cells or {name}_m, not both")
        out[f"{name}_cells"] = float(cells) if cells is not None else float(
            default_m if metres is None else metres) / res
    if out["weight_from"] not in ("goal", "start"):
        raise ValueError(f"weight_from must be 'goal' or 'start', got {out['weight_from']!r}")
    if out["c2"] <= 0 or out["c1"] <= 0:
        raise ValueError("c1 and c2 must be > 0")
    if out["beta"] < 0 or out["influence_radius_cells"] < 0 or out["eps_cells"] <= 0:
        raise ValueError("beta and influence radius must be >= 0 and eps > 0")
    return out


@functools.cache
def _defaults() -> PlannerConfig:
    """``PlannerConfig()``, built once (a pydantic model costs a plan's time on a small map)."""
    return PlannerConfig()


def sample_polyline(p: np.ndarray, step: float) -> np.ndarray:
    """Points along the polyline ``p`` (K, 2), at most ``step`` apart, vertices included."""
    if len(p) == 1:
        return p.copy()
    seg = p[1:] - p[:-1]
    n = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step), 1).astype(np.int64)
    idx = np.repeat(np.arange(len(seg)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    return np.vstack([p[idx] + seg[idx] * t[:, None], p[-1:]])


def plan(blocked: np.ndarray, start: Cell, goal: Cell, method: str = "classic",
         **params) -> PlanResult:
    """Plan on ``blocked`` ([row, col] bool) from ``start`` to ``goal`` ((col, row) cells).

    ``method="classic"``: exact 8-connected A*; optional ``shorten`` (default False).
    ``method="improved"``: keyword parameters mirror ``PlannerConfig`` (its values are the
    defaults): ``alpha``, ``weight_from``, ``c2``, ``beta``, ``c1``, ``influence_radius_cells``
    or ``influence_radius_m``, ``eps_cells`` or ``eps_m``, ``penalty_in_g``, ``los_early_exit``,
    ``shorten``; ``resolution_m`` (default 1; a ``GridPlanner`` argument) converts the metre
    values and sets the units of o(n) (see ``penalty.py``); ``penalty`` passes a
    precomputed o(n) field (``GridPlanner.penalty_field``). For many plans on one grid use a
    ``GridPlanner``, which caches the field.

    Unreachable goal: ``found=False`` and an empty path. A start or goal that is blocked, out of
    range or malformed raises ``ValueError``.
    """
    resolution_m = params.pop("resolution_m", 1.0)
    return GridPlanner(blocked, resolution_m).plan(start, goal, method, **params)


def warmup() -> None:
    """Compile (or load from numba's cache) every kernel, so no timing includes compilation."""
    b = np.zeros((4, 5), dtype=bool)
    b[1, 2] = True
    gp = GridPlanner(b)
    gp.plan((0, 0), (4, 3), "classic", shorten=True)
    gp.plan((0, 0), (4, 3), "improved", beta=0.0)
    gp.plan((0, 0), (4, 3), "improved", beta=1.0, penalty_in_g=True)
    gp.plan((0, 0), (4, 3), "improved", penalty=np.zeros(b.shape))
    gp.path_visible([(0, 0), (4, 3)])
    gp.visible((0, 0), (4, 3))
