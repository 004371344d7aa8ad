"""Exact 2-D ray casting for the control tests: circles (robots) and axis-aligned boxes."""

import numpy as np
import pytest


def cast_scan(pose, n_beams=360, angle_min=-np.pi, circles=(), boxes=(), range_max=10.0):
    """Ranges (float32, +inf for no return) of a scan from ``pose`` against exact shapes.

    circles: (cx, cy, r); boxes: (x0, y0, x1, y1). The sensor must lie outside every shape.
    """
    inc = 2 * np.pi / n_beams
    ang = pose[2] + angle_min + inc * np.arange(n_beams)
    dx, dy = np.cos(ang), np.sin(ang)
    best = np.full(n_beams, np.inf)
    ox, oy = pose[0], pose[1]
    for cx, cy, r in circles:
        fx, fy = ox - cx, oy - cy
        b = fx * dx + fy * dy
        c = fx * fx + fy * fy - r * r
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        ok = (disc >= 0) & (t > 0)
        best = np.where(ok & (t < best), t, best)
    for x0, y0, x1, y1 in boxes:
        with np.errstate(divide="ignore", invalid="ignore"):
            tx0, tx1 = (x0 - ox) / dx, (x1 - ox) / dx
            ty0, ty1 = (y0 - oy) / dy, (y1 - oy) / dy
        tmin = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
        tmax = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
        ok = (tmax >= tmin) & (tmin > 0)
        best = np.where(ok & (tmin < best), tmin, best)
    best[best > range_max] = np.inf
    return best.astype(np.float32), angle_min, inc


@pytest.fixture
def raycast():
    return cast_scan
