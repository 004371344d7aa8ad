"""Slot squeezing: shrink an agent's lateral slot offset where its own map has no room for it.

The paper's formation (Eq. 3-5, 30) is rigid; a rigid 2 m wide rectangle cannot pass a 2.8 m gap
with margin. Each agent, using only the static map it localises against and the broadcast VL state,
predicts its slot over a short horizon along the VL's current motion and scales the slot's
lateral offset s_y by the largest factor kappa in [min_factor, 1] that keeps every predicted
target at least ``body radius + margin`` from mapped obstacles. When the gap is passed, kappa
returns to 1 and the formation recovers. No communication: every agent decides for itself.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import FormationConfig
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.world.kinematics import arc_poses


def squeeze_slot(
    slot: np.ndarray,
    vl_pose: np.ndarray,
    vl_twist: np.ndarray,
    grid: OccupancyGrid,
    body_radius_m: float,
    cfg: FormationConfig,
) -> np.ndarray:
    """The (possibly laterally shrunk) slot offset (2,) for this tick."""
    if cfg.squeeze_horizon_s <= 0 or abs(slot[1]) < 1e-9:
        return np.asarray(slot, dtype=float)
    taus = np.linspace(0.0, cfg.squeeze_horizon_s, cfg.squeeze_samples)
    vl_path = arc_poses(vl_pose, vl_twist, taus)  # (T, 3) predicted VL poses
    px, py, th = vl_path[:, 0], vl_path[:, 1], vl_path[:, 2]
    kappas = np.linspace(1.0, cfg.squeeze_min_factor, cfg.squeeze_steps)
    sx, sy = float(slot[0]), float(slot[1]) * kappas  # (K,)
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]  # (T, 1)
    tx = px[:, None] + c * sx - s * sy[None, :]
    ty = py[:, None] + s * sx + c * sy[None, :]
    # distance_m runs centre to blocked-cell centre: half a cell less reaches the cell's edge
    clearance = grid.distance_at(np.stack([tx, ty], axis=-1)) - 0.5 * grid.resolution_m
    ok = np.all(clearance >= body_radius_m + cfg.squeeze_margin_m, axis=0)  # (K,)
    # no factor makes room (an obstacle sits in the middle of the formation's way): squeezing
    # would only pull the slot into it, so take the factor with the most room, ties to 1
    k = kappas[np.argmax(ok)] if ok.any() else kappas[np.argmax(clearance.min(axis=0))]
    return np.array([sx, float(slot[1]) * k])
