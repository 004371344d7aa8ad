"""Compiled inner loops of the grid planners (paper Eq. 12-13; docs/design.md section 5).

Owns the numba kernels and nothing else: the binary heap, the A* search shared by classic and
improved A*, the supercover line-of-sight test and line-of-sight path pruning. Everything here
works on a *padded, flattened* free mask: the caller surrounds the grid with one ring of blocked
cells, so a neighbour index never needs a bounds check (node = row * width + col in the padded
frame). No Python objects cross into these loops; arrays are preallocated per call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)

# Neighbour order: the four diagonals first, so that when two relaxations tie the diagonal
# (found first, relaxation needs a strict improvement) keeps the node (docs/design.md section 5).
_DROW = np.array([-1, -1, 1, 1, -1, 1, 0, 0], dtype=np.int64)
_DCOL = np.array([-1, 1, -1, 1, 0, 0, -1, 1], dtype=np.int64)
_STEP = np.array([SQRT2] * 4 + [1.0] * 4, dtype=np.float64)

# Kernel exit codes.
NOT_FOUND = 0
REACHED_GOAL = 1
SAW_GOAL = 2


@njit(cache=True, inline="always")
def _push(hk, hn, size, key, node):
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if key < hk[p]:
            hk[i] = hk[p]
            hn[i] = hn[p]
            i = p
        else:
            break
    hk[i] = key
    hn[i] = node
    return size + 1


@njit(cache=True, inline="always")
def _pop(hk, hn, size):
    top = hn[0]
    size -= 1
    if size > 0:
        key = hk[size]
        node = hn[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and hk[c + 1] < hk[c]:
                c += 1
            if hk[c] < key:
                hk[i] = hk[c]
                hn[i] = hn[c]
                i = c
            else:
                break
        hk[i] = key
        hn[i] = node
    return top, size


@njit(cache=True)
def move_mask(free, width):
    """Per padded node, bit k set when move k (order of ``_DROW``/``_DCOL``) is allowed: the
    node and the target are free and, for a diagonal, both orthogonal neighbours are free (no
    corner cutting). Precomputing it once per grid saves three lookups per diagonal in the
    search loop. ``free`` holds 0 or 1 (C-contiguous). The loop runs along rows without a
    branch, so it vectorises: it is part of every one-shot ``plan``."""
    out = np.zeros(free.shape[0], dtype=np.uint8)
    f2 = free.reshape(free.shape[0] // width, width)
    o2 = out.reshape(free.shape[0] // width, width)
    for r in range(1, f2.shape[0] - 1):  # the padding ring is blocked: no moves
        above = f2[r - 1]
        row = f2[r]
        below = f2[r + 1]
        o = o2[r]
        for c in range(1, width - 1):
            up = above[c]
            down = below[c]
            left = row[c - 1]
            right = row[c + 1]
            m = ((above[c - 1] & up & left)
                 | ((above[c + 1] & up & right) << 1)
                 | ((below[c - 1] & down & left) << 2)
                 | ((below[c + 1] & down & right) << 3)
                 | (up << 4) | (down << 5) | (left << 6) | (right << 7))
            o[c] = m * row[c]
    return out


@njit(cache=True)
def prepare(blocked):
    """The padded flat free mask (uint8: 1 free, 0 blocked, one blocked ring around
    ``blocked`` [row, col]) and its ``move_mask``: a ``GridPlanner``'s per-grid arrays."""
    rows, cols = blocked.shape
    free = np.zeros((rows + 2) * (cols + 2), dtype=np.uint8)
    f2 = free.reshape(rows + 2, cols + 2)
    for r in range(rows):
        dst = f2[r + 1]
        src = blocked[r]
        for c in range(cols):
            dst[c + 1] = not src[c]
    return free, move_mask(free, cols + 2)


@njit(cache=True)
def tie_break(rows, cols):
    """Coefficient of the tie-breaking term ``tie * h`` added to every key.

    On equal f the node nearer the goal (larger g) should go first, or A* fans out over the many
    equal-f nodes of open areas. Folding that into one float key keeps the heap to one
    comparison. It cannot change which path is returned: octile path costs are a + b*sqrt(2)
    with a, b <= M = rows + cols, so two different costs differ by at least
    1/((1 + sqrt(2)) M) > 0.41/M, while the term inflates any key by at most tie * 1.42 M;
    tie = 0.1/M^2 keeps that below the gap, so the search stays exactly optimal.
    """
    m = float(rows + cols)
    return 0.1 / (m * m)


