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
