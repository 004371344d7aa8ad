"""The command line: exit codes and messages for good and bad input (typer's test runner)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from dfcoa_net.cli import app

runner = CliRunner()


def test_scenarios_lists_bundled():
    res = runner.invoke(app, ["scenarios"])
    assert res.exit_code == 0
    assert "scenario1" in res.output and "scenario2" in res.output


def test_validate_good_and_bad(configs_dir, tmp_path):
    ok = runner.invoke(app, ["validate", str(configs_dir / "scenario2.toml")])
    assert ok.exit_code == 0 and "ok" in ok.output
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\nstart = [1, 1]\ngoal = [2, 2]\n[robot]\nbody_radius_m = "big"\n')
    res = runner.invoke(app, ["validate", str(bad)])
    assert res.exit_code == 2
    assert str(bad) in res.output and "robot.body_radius_m" in res.output


def test_validate_unreachable_goal_exits_2(tmp_path):
    p = tmp_path / "walled.toml"
    p.write_text('name = "w"\nstart = [2, 2]\ngoal = [8, 8]\n[map]\nwidth_m = 10\n'
                 'height_m = 10\nrects = [[5, 0, 5.5, 10]]\n')
    res = runner.invoke(app, ["validate", str(p)])
    assert res.exit_code == 2 and "no path" in res.output


def test_plan_json_on_movingai(shared_data):
    res = runner.invoke(app, ["plan", str(shared_data / "movingai" / "maze-32-32-2.map"),
                              "--start", "1,1", "--goal", "31,31", "--method", "classic",
                              "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["found"] is True and out["path"][0] == [1, 1] and out["path"][-1] == [31, 31]


def test_plan_scenario_in_metres_and_bad_point():
    res = runner.invoke(app, ["plan", "scenario1", "--start", "7,6", "--goal", "30,12", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["found"] and 23.0 < out["length_m"] < 40.0
    bad = runner.invoke(app, ["plan", "scenario1", "--start", "7;6", "--goal", "30,12"])
    assert bad.exit_code == 2 and "--start" in bad.output


def test_simulate_rejects_a_start_inside_an_obstacle(tmp_path):
    p = tmp_path / "blocked.toml"
    p.write_text('name = "b"\nstart = [5.2, 5]\ngoal = [8, 8]\n[map]\nwidth_m = 10\n'
                 'height_m = 10\nrects = [[5, 0, 5.5, 10]]\n')
    res = runner.invoke(app, ["simulate", str(p), "--out", str(tmp_path / "run"), "--no-plots"])
    assert res.exit_code == 2 and "'start'" in res.output


def test_agents_option_is_checked_against_the_disturbances(tmp_path):
    # scenario 2 disturbs a1; with its disturbance moved to a4, --agents 2 must be refused
    res = runner.invoke(app, ["simulate", "scenario2", "--agents", "0"])
    assert res.exit_code == 2
    p = tmp_path / "d.toml"
    p.write_text('name = "d"\nstart = [2, 2]\ngoal = [8, 8]\n[map]\nwidth_m = 10\n'
                 'height_m = 10\n[[disturbances]]\nagent = 4\n')
    res = runner.invoke(app, ["simulate", str(p), "--agents", "2", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2
    assert "disturbances.0.agent: no agent 4" in res.output and "command-line" in res.output


def test_validate_names_blocked_start_slots_and_still_draws(tmp_path):
    # a 10 x 10 m room whose start slots (the 2 m rectangle around (2, 2)) hit a wall at y = 3
    p = tmp_path / "walled.toml"
    p.write_text('name = "walled"\nstart = [2, 2]\ngoal = [8, 8]\n'
                 '[map]\nwidth_m = 10.0\nheight_m = 10.0\nrects = [[0.0, 2.9, 4.0, 3.2]]\n')
    png = tmp_path / "walled.png"
    res = runner.invoke(app, ["validate", str(p), "--draw", str(png)])
    assert res.exit_code == 2, res.output
    assert "start slots" in res.output and "would start inside an obstacle" in res.output
    assert png.exists() and png.stat().st_size > 1000


@pytest.mark.parametrize("listen", ['["tcp/0.0.0.0:7999"]', '{ router: ["tcp/0.0.0.0:7999"] }'])
def test_a_router_open_beyond_this_host_needs_secrets_also_from_its_config_file(tmp_path, listen):
    """--zenoh-config's listen endpoints replace --listen's: the rule covers them too."""
    cfg = tmp_path / "wide.json5"
    cfg.write_text(f"{{ listen: {{ endpoints: {listen} }} }}\n")
    r = runner.invoke(app, ["router", "--listen", "tcp/127.0.0.1:7998", "--insecure",
                                 "--zenoh-config", str(cfg)])
    assert r.exit_code == 2 and "tcp/0.0.0.0:7999" in r.output and "--secrets" in r.output
