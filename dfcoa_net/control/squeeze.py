"""Slot squeezing: shrink an agent's lateral slot offset where its own map has no room for it.

The paper's formation (Eq. 3-5, 30) is rigid; a rigid 2 m wide rectangle cannot pass a 2.8 m gap
with margin. Each agent, using only the static map it localises against and the broadcast VL state,
predicts its slot over a short horizon along the VL's current motion and scales the slot's
lateral offset s_y by the largest factor kappa in [min_factor, 1] that keeps every predicted
target at least ``body radius + margin`` from mapped obstacles. When the gap is passed, kappa
returns to 1 and the formation recovers. No communication: every agent decides for itself.

``SlotSqueezer`` keeps what every tick shares (horizon samples, candidate factors, the map's
distance field); the search over factors is the compiled ``kernels.squeeze_index``.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import FormationConfig
from dfcoa_net.control import kernels
from dfcoa_net.geometry import arc_poses
from dfcoa_net.maps import OccupancyGrid


class SlotSqueezer:
    """``squeeze_slot`` for one agent's grid, body and formation config."""

    def __init__(self, grid: OccupancyGrid, body_radius_m: float, cfg: FormationConfig):
        self._enabled = cfg.squeeze_horizon_s > 0
        self._taus_s = np.linspace(0.0, cfg.squeeze_horizon_s, cfg.squeeze_samples)
        self._kappas = np.linspace(1.0, cfg.squeeze_min_factor, cfg.squeeze_steps)
        self._dist = np.ascontiguousarray(grid.distance_m, dtype=float)
        self._origin = (float(grid.origin_xy[0]), float(grid.origin_xy[1]))
        self._res_m = float(grid.resolution_m)
        # distance_m runs centre to blocked-cell centre: half a cell less reaches the cell's edge
        self._half_cell_m = 0.5 * grid.resolution_m
        self._need_m = body_radius_m + cfg.squeeze_margin_m

    def slot(self, slot: np.ndarray, vl_pose: np.ndarray, vl_twist: np.ndarray) -> np.ndarray:
        """The (possibly laterally shrunk) slot offset (2,) for this tick."""
        if not self._enabled or abs(slot[1]) < 1e-9:
            return np.asarray(slot, dtype=float)
        vl_path = arc_poses(vl_pose, vl_twist, self._taus_s)  # (T, 3) predicted VL poses
        sx, sy = float(slot[0]), float(slot[1])
        # no factor makes room (an obstacle sits in the middle of the formation's way):
        # squeezing would only pull the slot into it, so the kernel then takes the factor with
        # the most room, ties to 1
        k = kernels.squeeze_index(np.ascontiguousarray(vl_path), sx, sy, self._kappas,
                                  self._dist, *self._origin, self._res_m, self._half_cell_m,
                                  self._need_m)
        return np.array([sx, sy * self._kappas[k]])


def squeeze_slot(
    slot: np.ndarray,
    vl_pose: np.ndarray,
    vl_twist: np.ndarray,
    grid: OccupancyGrid,
    body_radius_m: float,
    cfg: FormationConfig,
) -> np.ndarray:
    """The (possibly laterally shrunk) slot offset (2,) for this tick (a one-off
    ``SlotSqueezer``; an agent keeps one)."""
    return SlotSqueezer(grid, body_radius_m, cfg).slot(slot, vl_pose, vl_twist)
