"""The control chain's compiled kernels against plain numpy / Python references."""

import math

import numpy as np
import pytest

from dfcoa_net.config import FormationConfig, VfhConfig
from dfcoa_net.control import kernels
from dfcoa_net.control.neighbours import NeighbourDetector, beam_trig, scan_to_map
from dfcoa_net.control.squeeze import SlotSqueezer
from dfcoa_net.control.vfh import corridor_clearance, sector_centres, sector_of, swept_mask
from dfcoa_net.geometry import arc_poses, wrap_angle
from dfcoa_net.maps import OccupancyGrid

CFG = VfhConfig(profile="tuned")


@pytest.fixture(scope="module")
def grid():
    return OccupancyGrid.from_shapes(10, 10, 0.05, rects=[(0, 0, 10, 0.1), (0, 9.9, 10, 10),
                                                         (4.0, 3.0, 4.4, 7.0)])


def test_scan_endpoints_rotate_the_beam_table():
    rng = np.random.default_rng(0)
    r = rng.uniform(0.1, 9.0, 360).astype(np.float32)
    r[::17], r[5], r[9] = np.inf, np.nan, 0.0
    pose = np.array([2.0, -1.0, 2.9])
    pts, valid = scan_to_map(r, -math.pi, 2 * math.pi / 360, pose)
    ang = pose[2] - math.pi + 2 * math.pi / 360 * np.arange(360)
    ok = np.isfinite(r) & (r > 0)
    np.testing.assert_array_equal(valid, ok)
    rr = r[ok].astype(float)
    np.testing.assert_allclose(pts[ok], np.column_stack([2.0 + rr * np.cos(ang[ok]),
                                                         -1.0 + rr * np.sin(ang[ok])]),
                               atol=1e-12)
    assert np.isnan(pts[~ok]).all()


def _reference_clusters(r, pts, member, full_circle, gap_m):
    """Plain Python: clusters of consecutive members over the beams with dropouts removed,
    broken by a Euclidean step over ``gap_m`` or a non-member, wrapping on a full circle."""
    seq = [b for b in range(len(r)) if not math.isnan(r[b])]
    m = len(seq)

    def linked(q):
        a, b = seq[q], seq[(q + 1) % m]
        return bool(member[a] and member[b] and np.hypot(*(pts[b] - pts[a])) <= gap_m)

    links = [linked(q) for q in range(m)]
    if not full_circle:
        links[-1] = False
    if all(links):
        links[-1] = False
    start = (links.index(False) + 1) % m
    clusters, cur = [], []
    for q in range(m):
        b = seq[(start + q) % m]
        if member[b]:
            cur.append(b)
        if not (member[b] and links[(start + q) % m]) and cur:
            clusters.append(cur)
            cur = []
    return clusters


@pytest.mark.parametrize("seed", range(6))
def test_classification_matches_a_plain_clustering(grid, seed):
    rng = np.random.default_rng(seed)
    n = 360
    inc = 2 * math.pi / n
    pose = np.array([2.0, 5.0, rng.uniform(-math.pi, math.pi)])
    r = np.full(n, np.inf, dtype=np.float32)
    for _ in range(5):  # arcs of random ranges: robots, boxes, clutter
        a, span = rng.integers(0, n), rng.integers(1, 40)
        r[(a + np.arange(span)) % n] = rng.uniform(0.4, 3.0) + rng.normal(0, 0.02, span)
    r[rng.random(n) < 0.05] = np.nan
    det = NeighbourDetector(grid, CFG, 0.25).detect(r, -math.pi, inc, pose)
    pts, valid = scan_to_map(r, -math.pi, inc, pose)
    member = np.zeros(n, dtype=bool)
    member[valid] = grid.distance_at(pts[valid]) > CFG.unexplained_m
    np.testing.assert_array_equal(det.points_map, pts[valid])
    robots, unknown = [], []
    if member.any():
        for cl in _reference_clusters(r, pts, member, True, CFG.cluster_gap_m):
            p = pts[cl]
            ext = max(np.hypot(*(p - p[0]).T).max(), np.hypot(*(p - p[-1]).T).max())
            is_robot = ext <= CFG.robot_cluster_max_m and len(cl) >= CFG.min_cluster_beams
            (robots if is_robot else unknown).append(cl)
    assert len(det.neighbours) == len(robots)
    np.testing.assert_array_equal(np.flatnonzero(det.robot_beams),
                                  sorted(b for cl in robots for b in cl))
    ref_unknown = pts[[b for cl in unknown for b in cl]].reshape(-1, 2)
    np.testing.assert_array_equal(det.unknown_points, ref_unknown)
    for c, cl in zip(det.neighbours, robots, strict=True):
        # the fit starts at the pushed-back mean and may move at most one radius from it
        mean = pts[cl].mean(axis=0)
        ray = (mean - pose[:2]) / np.linalg.norm(mean - pose[:2])
        assert np.linalg.norm(c - (mean + 0.25 * ray)) <= 0.25 + 1e-12


