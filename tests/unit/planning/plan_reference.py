"""Independent reference checks for the planning tests (no code shared with the planner).

- ``segment_free``: exact geometry (rational arithmetic) of a segment between two cell centres
  against the grid: every cell whose open square the segment crosses over a positive length is
  free, and at every grid vertex the segment passes through all four cells are free (the
  no-corner-cutting rule).
- ``grid_path_valid``: an 8-connected cell path with no corner cutting.
- ``dijkstra_length``: the octile shortest path by scipy's Dijkstra on an explicit graph.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


def _free(blocked: np.ndarray, c: int, r: int) -> bool:
    rows, cols = blocked.shape
    return 0 <= c < cols and 0 <= r < rows and not blocked[r, c]


def segment_free(blocked: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    (c0, r0), (c1, r1) = a, b
    dx, dy = c1 - c0, r1 - r0
    half = Fraction(1, 2)
    for r in range(min(r0, r1), max(r0, r1) + 1):
        for c in range(min(c0, c1), max(c0, c1) + 1):
            lo, hi = Fraction(0), Fraction(1)
            for p0, d, centre in ((c0, dx, c), (r0, dy, r)):
                if d == 0:
                    if abs(p0 - centre) >= half:
                        lo, hi = Fraction(1), Fraction(0)
                    continue
                t1 = (centre - half - p0) / Fraction(d)
                t2 = (centre + half - p0) / Fraction(d)
                lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
            if hi > lo and not _free(blocked, c, r):
                return False
    # Grid vertices (c + 1/2, r + 1/2) lying on the segment.
    for r in range(min(r0, r1) - 1, max(r0, r1) + 1):
        for c in range(min(c0, c1) - 1, max(c0, c1) + 1):
            vx, vy = Fraction(2 * c + 1, 2), Fraction(2 * r + 1, 2)
            if (vx - c0) * dy != (vy - r0) * dx:
                continue
            if not (min(c0, c1) < vx < max(c0, c1) and min(r0, r1) < vy < max(r0, r1)):
                continue
            if not all(_free(blocked, cc, rr) for cc in (c, c + 1) for rr in (r, r + 1)):
                return False
    return True


def grid_path_valid(blocked: np.ndarray, path: list[tuple[int, int]]) -> bool:
    if not all(_free(blocked, c, r) for c, r in path):
        return False
    for (c0, r0), (c1, r1) in zip(path, path[1:], strict=False):
        dc, dr = c1 - c0, r1 - r0
        if max(abs(dc), abs(dr)) != 1:
            return False
        if dc and dr and not (_free(blocked, c0 + dc, r0) and _free(blocked, c0, r0 + dr)):
            return False
    return True


def dijkstra_length(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    rows, cols = blocked.shape
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if blocked[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr or dc) and _free(blocked, c + dc, r + dr):
                        if dr and dc and not (_free(blocked, c + dc, r) and
                                              _free(blocked, c, r + dr)):
                            continue
                        src.append(r * cols + c)
                        dst.append((r + dr) * cols + c + dc)
                        w.append(math.sqrt(2.0) if dr and dc else 1.0)
    graph = coo_matrix((w, (src, dst)), shape=(rows * cols, rows * cols)).tocsr()
    d = dijkstra(graph, indices=start[1] * cols + start[0])
    return float(d[goal[1] * cols + goal[0]])
