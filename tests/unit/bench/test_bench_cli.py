"""``dfcoa-net bench plan`` from the command line: a single .map, a folder with MovingAI's own
scenario naming, rich tables with the expected rows, and one-line errors (exit 2, no
traceback) for every mistake."""

from __future__ import annotations

import shutil

import pytest
from typer.testing import CliRunner

from dfcoa_net.cli import app

runner = CliRunner()
QUICK = ["--rows", "2", "--repeats", "1", "--no-pyastar"]


def _one_error_line(res) -> str:
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and len(lines) == 1, res.output
    assert lines[0].startswith("error: ")
    return lines[0]


def test_a_single_map_prints_its_tables(shared_data):
    res = runner.invoke(app, ["bench", "plan", "--data",
                              str(shared_data / "movingai" / "maze-32-32-2.map"), *QUICK])
    assert res.exit_code == 0, res.output
    words = " ".join(res.output.split())  # a title may wrap above a narrow table
    for part in ("MovingAI maps", "scenario maps"):
        for title in ("nodes expanded per plan", "whole call against whole call, µs per plan",
                      "kernel against kernel, µs per plan", "path length, cells",
                      "min clearance along the path, cells"):
            assert f"{part}: {title}" in words
    rows = [ln for ln in res.output.splitlines() if ln.startswith("│")]
    names = [r.split("│")[1].strip() for r in rows]
    # the MovingAI map in its five tables, then the two scenario maps in theirs
    assert names == ["maze-32-32-2"] * 5 + ["scenario1", "scenario2"] * 5
    assert "pyastar2d" not in words.split("Mean over")[0].split("improved A*")[1]
    assert "Mean over the 1 MovingAI map of the per-map ratios: nodes i/c" in words
    assert "pyastar2d solves an easier problem" not in words  # it did not run


def test_movingai_naming_in_a_folder_and_a_note_for_a_map_without(shared_data, tmp_path):
    shutil.copy(shared_data / "movingai" / "room-32-32-4.map", tmp_path / "room.map")
    shutil.copy(shared_data / "movingai" / "room-32-32-4-random-1.scen",
                tmp_path / "room.map.scen")
    shutil.copy(shared_data / "movingai" / "empty-8-8.map", tmp_path / "lonely.map")
    res = runner.invoke(app, ["bench", "plan", "--data", str(tmp_path), *QUICK])
    assert res.exit_code == 0, res.output
    assert "│ room " in res.output and "lonely │" not in res.output
    note = [ln for ln in res.output.splitlines() if ln.startswith("note:")]
    assert len(note) == 1 and "lonely.map: no scenario file" in note[0]


def test_markdown_keeps_the_docs_table(shared_data):
    res = runner.invoke(app, ["bench", "plan", "--data",
                              str(shared_data / "movingai" / "empty-8-8.map"), *QUICK,
                              "--markdown"])
    assert res.exit_code == 0, res.output
    assert "\n| map | size | plans | α | r from | nodes classic |" in res.output
    assert "\n| empty-8-8 | 8x8 | 2 |" in res.output and "┃" not in res.output


def test_missing_data_is_one_line(tmp_path, monkeypatch):
    line = _one_error_line(runner.invoke(app, ["bench", "plan", "--data",
                                               str(tmp_path / "gone"), *QUICK]))
    assert line == f"error: --data {tmp_path / 'gone'}: no such file or directory"
    # nothing given, nothing in the environment, nothing beside the repository
    import dfcoa_net.bench.data as data

    monkeypatch.delenv("DFCOA_DATA", raising=False)
    monkeypatch.setattr(data, "_repo", lambda: tmp_path / "a" / "repo")
    line = _one_error_line(runner.invoke(app, ["bench", "plan", *QUICK]))
    assert "no MovingAI data" in line and "DFCOA_DATA not set" in line
    assert str(tmp_path / "a" / "shared" / "data") in line
    monkeypatch.setenv("DFCOA_DATA", str(tmp_path / "nope"))
    line = _one_error_line(runner.invoke(app, ["bench", "plan", *QUICK]))
    assert line == f"error: DFCOA_DATA={tmp_path / 'nope'}: no such file or directory"


@pytest.mark.parametrize("args, expected", [
    (["--weight-from", "foo"], "error: --weight-from: Input should be 'goal' or 'start'"),
    (["--beta", "-1"], "error: --beta: Input should be greater than or equal to 0"),
])
def test_bad_planner_options_are_one_line_each(shared_data, args, expected):
    res = runner.invoke(app, ["bench", "plan", *args])
    assert _one_error_line(res) == expected


def test_bench_tick_refuses_a_run_of_no_ticks():
    res = runner.invoke(app, ["bench", "tick", "--sim-s", "0"])
    assert res.exit_code == 2 and "Traceback" not in res.output and "--sim-s" in res.output


def test_without_pyastar2d_a_note_says_its_columns_are_left_out(shared_data, monkeypatch):
    import dfcoa_net.bench.plan as bench_plan

    monkeypatch.setattr(bench_plan, "pyastar_module", lambda: None)
    res = runner.invoke(app, ["bench", "plan", "--data",
                              str(shared_data / "movingai" / "empty-8-8.map"), "--rows", "2",
                              "--repeats", "1"])
    assert res.exit_code == 0, res.output
    notes = [ln for ln in res.output.splitlines() if ln.startswith("note:")]
    assert notes == ["note: pyastar2d is not installed (pip install 'dfcoa-net[bench]'): its "
                     "columns are left out"]
    assert "┃ pyastar2d" not in res.output
