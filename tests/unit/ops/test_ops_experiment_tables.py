"""An experiment's summary: results.md is byte for byte what it was before the terminal tables
(a file other tools read), and the terminal tables hold the expected rows and columns; the map
sweep's likewise; an output directory that cannot be made is a one-line error."""

from __future__ import annotations

import pytest
from rich.console import Console

from dfcoa_net.config import ExperimentConfig
from dfcoa_net.ops import experiment, mapsweep

EXP = ExperimentConfig(name="t", description="A test.\n", scenario="scenario1", agents=3,
                       mode="lockstep", seeds=[1, 2],
                       conditions=[{"name": "none"},
                                   {"name": "kill agent2", "faults": ["kill:agent2@20s"]}])


def _row(cond, seed, rc, **figures):
    r = {k: None for k in experiment.COLUMNS}
    r.update(condition=cond, seed=seed, rc=rc, run_dir=f"runs/{cond}/{seed}", **figures)
    return r


ROWS = [
    _row("none", 1, 0, goal_reached=True, collisions=0, fce_rms_m=0.104, fse_rms_m=0.2,
         stability_pct=99.5, min_inter_vehicle_m=1.2, latency_p99_ms=4.5, deadline_misses=0),
    _row("none", 2, 0, goal_reached=True, collisions=0, fce_rms_m=0.110, fse_rms_m=0.21,
         stability_pct=98.0, min_inter_vehicle_m=1.1, latency_p99_ms=5.5, deadline_misses=1),
    _row("kill agent2", 1, 1, goal_reached=False, collisions=1, fce_rms_m=0.3,
         stability_pct=80.0, min_inter_vehicle_m=0.5, latency_p99_ms=7.0, deadline_misses=3,
         detected_s=1.5),
    _row("kill agent2", 2, 0, goal_reached=True, collisions=0, fce_rms_m=0.2,
         stability_pct=90.0, min_inter_vehicle_m=0.7, latency_p99_ms=6.0, deadline_misses=0,
         detected_s=1.2, rejoin_s=4.0),
]

# written by write_tables before the terminal tables existed
RESULTS_MD = """\
# Experiment t

A test.

scenario scenario1, 3 agents, lockstep x1, seeds 1, 2. Worst case over the seeds (max of \
errors, delays and collisions; min of stability and distance).

| condition | runs | failed | goal_all | collisions | fce_rms_m | fse_rms_m | stability_pct | \
min_inter_vehicle_m | latency_p99_ms | deadline_misses | detected_s | rejoin_s | \
restart_error_m | no_leader_s | takeover_s |
|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|
| none | 2 | 0 | yes | 0 | 0.1100 | 0.2100 | 98.0000 | 1.1000 | 5.5000 | 1 | - | - | - | - | - |
| kill agent2 | 2 | 1 | no | 1 | 0.3000 | - | 80.0000 | 0.5000 | 7.0000 | 3 | 1.5000 | 4.0000 \
| - | - | - |
"""


def _text(tables) -> str:
    console = Console(width=80, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(*(t.rich() for t in tables))
    return console.export_text()


def test_results_md_is_unchanged(tmp_path):
    experiment.write_tables(EXP, ROWS, tmp_path)
    assert (tmp_path / "results.md").read_text() == RESULTS_MD


def test_terminal_summary_rows_and_columns():
    tables = experiment.summary_tables(EXP, ROWS)
    assert [t.title for t in tables] == ["experiment t: outcome", "experiment t: errors and "
                                         "network", "experiment t: faults"]
    outcome = tables[0]
    assert outcome.columns == ("condition", "runs", "failed", "goal in all", "collisions",
                               "stability %", "min distance m")
    assert outcome.rows == [("none", "2", "0", "yes", "0", "98.0000", "1.1000"),
                            ("kill agent2", "2", "1", "no", "1", "80.0000", "0.5000")]
    # only the fault figures some condition has (no restart, leader or takeover figures)
    assert tables[2].columns == ("condition", "detected s", "rejoin s")
    assert tables[2].rows[1] == ("kill agent2", "1.5000", "4.0000")
    assert tables[-1].caption.startswith("scenario scenario1, 3 agents, lockstep x1")
    text = _text(tables)
    assert max(len(ln) for ln in text.splitlines()) <= 80
    assert "│ kill agent2 │" in text and "│ none " in text


def test_a_sweep_without_faults_prints_no_fault_table():
    rows = [r for r in ROWS if r["condition"] == "none"]
    assert [t.title for t in experiment.summary_tables(EXP, rows)] == [
        "experiment t: outcome", "experiment t: errors and network"]


def _map_row(group, name, agents, success, reason=""):
    r = {k: None for k in mapsweep.COLUMNS}
    r.update(group=group, map=name, agents=agents, run_dir="x", reason=reason, success=success)
    if reason != "no start fits":
        r.update(goal_reached=success, collisions=0 if success else 1, stuck=0,
                 stability_pct=95.0, fce_rms_m=0.12)
    return r


MAP_ROWS = [_map_row("ros", "depot", 4, True), _map_row("ros", "depot", 8, False, "collision"),
            _map_row("random", "r1", 4, True), _map_row("random", "r2", 4, False,
                                                        "no start fits")]
MAP_RESULTS_MD = """\
| maps | agents | runs | success | collisions (runs) | stuck (runs) | stability (mean) | \
FCE RMS (mean) |
|---|---:|---:|---:|---:|---:|---:|---:|
| ros | 4 | 1 | 100 % | 0 | 0 | 95.00 | 0.12 |
| ros | 8 | 1 | 0 % | 1 | 0 | 95.00 | 0.12 |
| random | 4 | 2 | 50 % | 0 | 0 | 95.00 | 0.12 |

2 of 4 runs succeeded (formation at the goal, no collision, no agent stuck).

| map | agents | why |
|---|---:|---|
| depot | 8 | collision |
| r2 | 4 | no start fits |
"""


def test_map_sweep_results_md_is_unchanged_and_its_terminal_tables(tmp_path):
    mapsweep._write(tmp_path, MAP_ROWS)
    assert (tmp_path / "results.md").read_text() == MAP_RESULTS_MD
    tables = mapsweep.sweep_tables(MAP_ROWS, terminal=True)
    assert [t.title for t in tables] == ["map sweep: success per map group and fleet size",
                                         "failed runs"]
    assert tables[0].rows[2] == ("random", "4", "2", "50 %", "0", "0", "95.00", "0.12")
    text = _text(tables)
    assert "│ r2    │      4 │ no start fits │" in text
    assert max(len(ln) for ln in text.splitlines()) <= 80


def test_an_output_directory_that_cannot_be_made_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match=r"^.*file: cannot make the output directory "
                       r"\(File exists\)$"):
        experiment.make_out_dir(tmp_path / "file")
