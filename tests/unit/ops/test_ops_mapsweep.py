"""A map sweep's settings: ``[maps] overrides`` reach every run, and a wrong one is refused
before any run with the field named."""

from __future__ import annotations

import pytest

from dfcoa_net.config import ExperimentConfig
from dfcoa_net.ops.mapsweep import run_map_sweep


def test_a_wrong_override_names_the_field_before_any_run(tmp_path):
    exp = ExperimentConfig(name="x", maps={"random": 1, "overrides": {"controller.nonsense": 1}})
    with pytest.raises(ValueError, match=r"\[maps\] overrides: controller.nonsense: Extra"):
        run_map_sweep(exp, tmp_path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_overrides_reach_every_run(tmp_path):
    from dfcoa_net.loader import load_scenario

    exp = ExperimentConfig(name="x", duration_s=5.0, maps={
        "random": 1, "densities": [0.05], "overrides": {"goal_wait_s": 42.0,
                                                        "controller.k1": 2.5}})
    rows = run_map_sweep(exp, tmp_path, tmp_path / "out")
    sc, _ = load_scenario(tmp_path / "out" / rows[0]["map"] / "4a" / "scenario.toml")
    assert (sc.goal_wait_s, sc.controller.k1, sc.duration_s) == (42.0, 2.5, 5.0)


def test_a_small_real_map_gets_a_formation_that_fits_and_a_mission_worth_the_name(
        shared_data):
    """The roomba arena (about 4 x 3 m): the 2 m formation has no room anywhere; shrunk, it
    fits at both ends of a mission half as long as the map's reach, with room between the
    bodies. Eight robots of 0.25 m have no such mission there, which the error says."""
    import numpy as np

    from dfcoa_net.config import MapConfig
    from dfcoa_net.control.formation import formation_gap
    from dfcoa_net.loader import load_scenario, resolve_scenario
    from dfcoa_net.maps import grid_from_config
    from dfcoa_net.ops.mapsweep import MIN_GAP_M, scenario_on

    arena = MapConfig(source="ros", path=str(
        shared_data / "maps" / "roomba_lse_arena" / "lse_arena.yaml"))
    base, _ = load_scenario(resolve_scenario("scenario1"))
    sc = scenario_on(base, "ros", arena, 4, np.random.default_rng(2))
    grid = grid_from_config(sc.map)
    assert sc.formation.width_m < base.formation.width_m
    assert formation_gap(sc) >= MIN_GAP_M
    assert np.hypot(*np.subtract(sc.start, sc.goal)) >= 0.4 * max(grid.width_m, grid.height_m)
    with pytest.raises(ValueError, match="no room for a formation of 8 robots"):
        scenario_on(base, "ros", arena, 8, np.random.default_rng(2))
