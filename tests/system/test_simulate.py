"""Full in-process runs through the real ``dfcoa-net`` command, as a user starts it.

The slow ones are the issue's requirements as assertions: both paper scenarios with 4 UGVs, and
larger fleets in other shapes. Each subprocess has a timeout; nothing outlives its test.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w
from netutil import ctrl_c_when, run_cli, slow_scenario1

from dfcoa_net.loader import load_scenario


def _short_scenario(configs_dir: Path, tmp_path: Path, seconds: float) -> Path:
    sc, _ = load_scenario(configs_dir / "scenario1.toml")
    data = sc.with_overrides(duration_s=seconds).model_dump(mode="json", exclude_none=True)
    p = tmp_path / "short.toml"
    p.write_text(tomli_w.dumps(data))
    return p


def test_same_seed_same_metrics_and_report_rebuild(configs_dir, tmp_path):
    scen = _short_scenario(configs_dir, tmp_path, 12.0)
    outs = []
    for name in ("a", "b"):
        res = run_cli("simulate", str(scen), "--seed", "7", "--out", str(tmp_path / name),
                   "--no-plots", cwd=tmp_path)
        # 12 s is not enough to reach the goal: the verdict says so and the exit is 1
        assert res.returncode == 1, res.stderr[-2000:]
        outs.append((tmp_path / name / "metrics.json").read_bytes())
    assert outs[0] == outs[1]
    m = json.loads(outs[0])
    assert m["seed"] == 7 and m["ticks"] == 120 and m["agents"] == 4
    assert m["verdict"]["codes"] == ["duration"] and "time cap (tick 119)" in (
        tmp_path / "a" / "report.md").read_text().splitlines()[0]
    # a different seed changes the noise, hence the figures
    res = run_cli("simulate", str(scen), "--seed", "8", "--out", str(tmp_path / "c"), "--no-plots",
               cwd=tmp_path)
    assert res.returncode == 1
    assert (tmp_path / "c" / "metrics.json").read_bytes() != outs[0]
    # the report rebuilds metrics.json from the run directory's own files alone
    (tmp_path / "a" / "metrics.json").unlink()
    res = run_cli("report", str(tmp_path / "a"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "a" / "metrics.json").read_bytes() == outs[0]
    assert (tmp_path / "a" / "plots" / "trajectories.png").stat().st_size > 10_000
    assert "| FCE (RMS) |" in (tmp_path / "a" / "report.md").read_text()


def test_ctrl_c_keeps_what_ran(tmp_path):
    slow = slow_scenario1(tmp_path)
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "simulate", str(slow),
                             "--out", str(run), "--no-plots"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = ctrl_c_when(proc, run / "scenario.toml", 3.0)  # a few seconds of simulation
    assert proc.returncode == 130, err[-2000:]
    m = json.loads((run / "metrics.json").read_text())
    assert m["interrupted"] is True and 0 < m["ticks"] < 12000 and not m["goal_reached"]
    assert (run / "arrays.npz").exists() and (run / "report.md").exists()


def test_bad_scenario_exits_2_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\nstart = [1, 1]\ngoal = [2, 2]\n[formation]\nn_agnts = 3\n')
    res = run_cli("simulate", str(bad), "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert res.returncode == 2
    assert "formation.n_agnts" in res.stderr and str(bad) in res.stderr
    assert not (tmp_path / "run").exists()


def test_start_inside_an_obstacle_is_a_clear_error(tmp_path):
    # 16 in a column centred on scenario 2's start reach 11 m behind it: outside the map
    res = run_cli("simulate", "scenario2", "--agents", "16", "--shape", "column", "--out",
               str(tmp_path / "run"), cwd=tmp_path)
    assert res.returncode == 2 and "would start inside an obstacle" in res.stderr
    assert not (tmp_path / "run").exists()  # nothing written for a run that cannot start


REQUIRED = {  # the bars for 4 UGVs on both paper scenarios
    "fce_rms_m": 0.30, "fse_rms_m": 0.30, "vce_rms": 0.10, "loc_rms_m": 0.10}


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["paper", "tuned"])
@pytest.mark.parametrize("scenario", ["scenario1", "scenario2"])
def test_paper_scenarios_hold_the_formation(scenario, profile, tmp_path):
    res = run_cli("simulate", scenario, "--vfh-profile", profile, "--out", str(tmp_path / "run"),
               "--no-plots", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["goal_reached"] is True and m["collisions"] == 0
    for key, bar in REQUIRED.items():
        assert m[key] <= bar, (key, m[key])
    assert m["stability_pct"] >= 99.0
    assert m["min_inter_vehicle_m"] >= 0.8


@pytest.mark.slow
@pytest.mark.parametrize(("agents", "shape"), [(8, "diamond"), (16, "grid")])
def test_larger_fleets_in_other_shapes(agents, shape, tmp_path):
    res = run_cli("simulate", "scenario2", "--agents", str(agents), "--shape", shape,
               "--out", str(tmp_path / "run"), "--no-plots", cwd=tmp_path)
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["agents"] == agents and m["formation_shape"] == shape
    assert m["collisions"] == 0 and m["vl_goal_reached"] is True
    # the exit says whether the formation itself made it (the verdict), and nothing else failed
    assert res.returncode == (0 if m["goal_reached"] else 1), res.stderr[-2000:]
    assert set(m["verdict"]["codes"]) <= {"formation"}
