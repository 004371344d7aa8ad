"""Formation geometry (paper Eq. 3-5, 30): shapes, centroid, spacing, ordering, slot targets."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dfcoa_net.config import FormationConfig
from dfcoa_net.control.formation import rectangle_polar, slot_offsets, slot_targets

SHAPES = ["rectangle", "line", "column", "wedge", "diamond", "circle", "grid"]


def _min_pair(off: np.ndarray) -> float:
    d = np.linalg.norm(off[:, None, :] - off[None, :, :], axis=-1)
    return float(d[np.triu_indices(len(off), 1)].min())


def test_rectangle_is_paper_eq3_eq4():
    cfg = FormationConfig(shape="rectangle", width_m=2.0, length_m=3.0)
    off = slot_offsets(cfg)
    theta, d = rectangle_polar(2.0, 3.0)
    assert theta == pytest.approx(math.atan(2.0 / 3.0))
    assert d == pytest.approx(math.hypot(1.0, 1.5))
    # Eq. (4) at theta_c = 0: front-left, front-right, rear-left, rear-right
    phis = [theta, -theta, math.pi - theta, math.pi + theta]
    expected = np.array([[d * math.cos(p), d * math.sin(p)] for p in phis])
    np.testing.assert_allclose(off, expected, atol=1e-12)
    assert _min_pair(off) == pytest.approx(2.0)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("n", range(1, 13))
def test_centroid_and_spacing(shape, n):
    cfg = FormationConfig(shape=shape, n_agents=n, spacing_m=1.5, width_m=2.0, length_m=2.5)
    off = slot_offsets(cfg)
    assert off.shape == (n, 2)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)
    if n == 1:
        return
    m = _min_pair(off)
    if shape == "rectangle":
        lo = 2.0 if n == 2 else min(2.0, 2.5)
        assert m >= lo - 1e-9
        if n % 2 == 0:
            assert m == pytest.approx(lo)
    else:
        assert m == pytest.approx(1.5)


def test_orderings_documented():
    f = lambda shape, n: slot_offsets(FormationConfig(shape=shape, spacing_m=1.0), n)  # noqa: E731
    line = f("line", 3)
    assert list(line[:, 1]) == [1.0, 0.0, -1.0] and np.all(line[:, 0] == 0)
    col = f("column", 3)
    assert list(col[:, 0]) == [1.0, 0.0, -1.0] and np.all(col[:, 1] == 0)
    wedge = f("wedge", 5)
    assert wedge[0, 0] == wedge[:, 0].max() and wedge[0, 1] == 0  # apex in front
    assert wedge[1, 1] > 0 > wedge[2, 1]  # left arm, then right arm
    dia = f("diamond", 4)
    np.testing.assert_allclose(dia, np.array([[1, 0], [0, 1], [0, -1], [-1, 0]]) / math.sqrt(2),
                               atol=1e-12)
    circ = f("circle", 6)
    assert circ[0, 1] == pytest.approx(0) and circ[0, 0] > 0 and circ[1, 1] > 0  # front, CCW
    grid = f("grid", 4)
    np.testing.assert_allclose(grid, [[0.5, 0.5], [0.5, -0.5], [-0.5, 0.5], [-0.5, -0.5]])


def test_ordering_is_stable():
    cfg = FormationConfig(shape="diamond", n_agents=9)
    np.testing.assert_array_equal(slot_offsets(cfg), slot_offsets(cfg))


@given(x=st.floats(-50, 50), y=st.floats(-50, 50), th=st.floats(-4, 4))
def test_slot_targets_rigid_transform(x, y, th):
    off = slot_offsets(FormationConfig(shape="rectangle"))
    tgt = slot_targets(np.array([x, y, th]), off)
    # Eq. 30: x_v + d_a cos(phi_a + theta_v), y_v + d_a sin(phi_a + theta_v)
    d_a = np.hypot(off[:, 0], off[:, 1])
    phi = np.arctan2(off[:, 1], off[:, 0])
    np.testing.assert_allclose(tgt[:, 0], x + d_a * np.cos(phi + th), atol=1e-9)
    np.testing.assert_allclose(tgt[:, 1], y + d_a * np.sin(phi + th), atol=1e-9)
    np.testing.assert_allclose(tgt.mean(axis=0), [x, y], atol=1e-9)  # X_c* = VL position
    one = slot_targets(np.array([x, y, th]), off[0])
    np.testing.assert_allclose(one, tgt[0])


def test_rejects_empty():
    with pytest.raises(ValueError):
        slot_offsets(FormationConfig(), 0)


def test_formation_gap_is_the_smallest_space_between_two_bodies_on_their_slots():
    from dfcoa_net.config import Scenario
    from dfcoa_net.control.formation import formation_gap

    sc = Scenario(name="t", start=(0.0, 0.0), goal=(1.0, 0.0))
    r = sc.robot.body_radius_m
    assert formation_gap(sc) == pytest.approx(_min_pair(slot_offsets(sc.formation)) - 2 * r)
    tight = sc.with_overrides(**{"formation.width_m": 0.8, "formation.length_m": 0.8})
    assert formation_gap(tight) == pytest.approx(0.8 - 2 * r)
    assert formation_gap(sc.with_overrides(**{"formation.n_agents": 1})) == math.inf
