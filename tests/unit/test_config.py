"""Scenario loading: bundled files validate; bad files name the file, the field and the reason."""

from __future__ import annotations

import math

import pytest

from dfcoa_net.config import ConfigError, Scenario, VfhConfig
from dfcoa_net.loader import bundled_scenarios, load_scenario, resolve_scenario


def test_bundled_scenarios_load(configs_dir):
    names = bundled_scenarios()
    assert {"scenario1", "scenario2"} <= set(names)
    s1, _ = load_scenario(configs_dir / "scenario1.toml")
    assert s1.start == (7.0, 6.0) and s1.goal == (30.0, 12.0)
    assert (s1.controller.k1, s1.controller.k2, s1.controller.tracking_offset_m) == (2.8, 0.7, 0.98)
    assert (s1.leader.lookahead_m, s1.leader.max_angular_speed_radps) == (0.3, 3.5)
    s2, _ = load_scenario(configs_dir / "scenario2.toml")
    assert s2.start == (31.0, 4.0) and s2.goal == (20.55, 27.0)
    assert (s2.leader.lookahead_m, s2.leader.max_angular_speed_radps) == (0.9, 1.5)
    assert s2.disturbances[0].agent == 1 and s2.disturbances[0].t_end_s == 18.0


def test_paper_vfh_profile_is_table2():
    v = VfhConfig(profile="paper")
    assert (v.num_sectors, v.threshold_low, v.threshold_high) == (25, 5.0, 20.0)
    assert (v.d_safe_m, v.repulsive_gain, v.distance_limit_m) == (8.5, 3.5, 3.5)
    tuned = VfhConfig(profile="tuned", d_safe_m=2.0)
    assert tuned.d_safe_m == 2.0 and tuned.num_sectors != 25


def test_mcl_defaults_are_algorithm3():
    m = Scenario(name="x", start=(0, 0), goal=(1, 1)).mcl
    assert (m.particle_min, m.particle_max, m.num_beams) == (50, 5000, 120)
    assert m.measurement_noise_m == 0.25 and m.max_likelihood_distance_m == 3.5
    assert (m.z_hit, m.z_rand) == (0.97, 0.03)
    assert m.motion_noise == (0.25, 0.25, 0.2, 0.2)
    assert m.update_thresholds == (0.01, 0.01, 0.1)
    assert m.initial_cov_diag == (0.05, 0.05, 0.05)


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


def test_unknown_field_names_file_and_field(tmp_path):
    p = _write(tmp_path, 'name="b"\nstart=[1,1]\ngoal=[2,2]\n[leader]\ndesired_sped_mps=0.3\n')
    with pytest.raises(ConfigError) as ei:
        load_scenario(p)
    msg = str(ei.value)
    assert str(p) in msg and "leader.desired_sped_mps" in msg and "Extra inputs" in msg


def test_bad_value_names_reason(tmp_path):
    p = _write(tmp_path, 'name="b"\nstart=[1,1]\ngoal=[2,2]\n[lidar]\nrange_max_m=-1\n')
    with pytest.raises(ConfigError, match=r"lidar\.range_max_m: Input should be greater than 0"):
        load_scenario(p)


def test_cross_field_checks(tmp_path):
    p = _write(tmp_path, 'name="b"\nstart=[1,1]\ngoal=[2,2]\n[mcl]\nparticle_min=600\n')
    with pytest.raises(ConfigError, match="particle_min must not exceed particle_max|initial"):
        load_scenario(p)
    p = _write(tmp_path, 'name="b"\nstart=[1,1]\ngoal=[2,2]\n[[disturbances]]\nagent=9\n')
    with pytest.raises(ConfigError, match=r"disturbances\.0\.agent: no agent 9"):
        load_scenario(p)