def test_circle_fit_recovers_a_centre():
    t = np.linspace(-1.2, 1.2, 25)
    pts = np.column_stack([3.0 - 0.25 * np.cos(t), 1.0 + 0.25 * np.sin(t)])
    c = kernels._fit_circle(pts, np.arange(25), 0.0, 1.0, 0.25, 3)
    np.testing.assert_allclose(c, (3.0, 1.0), atol=1e-3)


def _rand_points(rng, n, spread=2.0):
    return rng.uniform(-spread, spread, (n, 2))


def test_histogram_and_repulsion_match_bincount():
    rng = np.random.default_rng(1)
    pts, nb = _rand_points(rng, 300, 5.0), _rand_points(rng, 6, 4.0)
    n = 25
    d = np.hypot(pts[:, 0], pts[:, 1])
    sel = (d <= 3.5) & (d > 0)
    k = sector_of(np.arctan2(pts[sel, 1], pts[sel, 0]), n)
    ref = np.bincount(k, weights=1.0 / d[sel] ** 2, minlength=n)
    h = kernels.polar_histogram(pts, n, 3.5)
    np.testing.assert_allclose(h, ref, rtol=1e-13)
    dn = np.hypot(nb[:, 0], nb[:, 1])
    kn = sector_of(np.arctan2(nb[:, 1], nb[:, 0]), n)
    rep = np.bincount(kn[dn < 3.0], weights=2.0 * (3.0 - dn[dn < 3.0]), minlength=n)
    np.testing.assert_allclose(kernels.add_repulsion(h, nb, 3.0, 2.0), h + rep, rtol=1e-13)


def _numpy_swept(pts, centres, radius, reach):
    d = np.hypot(pts[:, 0], pts[:, 1])
    pts = pts[(d <= reach + radius) & (d > 0.0)]
    c, s = np.cos(centres)[:, None], np.sin(centres)[:, None]
    x = c * pts[None, :, 0] + s * pts[None, :, 1]
    y = c * pts[None, :, 1] - s * pts[None, :, 0]
    hit = (np.abs(y) < radius) & (x > 0.0)
    return (hit & (x - np.sqrt(np.maximum(radius**2 - y * y, 0.0)) < reach)).any(axis=1)


@pytest.mark.parametrize("seed", range(4))
def test_swept_mask_and_static_sweep_match_numpy(seed):
    rng = np.random.default_rng(seed)
    pts, nb = _rand_points(rng, 150), _rand_points(rng, 3)
    centres = sector_centres(36)
    ref = _numpy_swept(pts, centres, 0.35, 0.9)
    np.testing.assert_array_equal(swept_mask(pts, 36, 0.35, 0.9), ref)
    keep = ~(((pts[:, None, :] - nb[None, :, :]) ** 2).sum(axis=-1) < 0.5**2).any(axis=1)
    ref_static = _numpy_swept(pts[keep], centres, 0.35, 0.9)
    for k in range(36):
        got = kernels.static_sweep_hits(pts, nb, 0.5**2, math.cos(centres[k]),
                                        math.sin(centres[k]), 0.35, 0.35**2, 0.9, 1.25)
        assert got == ref_static[k]


def test_select_direction_is_the_first_argmin_over_free_sectors():
    rng = np.random.default_rng(5)
    n = 25
    centres = sector_centres(n)
    for _ in range(30):
        h, free = rng.random(n) * 3, rng.random(n) < 0.6
        goal, th = rng.uniform(-4, 4, 2)
        j = h + 5 * np.abs(wrap_angle(centres - goal)) + 2 * np.abs(wrap_angle(centres - th))
        k = kernels.select_direction(h, free, centres, goal, th, 1.0, 5.0, 2.0)
        assert k == (int(np.argmin(np.where(free, j, np.inf))) if free.any() else -1)


