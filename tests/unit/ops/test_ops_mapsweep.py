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