@njit(cache=True)
def line_of_sight(free, width, c0, r0, c1, r1) -> bool:
    """Is the segment between two cell centres free? (padded flat mask)

    Supercover traversal: every cell whose interior the segment crosses must be free, and where
    the segment passes exactly through a grid corner both cells beside that corner must be free,
    the same rule as A*'s "no corner cutting". Symmetric in its two end points. The start cell
    is assumed free.
    """
    dx = abs(c1 - c0)
    dy = abs(r1 - r0)
    sx = 1 if c1 > c0 else -1
    sy = 1 if r1 > r0 else -1
    c = c0
    r = r0
    i = 0
    j = 0
    while i < dx or j < dy:
        # Compare the parameters of the next vertical and horizontal grid-line crossings,
        # (2i+1)/(2dx) vs (2j+1)/(2dy), in exact integer arithmetic.
        d = (2 * i + 1) * dy - (2 * j + 1) * dx
        if d < 0:
            c += sx
            i += 1
        elif d > 0:
            r += sy
            j += 1
        else:
            if free[r * width + c + sx] == 0 or free[(r + sy) * width + c] == 0:
                return False
            c += sx
            r += sy
            i += 1
            j += 1
        if free[r * width + c] == 0:
            return False
    return True


@njit(cache=True)
def astar(free, moves, width, start, goal, alpha_over_c2, penalty, penalty_in_g,
          los_early_exit, weight_ref):
    """Best-first search on the padded flat mask; returns (nodes start..end, expanded, code).

    ``moves`` is ``move_mask(free, width)``, cached per grid by the caller.

    f(n) = g(n) + w(n) h(n) [+ o(n)], h octile, w(n) = 1 - (alpha/c2) (R - r(n))/R with
    R = |start - goal|, r(n) = |n - weight_ref| (Euclidean, cells) and (R - r)/R clamped to
    [0, 1] (nodes farther from the reference than R would otherwise get a weight that can go
    negative), w clamped at >= 0. ``weight_ref`` is the goal node (docs/design.md's literal r(n):
    the weight ramps towards the goal) or the start node (Pohl's dynamic weighting: weight
    1 - alpha/c2 at the start, 1 from distance R on). ``alpha_over_c2 = 0`` and an empty
    ``penalty`` give classic A*, exactly optimal because octile is consistent. With a non-zero
    alpha or a penalty the heuristic is no longer consistent; as in weighted A*, closed nodes
    are not reopened. ``penalty`` (o(n) per padded node, in cell-cost units) enters f only, or
    is accumulated into g when ``penalty_in_g``. ``los_early_exit`` stops at the first expanded
    node that sees the goal (code SAW_GOAL; the caller appends the goal).
    """
    n_nodes = free.shape[0]
    gr = goal // width
    gc = goal - gr * width
    sr = start // width
    sc = start - sr * width
    r_start = math.sqrt(float((sr - gr) ** 2 + (sc - gc) ** 2))
    wr = weight_ref // width
    wc = weight_ref - wr * width
    weighted = alpha_over_c2 != 0.0 and r_start > 0.0
    has_penalty = penalty.shape[0] > 0

    g = np.full(n_nodes, np.inf)
    closed = np.zeros(n_nodes, dtype=np.uint8)
    parent = np.empty(n_nodes, dtype=np.int32)
    # Lazy deletion keeps duplicates in the heap. Without reopening each expansion pushes at
    # most 8 entries, so 8 per node bounds it; np.empty only reserves the memory, a plan touches
    # the few pages it uses. (Growing the heap inside the loop instead halves the loop's speed:
    # arrays reassigned in the loop defeat numba's optimisations.)
    cap = 8 * n_nodes + 1
    hk = np.empty(cap, dtype=np.float64)
    hn = np.empty(cap, dtype=np.int32)
    tie = tie_break(n_nodes // width, width)
    offsets = _DROW * width + _DCOL

    g[start] = 0.0
    parent[start] = -1
    size = _push(hk, hn, 0, 0.0, start)
    expanded = 0
    best_r2 = (sr - gr) ** 2 + (sc - gc) ** 2 + 1
    code = NOT_FOUND
    end = -1
    while size > 0:
        node, size = _pop(hk, hn, size)
        if closed[node]:
            continue  # a stale duplicate (lazy deletion)
        closed[node] = 1
        expanded += 1
        if node == goal:
            code = REACHED_GOAL
            end = node
            break
        row = node // width
        col = node - row * width
        if los_early_exit:
            # Only nodes nearer the goal than every node tested so far are tested: the number
            # of line walks then grows with the path, not with the expansions. (The first node
            # to see the goal is almost always such a record.)
            r2 = (row - gr) ** 2 + (col - gc) ** 2
            if r2 < best_r2:
                best_r2 = r2
                if line_of_sight(free, width, col, row, gc, gr):
                    code = SAW_GOAL
                    end = node
                    break
        g_node = g[node]
        m = moves[node]
        for k in range(8):
            if (m >> k) & 1 == 0:
                continue
            nb = node + offsets[k]
            if closed[nb]:
                continue
            g_new = g_node + _STEP[k]
            if has_penalty and penalty_in_g:
                g_new += penalty[nb]
            if g_new < g[nb]:
                g[nb] = g_new
                parent[nb] = node
                nr = row + _DROW[k]
                nc = col + _DCOL[k]
                dr = abs(nr - gr)
                dc = abs(nc - gc)
                h = max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)
                f = g_new + tie * h
                if weighted:
                    er = nr - wr  # (er, ec) = (dr, dc) up to sign when weight_ref is the goal
                    ec = nc - wc
                    frac = (r_start - math.sqrt(float(er * er + ec * ec))) / r_start
                    frac = min(max(frac, 0.0), 1.0)
                    f += max(1.0 - alpha_over_c2 * frac, 0.0) * h
                else:
                    f += h
                if has_penalty and not penalty_in_g:
                    f += penalty[nb]
                size = _push(hk, hn, size, f, nb)
    if end < 0:
        return np.empty(0, dtype=np.int64), expanded, code
    count = 0
    n = end
    while n >= 0:
        count += 1
        n = parent[n]
    path = np.empty(count, dtype=np.int64)
    n = end
    for i in range(count - 1, -1, -1):
        path[i] = n
        n = parent[n]
    return path, expanded, code


