"""A recording carries the files its run was started from: the scenario and its map, which
come back out as a run directory that loads the same grid."""

from __future__ import annotations

import numpy as np
from smallworld import small_scenario

from dfcoa_net.loader import load_scenario
from dfcoa_net.maps import grid_from_config
from dfcoa_net.rundir.files import mission_files, scenario_toml, unpack_mission


def test_a_ros_map_travels_with_its_image_and_loads_the_same_grid(tmp_path, shared_data):
    yaml_path = shared_data / "maps" / "nav2_depot" / "depot.yaml"
    sc = small_scenario(map={"source": "ros", "path": str(yaml_path)})
    files = mission_files(sc)
    assert set(files) == {"scenario.toml", "map/depot.yaml", "map/depot.pgm"}
    out = tmp_path / "from-mcap"
    toml = unpack_mission(files, out)
    back, base = load_scenario(toml)
    assert back.map.path.endswith("depot.yaml") and str(out) in back.map.path
    a, b = grid_from_config(sc.map, "."), grid_from_config(back.map, base)
    assert np.array_equal(a.blocked, b.blocked) and a.origin_xy == b.origin_xy
    assert back.model_dump(exclude={"map"}) == sc.model_dump(exclude={"map"})


def test_a_shapes_map_is_in_the_scenario_alone(tmp_path):
    sc = small_scenario()
    files = mission_files(sc)
    assert list(files) == ["scenario.toml"]
    assert files["scenario.toml"].decode() == scenario_toml(sc)


def test_an_attachment_cannot_write_outside_the_run_directory(tmp_path):
    import pytest

    with pytest.raises(ValueError, match="inside the run directory"):
        unpack_mission({"../evil.toml": b"x"}, tmp_path / "run")
    assert not (tmp_path / "evil.toml").exists()
