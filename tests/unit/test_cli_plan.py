"""``dfcoa-net plan`` times a warm call: the numba kernels are warmed up before the timed
plan, and the output says so; its mistakes are one-line errors."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

import dfcoa_net.cli.plan as plan_module
from dfcoa_net.cli import app

runner = CliRunner()


@pytest.fixture
def calls(monkeypatch):
    """The order of warm-up and planning calls of one ``plan`` command."""
    seen: list[str] = []
    for name in ("warmup", "plan", "plan_world"):
        real = getattr(plan_module, name)

        def spy(*args, _real=real, _name=name, **kwargs):
            seen.append(_name)
            return _real(*args, **kwargs)

        monkeypatch.setattr(plan_module, name, spy)
    return seen


def test_a_scenario_plan_is_timed_warm(calls):
    res = runner.invoke(app, ["plan", "scenario1", "--start", "7,6", "--goal", "30,12"])
    assert res.exit_code == 0, res.output
    assert calls == ["warmup", "plan_world"]
    assert "timing: warm call; numba compile or cache load before it: warmup_s" in res.output
    assert "\nwarmup_s: " in res.output and "\nseconds: " in res.output


def test_a_movingai_plan_is_timed_warm(calls, shared_data):
    res = runner.invoke(app, ["plan", str(shared_data / "movingai" / "maze-32-32-2.map"),
                              "--start", "1,1", "--goal", "31,31", "--json"])
    assert res.exit_code == 0, res.output
    assert calls == ["warmup", "plan"]
    out = json.loads(res.output)
    assert out["warmup_s"] >= 0 and out["timing"].startswith("warm call")
    assert out["found"] and out["seconds"] > 0


@pytest.mark.parametrize("args, expected", [
    (["maze-32-32-2.map", "--start", "1.5,1", "--goal", "31,31"],
     "error: --start: a MovingAI .map takes whole cells COL,ROW, got 1.5,1"),
    (["maze-32-32-2-random-1.scen", "--start", "1,1", "--goal", "31,31"],
     "maze-32-32-2-random-1.scen: a MovingAI scenario file (start and goal rows), not a map"),
    (["maze-32-32-2.map", "--start", "1,1", "--goal", "99,31"],
     "error: goal (col=99, row=31) is outside the grid (32 cols x 32 rows)"),
])
def test_plan_mistakes_are_one_line(shared_data, args, expected):
    res = runner.invoke(app, ["plan", str(shared_data / "movingai" / args[0]), *args[1:]])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and "Traceback" not in res.output
    assert lines[0].startswith("error: ") and expected in lines[0]
