"""``dfcoa-net experiment FILE`` with ``[maps]``: the fleet on a ROS map of the project's data
and on seeded random obstacle fields, one row per run, a success table (docs/design.md
section 8, "Map sweeps")."""

from __future__ import annotations

import csv

import pytest
from netutil import run_cli


@pytest.mark.slow
def test_a_map_sweep_runs_every_map_and_tables_the_outcome(tmp_path, shared_data):
    (tmp_path / "ros").mkdir()
    for f in ("depot.yaml", "depot.pgm"):  # one real building map
        (tmp_path / "ros" / f).write_bytes((shared_data / "maps" / "nav2_depot" / f).read_bytes())
    (tmp_path / "sweep.toml").write_text(
        'name = "mini"\nscenario = "scenario1"\nseeds = [1]\nduration_s = 200.0\n'
        '[maps]\nros_dir = "ros"\nrandom = 2\ndensities = [0.05]\nagents = [4]\n')
    res = run_cli("experiment", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "out"),
                  cwd=tmp_path, timeout_s=900)
    out = res.stdout + res.stderr
    assert res.returncode in (0, 1) and "Traceback" not in out, out[-3000:]
    rows = list(csv.DictReader((tmp_path / "out" / "results.csv").open()))
    assert [r["map"] for r in rows] == ["depot", "random-000-5pct", "random-001-5pct"]
    for r in rows:  # every run left its own run directory with its figures
        ran = (tmp_path / "out" / r["map"] / "4a" / "metrics.json").exists()
        assert ran or r["reason"], r
    table = (tmp_path / "out" / "results.md").read_text()
    assert "| ros | 4 | 1 |" in table and "| random 5 % | 4 | 2 |" in table
    # the exit code says whether every run succeeded
    assert (res.returncode == 0) is all(r["success"] == "True" for r in rows)


@pytest.mark.slow
def test_a_pinned_agent_recovers_by_backing_up_and_turning(tmp_path):
    """The second field of the bundled sweep (10 %, 8 UGVs, adapting): without recovery one
    agent stays pinned behind an obstacle and the formation misses the goal; with it (back up,
    turn toward the slot) the run succeeds."""
    import numpy as np

    from dfcoa_net.config import ExperimentConfig
    from dfcoa_net.loader import load_scenario, resolve_scenario
    from dfcoa_net.maps import grid_from_config
    from dfcoa_net.ops.mapsweep import map_set, scenario_on
    from dfcoa_net.rundir.outputs import simulate_to_dir

    exp = ExperimentConfig(name="x", seeds=[1], maps={"random": 2, "densities": [0.05, 0.1],
                                                      "agents": [8], "adapt": True})
    group, _name, cfg = map_set(exp, tmp_path)[1]
    base, _ = load_scenario(resolve_scenario("scenario1"))
    base = base.with_overrides(seed=1, duration_s=300.0, **{"formation.adapt": True})
    sc = scenario_on(base, group, cfg, 8, np.random.default_rng(2))
    outcome = {}
    for after in (None, 8.0):
        run = sc.with_overrides(**{"controller.recovery_after_s": after})
        m = simulate_to_dir(run, grid_from_config(run.map), tmp_path / f"r{after}", plots=False,
                            quiet=True).metrics
        outcome[after] = m["goal_reached"] and m["collisions"] == 0 and not m["stuck"]
    assert outcome == {None: False, 8.0: True}


@pytest.mark.slow
def test_a_pinned_agent_plans_its_way_round_where_backing_up_does_not(tmp_path):
    """Field 11 of the bundled sweep (20 %, 4 UGVs, adapting, waiting for the formation at the
    goal): one agent is left in a pocket behind obstacles, 7 m from its slot. Backing up and
    turning after 5 s does not free it; the recovery that plans a way round on its own map
    does, and the formation reaches the goal."""
    import numpy as np

    from dfcoa_net.config import ExperimentConfig
    from dfcoa_net.loader import load_scenario, resolve_scenario
    from dfcoa_net.maps import grid_from_config
    from dfcoa_net.ops.mapsweep import map_set, scenario_on
    from dfcoa_net.rundir.outputs import simulate_to_dir

    exp = ExperimentConfig(name="x", seeds=[1], maps={"random": 12, "agents": [4]})
    group, name, cfg = map_set(exp, tmp_path)[11]
    assert name == "random-011-20pct"
    base, _ = load_scenario(resolve_scenario("scenario1"))
    base = base.with_overrides(seed=1, duration_s=300.0, goal_wait_s=60.0,
                               **{"formation.adapt": True, "controller.recovery_after_s": 5.0})
    sc = scenario_on(base, group, cfg, 4, np.random.default_rng(2))
    outcome = {}
    for recovery in ("backup", "plan"):
        run = sc.with_overrides(**{"controller.recovery": recovery})
        m = simulate_to_dir(run, grid_from_config(run.map), tmp_path / recovery, plots=False,
                            quiet=True).metrics
        outcome[recovery] = m["goal_reached"] and m["collisions"] == 0 and not m["stuck"]
    assert outcome == {"backup": False, "plan": True}
