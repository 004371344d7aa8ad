"""Formation geometry: slot offsets in the virtual-leader frame and their map-frame targets.

Owns the paper's formation definition (Eq. 3-5: the rectangle with theta_i = atan(w/l),
d_i = w / (2 sin theta_i)) generalised to any N and six further shapes, and the slot target of
Algorithm 2 / Eq. 30, p_i* = p_v + R(theta_v) s_i (docs/design.md section 6).

Conventions, shared by every shape:

* an offset is ``(s_x, s_y)``: s_x forward along the VL heading, s_y to the left;
* the offsets' centroid is the VL origin, so the desired formation centroid X_c* equals the VL
  position (section 7 metrics rely on this);
* the minimum pairwise distance is ``spacing_m`` (rectangle: ``min(width_m, length_m)`` for an
  even N >= 4; see ``_rectangle`` for odd N);
* row i of the returned array is agent i + 1, and the order is fixed per shape (documented in
  each builder) so an agent's slot never depends on anything but (shape, N, sizes).
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import FormationConfig, Scenario

# Half-angle of the wedge arms. 45 deg keeps the two arms' first robots 2 s sin(45 deg) = 1.41 s
# apart, so the along-arm spacing s stays the minimum pairwise distance.
_WEDGE_HALF_ANGLE_RAD = math.pi / 4


def slot_offsets(cfg: FormationConfig, n: int | None = None) -> np.ndarray:
    """(N, 2) slot offsets ``(s_x, s_y)`` in the VL frame for ``cfg.shape``; N = n or n_agents."""
    n = cfg.n_agents if n is None else int(n)
    if n < 1:
        raise ValueError("a formation needs at least one agent")
    builders = {
        "rectangle": lambda: _rectangle(n, cfg.width_m, cfg.length_m),
        "line": lambda: _line(n, cfg.spacing_m),
        "column": lambda: _line(n, cfg.spacing_m)[:, ::-1].copy(),  # in file, agent 1 in front
        "wedge": lambda: _wedge(n, cfg.spacing_m),
        "diamond": lambda: _diamond(n, cfg.spacing_m),
        "circle": lambda: _circle(n, cfg.spacing_m),
        "grid": lambda: _grid(n, cfg.spacing_m),
    }
    off = builders[cfg.shape]()
    # Every builder is centred again here so the centroid is exactly the VL origin.
    off = off - off.mean(axis=0)
    off[np.abs(off) < 1e-12] = 0.0
    return off


def formation_gap(scenario: Scenario) -> float:
    """The smallest body-to-body gap between two robots on their nominal slots (inf for one
    robot): what the safety layer's neighbour thresholds must not exceed."""
    off = slot_offsets(scenario.formation)
    if len(off) < 2:
        return math.inf
    d = np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1))
    return float(d[np.triu_indices(len(off), 1)].min() - 2 * scenario.robot.body_radius_m)


