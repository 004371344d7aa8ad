"""``dfcoa-net experiment FILE --workers N`` (docs/design.md section 8): two fleets at once,
each with its own name, router and supervisor, give the sweep that one at a time gives: every
column of results.csv that follows from the seed, and every run's metrics.json (wall-clock
figures aside). The map sweep's worker processes likewise."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from netutil import metric_differences, run_cli

from dfcoa_net.ops.experiment import COLUMNS, NOT_FROM_SEED

# two conditions x one seed, lockstep (deterministic), 3 agents, 20 s of scenario 1 (short of
# the goal: every run's verdict fails on the time cap, exit 1, in both sweeps alike)
EXPERIMENT = """\
name = "workers"
description = "Two fleets at once."
scenario = "scenario1"
agents = 3
mode = "lockstep"
seeds = [1]
duration_s = 20.0

[[conditions]]
name = "as bundled"

[[conditions]]
name = "disturb agent1"
faults = ["disturb:agent1@0s-10s"]
"""


def _sweep(tmp_path: Path, workers: int) -> list[dict]:
    out = tmp_path / f"n{workers}"
    res = run_cli("experiment", str(tmp_path / "workers.toml"), "--out", str(out),
                  "--workers", str(workers), cwd=tmp_path, timeout_s=300)
    text = res.stdout + res.stderr
    assert res.returncode == 1 and "Traceback" not in text, text[-3000:]
    for run in ("as-bundled", "disturb-agent1"):  # the verdict, not a process, failed
        log = (out / run / "seed1" / "supervisor.log").read_text()
        assert "Verdict: FAIL: the world reached its time cap" in log, log[-2000:]
    return list(csv.DictReader((out / "results.csv").open()))


def _metrics(row: dict) -> dict:
    m = json.loads((Path(row["run_dir"]) / "metrics.json").read_text())
    # a fault's table starts at the tick the supervisor saw when it announced it (a
    # disturbance is the world's, on its own clock: the run's figures do not depend on it)
    m.pop("faults", None)
    return m


@pytest.mark.slow
def test_two_workers_give_the_sweep_of_one(tmp_path):
    (tmp_path / "workers.toml").write_text(EXPERIMENT)
    one, two = _sweep(tmp_path, 1), _sweep(tmp_path, 2)
    assert [(r["condition"], r["seed"]) for r in two] == [("as bundled", "1"),
                                                          ("disturb agent1", "1")]
    seeded = [c for c in COLUMNS if c not in NOT_FROM_SEED]
    assert [[r[c] for c in seeded] for r in two] == [[r[c] for c in seeded] for r in one]
    assert one[0]["fce_rms_m"] != one[1]["fce_rms_m"]  # the conditions do differ
    for a, b in zip(one, two, strict=True):
        assert list(metric_differences(_metrics(a), _metrics(b))) == []
    assert _summary(tmp_path / "n1") == _summary(tmp_path / "n2")
    # the two fleets ran at once, each with its own name, router and supervisor
    runs = [Path(r["run_dir"]) for r in two]
    info = [json.loads((d / "fleet.json").read_text()) for d in runs]
    assert len({i["fleet"] for i in info}) == 2 and len({i["endpoint"] for i in info}) == 2
    assert len({i["supervisor_pid"] for i in info}) == 2
    assert (runs[1] / "scenario.toml").stat().st_mtime < (runs[0] / "metrics.json").stat(
        ).st_mtime


def _summary(out: Path) -> list[list[str]]:
    """results.md's table, in the columns that follow from the seed."""
    rows = [[c.strip() for c in line.strip("|").split("|")]
            for line in (out / "results.md").read_text().splitlines() if line.startswith("| ")]
    keep = [i for i, c in enumerate(rows[0]) if c not in NOT_FROM_SEED]
    return [[r[i] for i in keep] for r in rows]


@pytest.mark.slow
def test_a_map_sweep_in_workers_gives_the_rows_of_one_process(tmp_path):
    from dfcoa_net.config import ExperimentConfig
    from dfcoa_net.ops.mapsweep import run_map_sweep
    from dfcoa_net.ops.workers import SweepOptions

    exp = ExperimentConfig(name="m", duration_s=8.0, maps={"random": 3, "densities": [0.05],
                                                           "agents": [2]})
    rows = {n: run_map_sweep(exp, tmp_path, tmp_path / f"n{n}", opts=SweepOptions(workers=n))
            for n in (1, 2)}
    assert [r["map"] for r in rows[2]] == ["random-000-5pct", "random-001-5pct",
                                           "random-002-5pct"]
    for a, b in zip(rows[1], rows[2], strict=True):
        assert {**a, "run_dir": None} == {**b, "run_dir": None}
        assert json.loads((Path(a["run_dir"]) / "metrics.json").read_text()) == json.loads(
            (Path(b["run_dir"]) / "metrics.json").read_text())