def test_corridor_gap_and_near_points_match_numpy():
    rng = np.random.default_rng(6)
    pts = _rand_points(rng, 200)
    for direction in rng.uniform(-math.pi, math.pi, 10):
        c, s = math.cos(direction), math.sin(direction)
        x, y = c * pts[:, 0] + s * pts[:, 1], c * pts[:, 1] - s * pts[:, 0]
        sel = (x > 0) & (np.abs(y) < 0.35)
        ref = np.min(x[sel] - np.sqrt(np.maximum(0.25**2 - y[sel] ** 2, 0.0)))
        assert corridor_clearance(pts, direction, 0.35, 0.25) == pytest.approx(ref, abs=1e-15)
        sel = (x > 0) & (np.abs(y) < 0.6)
        gap = np.min(np.hypot(x[sel], y[sel])) - 0.5 if sel.any() else math.inf
        assert kernels.neighbour_gap(pts, c, s, 0.6, 0.5) == pytest.approx(gap, abs=1e-15)
    d = np.hypot(pts[:, 0], pts[:, 1])
    near, d_min = kernels.near_points(pts, 1.0)
    np.testing.assert_array_equal(near, pts[d < 1.0])
    assert d_min == d.min()
    assert kernels.near_points(np.zeros((0, 2)), 1.0)[1] == math.inf


def test_relative_drops_non_finite_rows_and_reframe_is_rigid():
    p = np.array([[1.0, 2.0], [np.nan, 1.0], [3.0, np.inf], [-1.0, 0.5]])
    np.testing.assert_array_equal(kernels.relative(p, 1.0, 1.0), [[0.0, 1.0], [-2.0, -0.5]])
    rng = np.random.default_rng(7)
    pts = _rand_points(rng, 20)
    d = 0.7
    out = kernels.reframe(pts, 0.5, -0.2, 1.5, 2.0, math.cos(d), math.sin(d))
    rot = np.array([[math.cos(d), -math.sin(d)], [math.sin(d), math.cos(d)]])
    np.testing.assert_allclose(out, (pts - [0.5, -0.2]) @ rot.T + [1.5, 2.0], atol=1e-14)


def test_squeeze_index_matches_the_numpy_search(grid):
    cfg = FormationConfig()
    sq = SlotSqueezer(grid, 0.25, cfg)
    taus = np.linspace(0.0, cfg.squeeze_horizon_s, cfg.squeeze_samples)
    kappas = np.linspace(1.0, cfg.squeeze_min_factor, cfg.squeeze_steps)
    rng = np.random.default_rng(8)
    for _ in range(40):
        vl = np.array([rng.uniform(1, 5), rng.uniform(2, 8), rng.uniform(-1, 1)])
        twist = np.array([rng.uniform(0, 0.6), rng.uniform(-0.3, 0.3)])
        slot = np.array([rng.uniform(-1, 1), rng.choice([-1.0, 1.0])])
        path = arc_poses(vl, twist, taus)
        c, s = np.cos(path[:, 2])[:, None], np.sin(path[:, 2])[:, None]
        sy = slot[1] * kappas
        tx = path[:, 0, None] + c * slot[0] - s * sy[None, :]
        ty = path[:, 1, None] + s * slot[0] + c * sy[None, :]
        clear = grid.distance_at(np.stack([tx, ty], axis=-1)) - 0.5 * grid.resolution_m
        ok = np.all(clear >= 0.25 + cfg.squeeze_margin_m, axis=0)
        k = np.argmax(ok) if ok.any() else np.argmax(clear.min(axis=0))
        np.testing.assert_array_equal(sq.slot(slot, vl, twist), [slot[0], slot[1] * kappas[k]])


def test_beam_trig_and_warmup():
    c, s = beam_trig(4, 0.5, 0.25)
    np.testing.assert_allclose(c, np.cos(0.5 + 0.25 * np.arange(4)))
    np.testing.assert_allclose(s, np.sin(0.5 + 0.25 * np.arange(4)))
    kernels.warmup()