@njit(cache=True)
def prune_path(free, width, path):
    """Line-of-sight pruning (string pulling) of a node path; keeps both end points.

    Walks the path once and keeps a node only when the next one is not visible from the last
    kept node, so every returned segment passes ``line_of_sight``.
    """
    n = path.shape[0]
    if n <= 2:
        return path.copy()
    keep = np.empty(n, dtype=np.int64)
    keep[0] = path[0]
    m = 1
    anchor = path[0]
    ar = anchor // width
    ac = anchor - ar * width
    for k in range(1, n - 1):
        nxt = path[k + 1]
        nr = nxt // width
        nc = nxt - nr * width
        if not line_of_sight(free, width, ac, ar, nc, nr):
            anchor = path[k]
            ar = anchor // width
            ac = anchor - ar * width
            keep[m] = anchor
            m += 1
    keep[m] = path[n - 1]
    return keep[: m + 1].copy()


@njit(cache=True)
def search(free, moves, width, start, goal, alpha_over_c2, penalty, penalty_in_g,
           los_early_exit, shorten, weight_ref):
    """``astar`` plus the goal appended after a line-of-sight exit and optional pruning, in one
    compiled call so the Python-side overhead per plan stays a single dispatch."""
    path, expanded, code = astar(free, moves, width, start, goal, alpha_over_c2, penalty,
                                 penalty_in_g, los_early_exit, weight_ref)
    if code == SAW_GOAL:
        full = np.empty(path.shape[0] + 1, dtype=np.int64)
        full[:-1] = path
        full[-1] = goal
        path = full
    if shorten and path.shape[0] > 2:
        path = prune_path(free, width, path)
    return path, expanded, code


@njit(cache=True)
def nearest_feature_distance(pts, feat_row, feat_col):
    """Min over ``pts`` ((M, 2) col, row in the padded frame) of the distance to the nearest
    blocked cell centre, using the feature transform (nearest blocked cell per cell) of the
    3x3 cells around each point."""
    rows = feat_row.shape[0]
    cols = feat_row.shape[1]
    best = np.inf
    for i in range(pts.shape[0]):
        x = pts[i, 0]
        y = pts[i, 1]
        c0 = int(np.floor(x + 0.5))
        r0 = int(np.floor(y + 0.5))
        for r in range(max(r0 - 1, 0), min(r0 + 2, rows)):
            for c in range(max(c0 - 1, 0), min(c0 + 2, cols)):
                d = math.hypot(x - feat_col[r, c], y - feat_row[r, c])
                if d < best:
                    best = d
    return best


@njit(cache=True)
def segments_visible(free, width, path) -> bool:
    """Does every consecutive pair of nodes of ``path`` pass ``line_of_sight``?"""
    for k in range(path.shape[0] - 1):
        a = path[k]
        b = path[k + 1]
        ar = a // width
        br = b // width
        if not line_of_sight(free, width, a - ar * width, ar, b - br * width, br):
            return False
    return True


@njit(cache=True)
def path_cells(nodes, width):
    """A path of padded flat nodes as (cols, rows) of the unpadded grid, and its segment lengths
    (``np.hypot`` of each step, as numpy computes them: the caller's ``seg.sum()`` is the path
    length bit for bit; numpy's own summation order, SIMD lanes included, is not rewritten
    here). One compiled pass: the numpy version took 4.7 us of a small map's 11 us plan."""
    n = len(nodes)
    cols = np.empty(n, np.int64)
    rows = np.empty(n, np.int64)
    for i in range(n):
        rows[i] = nodes[i] // width - 1
        cols[i] = nodes[i] % width - 1
    seg = np.empty(max(n - 1, 0), np.float64)
    for i in range(n - 1):
        seg[i] = np.hypot(float(cols[i + 1] - cols[i]), float(rows[i + 1] - rows[i]))
    return cols, rows, seg