def test_not_toml_and_missing(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(_write(tmp_path, "name = = 3"))
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not a bundled scenario"):
        resolve_scenario("no-such-scenario")


def test_overrides_validate():
    s = Scenario(name="x", start=(0, 0), goal=(1, 1))
    assert s.with_overrides(**{"formation.n_agents": 8}).formation.n_agents == 8
    with pytest.raises(ValueError):
        s.with_overrides(**{"formation.n_agents": 0})
    assert math.isclose(s.with_overrides(dt_s=0.05).dt_s, 0.05)


def test_faults_parse_and_reject_bad_targets(tmp_path):
    p = _write(tmp_path, 'name="f"\nstart=[1,1]\ngoal=[2,2]\n'
                         '[[faults]]\nkind="kill"\ntarget="agent2"\nat_s=30\n'
                         '[[faults]]\nkind="delay"\ntarget="agent1"\nat_s=10\nuntil_s=60\n'
                         'delay_ms=200\njitter_ms=50\n')
    sc, _ = load_scenario(p)
    assert [f.kind for f in sc.faults] == ["kill", "delay"]
    assert sc.faults[1].delay_ms == 200 and sc.faults[1].until_s == 60
    p = _write(tmp_path, 'name="f"\nstart=[1,1]\ngoal=[2,2]\n'
                         '[[faults]]\nkind="kill"\ntarget="robot7"\nat_s=30\n')
    with pytest.raises(ConfigError, match=r"faults\.0\.target: String should match"):
        load_scenario(p)


def test_switching_vfh_profile_keeps_values_set_on_top():
    s = Scenario(name="x", start=(0, 0), goal=(1, 1), vfh={"profile": "paper", "alpha": 3.0})
    t = s.with_overrides(**{"vfh.profile": "tuned"})
    assert t.vfh.profile == "tuned" and t.vfh.num_sectors == VfhConfig(profile="tuned").num_sectors
    assert t.vfh.d_safe_m == VfhConfig(profile="tuned").d_safe_m
    assert t.vfh.alpha == 3.0  # set on top of the old profile: kept


def test_unknown_vfh_profile_is_one_clear_error(tmp_path):
    p = _write(tmp_path, 'name="b"\nstart=[1,1]\ngoal=[2,2]\n[vfh]\nprofile="fast"\n')
    with pytest.raises(ConfigError) as ei:
        load_scenario(p)
    lines = str(ei.value).splitlines()
    assert len(lines) == 1 and "vfh.profile" in lines[0] and "'paper' or 'tuned'" in lines[0]


def test_a_scenario_extends_another_and_changes_only_what_it_sets(tmp_path, configs_dir):
    from dfcoa_net.loader import _read_toml

    s1, _ = load_scenario(configs_dir / "scenario1.toml")
    (tmp_path / "base.toml").write_text(
        'extends = "scenario1"\nduration_s = 50.0\n[formation]\nn_agents = 6\n')
    (tmp_path / "top.toml").write_text(
        'extends = "base.toml"\n[formation]\nspacing_m = 1.2\n[[obstacles]]\nradius_m = 0.3\n'
        'waypoints = [[14.0, 2.0], [14.0, 9.0]]\nspeed_mps = 0.4\n')
    top, _ = load_scenario(tmp_path / "top.toml")
    assert top.name == "top" and top.duration_s == 50.0 and len(top.obstacles) == 1
    assert (top.formation.n_agents, top.formation.spacing_m) == (6, 1.2)
    assert top.formation.width_m == s1.formation.width_m and top.map == s1.map
    # the bundled realistic scenarios are scenario 1 and 2 with the knobs of one robot class
    indoor, _ = load_scenario(resolve_scenario("scenario1-indoor"))
    assert indoor.map == s1.map and indoor.goal == s1.goal
    assert indoor.robot.max_accel_mps2 == 1.0 and len(indoor.obstacles) == 2
    assert "extends" in _read_toml(resolve_scenario("scenario1-indoor"))


def test_a_bad_extends_names_the_file_and_the_reason(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ConfigError, match=r"b.toml: extends: a.toml extends this file again"):
        load_scenario(tmp_path / "a.toml")
    (tmp_path / "c.toml").write_text('extends = "nothing"\n')
    with pytest.raises(ConfigError, match="nothing: no such scenario file"):
        load_scenario(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text('extends = 3\n')
    with pytest.raises(ConfigError, match=r"d.toml: extends: a scenario name or a path"):
        load_scenario(tmp_path / "d.toml")
    (tmp_path / "e.toml").write_text('extends = "scenario1"\n[formation]\nn_agnts = 3\n')
    with pytest.raises(ConfigError, match=r"e.toml: formation.n_agnts: Extra inputs"):
        load_scenario(tmp_path / "e.toml")
