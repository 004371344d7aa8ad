"""``bench plan`` compares like with like: whole call against whole call and kernel against
kernel, each a row of its own; the means are over the MovingAI maps alone, the project's
scenario maps listed apart; pyastar2d's easier problem is said. No assertion on speed."""

from __future__ import annotations

import os

import pytest

from dfcoa_net.bench.plan import (
    PYASTAR_NOTE,
    BenchCase,
    format_plan_bench,
    plan_tables,
    pyastar_module,
    run_plan_bench,
)
from dfcoa_net.config import PlannerConfig
from dfcoa_net.maps import OccupancyGrid

TIMES = ("classic_us", "improved_us", "whole_us")
PYASTAR_TIMES = ("pyastar_us", "pyastar_whole_us", "whole_vs_pyastar", "kernel_vs_pyastar")


def _row(name: str, kind: str, whole: float, kernel: float) -> dict:
    return dict(map=name, kind=kind, size="32x32", alpha=-0.5, weight_from="start", plans=2,
                field_ms=0.0, classic_opt_err=0.0, classic_nodes=80.0, improved_nodes=40.0,
                nodes_ratio=0.5, classic_us=20.0, improved_us=10.0, time_ratio=0.5,
                pyastar_us=10.0 / kernel, whole_us=30.0, pyastar_whole_us=30.0 / whole,
                whole_vs_pyastar=whole, kernel_vs_pyastar=kernel, classic_len=20.0,
                improved_len=19.0, pyastar_len=22.0, len_ratio=0.95, classic_clear=1.0,
                improved_clear=0.8, pyastar_clear=0.7)


def test_rows_time_the_whole_call_and_the_kernel_of_each(shared_data):
    if pyastar_module() is None:  # CI installs the bench extra: there it must be present
        if os.environ.get("CI"):
            pytest.fail("pyastar2d (the bench extra) is not installed")
        pytest.skip("pyastar2d (the bench extra) not installed")
    grid = OccupancyGrid.from_shapes(12.0, 8.0, 0.1, rects=[(5.5, 0.0, 6.5, 5.5)], border_m=0.2)
    case = BenchCase("walled", grid, [((2.0, 2.0), (10.0, 2.0))], inflation_m=0.4,
                     resolution_m=0.25)
    rows = run_plan_bench(maps=[shared_data / "movingai" / "room-32-32-4.map"], rows_per_map=2,
                          scenarios=[case], planner=PlannerConfig(), repeats=2)
    assert [(r["map"], r["kind"]) for r in rows] == [("room-32-32-4", "movingai"),
                                                     ("walled", "scenario")]
    for r in rows:
        assert all(r[k] > 0 for k in TIMES + PYASTAR_TIMES)
        assert r["whole_vs_pyastar"] == pytest.approx(r["whole_us"] / r["pyastar_whole_us"])
        assert r["kernel_vs_pyastar"] == pytest.approx(r["improved_us"] / r["pyastar_us"])
    text = format_plan_bench(rows)
    for col in ("whole call µs improved", "whole call µs pyastar2d", "whole call i/pyastar2d",
                "kernel µs improved", "kernel µs pyastar2d", "kernel i/pyastar2d"):
        assert f"| {col} |" in text
    assert text.endswith(PYASTAR_NOTE)
    titles = [t.title for t in plan_tables(rows)]
    for part in ("MovingAI maps", "scenario maps"):
        assert f"{part}: whole call against whole call, µs per plan" in titles
        assert f"{part}: kernel against kernel, µs per plan" in titles


def test_the_movingai_mean_leaves_out_the_scenario_maps():
    rows = [_row("a", "movingai", 1.0, 0.5), _row("b", "movingai", 3.0, 1.5),
            _row("scenario1", "scenario", 100.0, 50.0)]
    text = format_plan_bench(rows)
    mean = next(ln for ln in text.splitlines() if ln.startswith("Mean over"))
    assert mean.startswith("Mean over the 2 MovingAI maps")
    assert "whole call i/pyastar2d 2.00x" in mean and "kernel i/pyastar2d 1.00x" in mean
    own = next(ln for ln in text.splitlines() if "scenario maps, each on its own" in ln)
    assert "scenario1 whole call 100.00x, kernel 50.00x" in own
    # the scenario map is in a table of its own, after the MovingAI maps' line of means
    assert text.index("| b |") < text.index(mean) < text.index("| scenario1 |")
    tables = plan_tables(rows)
    movingai = [t for t in tables if t.title.startswith("MovingAI maps")]
    own_tables = [t for t in tables if t.title.startswith("scenario maps")]
    assert len(movingai) == len(own_tables) == 5
    assert all([r[0] for r in t.rows] == ["a", "b"] for t in movingai)
    assert all([r[0] for r in t.rows] == ["scenario1"] for t in own_tables)
    assert movingai[-1].caption == mean and own_tables[-1].caption == own


def test_only_scenario_maps_give_no_movingai_mean():
    text = format_plan_bench([_row("scenario1", "scenario", 2.0, 1.0)])
    assert "Mean over" not in text and "MovingAI maps" not in text
    assert "scenario1 whole call 2.00x, kernel 1.00x" in text


def test_the_note_says_what_pyastar2d_leaves_out():
    for words in ("cuts corners", "a diagonal step costs 1", "sqrt(2)", "never cuts a corner"):
        assert words in PYASTAR_NOTE
