"""The Table 5 report's footnotes (``rundir/report.py``): the console table after a run
carries the same notes as report.md (the paper's units and run length, centre distances and
body gaps, the risk's saturation), from one place."""

from __future__ import annotations

import json

from rich.console import Console
from smallworld import small_scenario
from typer.testing import CliRunner

from dfcoa_net.cli import app
from dfcoa_net.rundir.files import scenario_toml
from dfcoa_net.rundir.report import RunNotes, console_table, footnotes, render_markdown

METRICS = {"scenario": "scenario1", "agents": 4, "seed": 1, "mode": "simulate",
           "min_inter_vehicle_m": 1.1437, "min_obstacle_clearance_m": 0.4052,
           "risk_d_crit_m": 0.5, "risk_max": 1.0, "verdict": {"ok": True, "failures": [],
                                                             "codes": [], "notes": []}}


def _console_text(renderable) -> str:
    con = Console(width=400, record=True, color_system=None)
    con.print(renderable)
    return con.export_text()


def test_the_console_table_carries_report_md_s_footnotes():
    notes = RunNotes(body_radius_m=0.25, risk_saturated_share=0.66)
    text = _console_text(console_table(METRICS, notes))
    md = render_markdown(METRICS, notes=notes)
    for note in footnotes(METRICS, notes):  # the same text in both
        assert note in text and f"- {note}" in md
    assert "m^2" in text and "90 s" in text and "not a time to reach the goal" in text
    assert "centres" in text and "0.6437 m between two UGVs" in text  # 1.1437 - 2 * 0.25
    assert "0.1552 m to an obstacle" in text and "66.0 % of this run's ticks" in text
    # unknown figures: the notes still say what the distances are and that risk saturates
    bare = " ".join(footnotes({"scenario": "open40"}))
    assert "two robot radii" in bare and "saturates at 1" in bare and "90 s" not in bare


def test_simulate_prints_the_footnotes_and_writes_the_gif(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(scenario_toml(small_scenario(duration_s=2.0)))
    gif = tmp_path / "run.gif"
    res = CliRunner().invoke(app, ["simulate", str(p), "--out", str(tmp_path / "run"),
                                   "--no-plots", "--gif", str(gif), "--gif-width", "240"])
    assert res.exit_code == 1, res.output  # 2 s: the goal is not reached
    out = " ".join(res.output.split())
    assert "FSE is in metres here" in out and "robot radius r = 0.25 m" in out
    assert "of this run's ticks" in out and f"gif: {gif}" in out
    assert gif.stat().st_size > 0
    md = (tmp_path / "run" / "report.md").read_text()
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert all(n in md for n in footnotes(metrics, RunNotes(0.25, None))[:2])
    bad = CliRunner().invoke(app, ["simulate", str(p), "--gif", str(tmp_path / "no" / "x.gif")])
    assert bad.exit_code == 2 and "--gif" in bad.output