def slot_targets(vl_pose: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Map-frame slot targets p_v + R(theta_v) s_i (Eq. 30) for (N, 2) or (2,) offsets."""
    vl_pose = np.asarray(vl_pose, dtype=float)
    s = np.asarray(offsets, dtype=float)
    c, sn = math.cos(vl_pose[2]), math.sin(vl_pose[2])
    if s.shape == (2,):  # one agent's slot, every tick: plain floats, the same arithmetic
        px, py, sx, sy = float(vl_pose[0]), float(vl_pose[1]), float(s[0]), float(s[1])
        return np.array([px + c * sx - sn * sy, py + sn * sx + c * sy])
    x = vl_pose[0] + c * s[..., 0] - sn * s[..., 1]
    y = vl_pose[1] + sn * s[..., 0] + c * s[..., 1]
    return np.stack([x, y], axis=-1)


def rectangle_polar(width_m: float, length_m: float) -> tuple[float, float]:
    """Paper Eq. (3): (theta_i, d_i) of the front-left corner of the w x l rectangle."""
    theta = math.atan(width_m / length_m)
    return theta, width_m / (2.0 * math.sin(theta))


# --------------------------------------------------------------------------- shape builders
def _rectangle(n: int, w: float, l: float) -> np.ndarray:
    """The paper's rectangle; for N != 4 a two-column grid (columns w apart, rows l apart).

    N = 4 is Eq. (3)-(4) literally: the corners d_i (cos phi, sin phi) at phi = theta_i,
    -theta_i, pi - theta_i, pi + theta_i, i.e. agent 1 front-left, 2 front-right, 3 rear-left,
    4 rear-right. Other N continue the same pattern row by row, front to back, left before
    right; an odd N puts its last agent alone on the centre line of the last row. N = 1 sits on
    the VL, N = 2 is the front pair abreast.
    """
    if n == 1:
        return np.zeros((1, 2))
    theta, d = rectangle_polar(w, l)
    half_w, half_l = d * math.sin(theta), d * math.cos(theta)  # = w/2, l/2 (Eq. 4 at theta_c=0)
    rows = (n + 1) // 2
    out = np.zeros((n, 2))
    for i in range(n):
        r = i // 2
        out[i, 0] = (rows - 1 - 2 * r) * half_l  # rows l apart, front first
        last_alone = n % 2 == 1 and i == n - 1
        out[i, 1] = 0.0 if last_alone else (half_w if i % 2 == 0 else -half_w)
    return out


def _line(n: int, s: float) -> np.ndarray:
    """Abreast, perpendicular to the VL heading; agent 1 leftmost, then to the right."""
    y = s * ((n - 1) / 2.0 - np.arange(n))
    return np.stack([np.zeros(n), y], axis=1)


def _wedge(n: int, s: float) -> np.ndarray:
    """A V pointing forward: agent 1 at the apex, then alternately left and right arm, each
    new pair one spacing further back along its arm."""
    out = np.zeros((n, 2))
    c, sn = math.cos(_WEDGE_HALF_ANGLE_RAD), math.sin(_WEDGE_HALF_ANGLE_RAD)
    for i in range(1, n):
        j = (i + 1) // 2
        side = 1.0 if i % 2 == 1 else -1.0
        out[i] = (-j * s * c, side * j * s * sn)
    return out


def _diamond(n: int, s: float) -> np.ndarray:
    """A square lattice of pitch s turned 45 deg, filled ring by ring (L1 rings) from the centre.

    The lattice is the odd sublattice {(a, b) p : a + b odd} with p = s / sqrt(2), so N = 4 is the
    classic front / left / right / rear diamond and N = 16 the next full diamond. Inside a ring
    agents go from the front tip backwards, left before right, so a partly filled ring stays
    left/right symmetric as far as it can.
    """
    p = s / math.sqrt(2.0)
    pts: list[tuple[float, float, float, float]] = []  # (ring, |angle|, -angle, ...) keys
    ring = 1
    while len(pts) < n:
        for a in range(-ring, ring + 1):
            for b in (ring - abs(a), -(ring - abs(a))):
                ang = math.atan2(b, a)
                pts.append((ring, round(abs(ang), 12), -ang, a * p, b * p))
                if b == 0:
                    break  # the tips have a single b
        ring += 2
    pts.sort()
    return np.array([(x, y) for *_, x, y in pts[:n]], dtype=float).reshape(n, 2)


def _circle(n: int, s: float) -> np.ndarray:
    """Evenly on a circle whose chord between neighbours is s; agent 1 in front, then CCW."""
    if n == 1:
        return np.zeros((1, 2))
    radius = s / (2.0 * math.sin(math.pi / n))
    ang = 2.0 * math.pi * np.arange(n) / n
    return radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _grid(n: int, s: float) -> np.ndarray:
    """A near-square grid, ceil(sqrt N) columns, pitch s: rows front to back, each left to
    right; a partial last row is centred laterally."""
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    out = np.zeros((n, 2))
    for i in range(n):
        r, c = divmod(i, cols)
        in_row = cols if r < rows - 1 else n - cols * (rows - 1)
        out[i, 0] = ((rows - 1) / 2.0 - r) * s
        out[i, 1] = ((in_row - 1) / 2.0 - c) * s
    return out


def column_offsets(offsets: np.ndarray, spacing_m: float) -> np.ndarray:
    """Each slot's place in a column on the VL's path: slots in order front to back (then
    left to right), ``spacing_m`` apart, centred on the VL (the formation files in)."""
    offs = np.asarray(offsets, dtype=float)
    order = np.lexsort((-offs[:, 1], -offs[:, 0]))  # by x descending, then y descending
    rank = np.empty(len(offs), dtype=int)
    rank[order] = np.arange(len(offs))
    return np.column_stack([((len(offs) - 1) / 2.0 - rank) * spacing_m, np.zeros(len(offs))])


def adapted_offsets(offsets: np.ndarray, column: np.ndarray, lateral_scale, column_share):
    """The slots of an adapting formation: scaled across by ``lateral_scale``, then blended
    into ``column`` by ``column_share``; scalars give (N, 2), (T,) arrays give (T, N, 2)."""
    k = np.asarray(lateral_scale, dtype=float)[..., None, None]
    b = np.asarray(column_share, dtype=float)[..., None, None]
    scaled = np.asarray(offsets, dtype=float) * np.stack([np.ones_like(k[..., 0]),
                                                          k[..., 0]], axis=-1)
    return (1.0 - b) * scaled + b * np.asarray(column, dtype=float)
