"""Occupancy grids: conversions, loaders for MovingAI and ROS maps, shapes, inflation."""

from __future__ import annotations

import numpy as np
import pytest

from dfcoa_net.maps import (
    MapError,
    OccupancyGrid,
    load_movingai_blocked,
    load_movingai_scen,
    load_ros_map,
)


def test_world_cell_round_trip():
    g = OccupancyGrid(np.zeros((20, 30), bool), 0.5, (-2.0, 1.0))
    assert (g.width_m, g.height_m) == (15.0, 10.0)
    cr = np.array([[0, 0], [29, 19], [7, 3]])
    xy = g.cell_to_world(cr)
    np.testing.assert_allclose(xy[0], [-1.75, 1.25])
    np.testing.assert_array_equal(g.world_to_cell(xy), cr)
    assert g.is_blocked_world(np.array([[-3.0, 2.0]]))[0]  # outside counts as blocked
    assert not g.is_blocked_world(np.array([[0.0, 2.0]]))[0]


def test_shapes_rasterise_and_row0_is_bottom():
    g = OccupancyGrid.from_shapes(10, 5, 0.5, rects=[(0, 0, 2, 1)], circles=[(8, 4, 0.6)],
                                  polygons=[[(4, 1), (6, 1), (5, 3)]])
    assert g.blocked.shape == (10, 20)
    assert g.blocked[0, 0] and not g.blocked[-1, 0]  # the rect is at the bottom (y small)
    assert g.is_blocked_world(np.array([[8.0, 4.0], [5.0, 1.5], [5.0, 4.5]])).tolist() == [
        True, True, False]


def test_distance_field_and_inflation():
    b = np.zeros((11, 11), bool)
    b[5, 5] = True
    g = OccupancyGrid(b, 0.1)
    assert g.distance_m[5, 5] == 0
    assert g.distance_m[5, 8] == pytest.approx(0.3)
    assert g.distance_m[0, 5] == pytest.approx(0.1)  # the border counts as an obstacle
    inf = g.inflate(0.2)
    assert inf.blocked[5, 7] and not inf.blocked[5, 8] and inf.blocked[6, 6]
    assert g.components[1] == 1


def test_movingai_orientation(shared_data):
    raw = load_movingai_blocked(shared_data / "movingai" / "maze-32-32-2.map")
    assert raw.shape == (32, 32)
    g = OccupancyGrid.from_movingai(shared_data / "movingai" / "maze-32-32-2.map", cell_m=1.0)
    np.testing.assert_array_equal(g.blocked, raw[::-1])
    rows = load_movingai_scen(shared_data / "movingai" / "maze-32-32-2-random-1.scen")
    assert rows and all(not raw[r["start"][1], r["start"][0]] for r in rows)


def test_ros_map(shared_data):
    g = load_ros_map(shared_data / "maps" / "roomba_lse_arena" / "lse_arena.yaml")
    assert g.blocked.shape == (60, 80) and g.resolution_m == pytest.approx(0.05)
    tb = load_ros_map(shared_data / "maps" / "turtlebot3_world" / "map.yaml")
    assert tb.origin_xy == (-10.0, -10.0)
    assert tb.is_blocked_world(np.array([[-9.9, -9.9]]))[0]  # unknown outside the arena


def test_bad_map_files(tmp_path):
    p = tmp_path / "x.map"
    p.write_text("type octile\nheight 2\nmap\n..\n..\n")
    with pytest.raises(MapError, match="height.*width"):
        load_movingai_blocked(p)
    y = tmp_path / "m.yaml"
    y.write_text("image: none.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="cannot read image"):
        load_ros_map(y)
    y.write_text("resolution: 0.05\n")
    with pytest.raises(MapError, match="'image' is missing"):
        load_ros_map(y)


def _ros(tmp_path, pixels: np.ndarray, mode: str | None, **meta):
    from PIL import Image

    Image.fromarray(pixels.astype(np.uint8), mode="L").save(tmp_path / "m.png")
    lines = ["image: m.png", "resolution: 0.1", "origin: [0, 0, 0]", "negate: 0",
             "occupied_thresh: 0.65", "free_thresh: 0.196", *(f"{k}: {v}" for k, v in meta.items())]
    if mode is not None:
        lines.append(f"mode: {mode}")
    (tmp_path / "m.yaml").write_text("\n".join(lines) + "\n")
    from dfcoa_net.maps import load_ros_map

    return load_ros_map(tmp_path / "m.yaml")


def test_ros_map_modes_as_map_server_reads_them(tmp_path):
    # one row: white (free), black (occupied), mid grey 205 (occupancy 0.2: unknown in trinary)
    px = np.array([[254, 0, 205]])
    tri = _ros(tmp_path, px, None)  # trinary is map_server's default
    assert tri.blocked[0].tolist() == [False, True, True] and tri.unknown[0].tolist() == [
        False, False, True] and tri.unknown_cells == 1
    scale = _ros(tmp_path, px, "scale")  # partly occupied, known
    assert scale.blocked[0].tolist() == [False, True, True] and scale.unknown_cells == 0
    raw = _ros(tmp_path, np.array([[0, 100, 255, 30]]), "raw")  # percent, 255 unknown
    assert raw.blocked[0].tolist() == [False, True, True, False]
    assert raw.unknown[0].tolist() == [False, False, True, False]
    with pytest.raises(MapError, match="mode"):
        _ros(tmp_path, px, "fancy")


def test_unknown_cells_are_no_obstacle_to_the_likelihood_field(tmp_path):
    from dfcoa_net.config import MclConfig
    from dfcoa_net.localization.likelihood_field import LikelihoodField

    # a 2 x 4 m map: an occupied wall along the left edge, unknown space filling the right half
    px = np.full((20, 40), 254)
    px[:, 0] = 0
    px[:, 20:] = 205
    grid = _ros(tmp_path, px, "trinary")
    field = LikelihoodField(grid, MclConfig())
    near_unknown = np.array([[1.85, 1.0]])  # 0.15 m from the unknown half, 1.8 m from the wall
    near_wall = np.array([[0.15, 1.0]])
    assert field.log_prob_at(near_wall)[0] > field.log_prob_at(near_unknown)[0]
    # the planner and the world still treat unknown as blocked
    assert grid.is_blocked_world(np.array([[3.0, 1.0]]))[0]
