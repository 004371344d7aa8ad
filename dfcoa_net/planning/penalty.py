"""The obstacle term o(n) of improved A* (paper Eq. 13; docs/design.md section 5).

Owns the precomputation of the field o(n) = (beta/c1) * sum_k 1/max(dist(n, O_k), eps) over the
8-connected obstacle components O_k that lie within the influence radius of n. It is computed
once per grid and parameter set (``GridPlanner`` caches it) and is then a plain array lookup
inside the search.

Units: distances are taken in metres (cells times ``resolution_m``), so o is a path cost in
metres and beta carries m^2; the returned field is divided by ``resolution_m`` to put it in
the search's cell-cost units. The trade-off between path length and obstacle proximity is then
the same whatever the planning resolution.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage


def obstacle_penalty(
    blocked: np.ndarray,
    beta: float,
    c1: float,
    influence_radius_cells: float,
    eps_cells: float,
    resolution_m: float = 1.0,
) -> np.ndarray:
    """o(n) per cell of ``blocked`` (same shape), in cell-cost units; 0 where nothing is near.

    One Euclidean distance transform per component, each restricted to the component's bounding
    box grown by the influence radius: cells outside that window are farther than the radius
    from the component, so the crop is exact and the cost scales with the obstacles' size
    rather than with the number of components times the map size.
    """
    blocked = np.asarray(blocked, dtype=bool)
    out = np.zeros(blocked.shape, dtype=np.float64)
    if beta == 0.0 or influence_radius_cells <= 0.0 or not blocked.any():
        return out
    if c1 <= 0.0 or eps_cells <= 0.0 or resolution_m <= 0.0:
        raise ValueError("c1, eps and resolution_m must be > 0")
    labels, _ = ndimage.label(blocked, structure=np.ones((3, 3), dtype=int))
    margin = int(math.ceil(influence_radius_cells))
    rows, cols = blocked.shape
    eps_m = eps_cells * resolution_m
    for k, box in enumerate(ndimage.find_objects(labels), start=1):
        if box is None:
            continue
        r0 = max(box[0].start - margin, 0)
        r1 = min(box[0].stop + margin, rows)
        c0 = max(box[1].start - margin, 0)
        c1_ = min(box[1].stop + margin, cols)
        window = labels[r0:r1, c0:c1_] == k
        d_cells = ndimage.distance_transform_edt(~window)
        near = d_cells <= influence_radius_cells
        out[r0:r1, c0:c1_][near] += 1.0 / np.maximum(d_cells[near] * resolution_m, eps_m)
    out *= (beta / c1) / resolution_m
    return out
