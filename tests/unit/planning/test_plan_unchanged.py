"""The one-shot ``plan`` made cheaper per call (issue 14) plans exactly what it planned before:
the same paths, lengths, expansions and clearances as ``golden_plans.json``, which the code
before the change wrote for these queries (6 ``.scen`` rows of each MovingAI map and the
scenario maps' start -> goal and back); the branch-free move mask equals its definition."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from dfcoa_net.bench.plan import _improved_params, _movingai_cases, _scenario_case, scenario_case
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import load_movingai_blocked
from dfcoa_net.planning import GridPlanner, kernels, path_length, plan

GOLDEN = json.loads((Path(__file__).with_name("golden_plans.json")).read_text())


def _digest(path) -> str:
    return hashlib.sha1(json.dumps([list(c) for c in path]).encode()).hexdigest()


@pytest.fixture(scope="module")
def cases(shared_data):
    maps = sorted((shared_data / "movingai").glob("*.map"))
    return _movingai_cases(maps, GOLDEN["rows_per_map"]) + [
        _scenario_case(scenario_case(n)) for n in ("scenario1", "scenario2")]


def test_plans_are_those_before_the_change(cases):
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    params = _improved_params(sc.leader.planner)
    got = []
    for name, _, blocked, res, queries, _ in cases:
        gp = GridPlanner(blocked, res)
        for s, g in queries:
            for method, p in (("classic", {}), ("improved", params)):
                r = plan(blocked, s, g, method, resolution_m=res, **p)
                again = gp.plan(s, g, method, **p)
                assert again.path == r.path and again.length == r.length
                got.append({"map": name, "start": list(s), "goal": list(g), "method": method,
                            "path_sha1": _digest(r.path), "vertices": len(r.path),
                            "length": r.length, "expanded": r.expanded,
                            "clearance": r.min_clearance_cells})
    assert len(got) == len(GOLDEN["plans"])
    for mine, theirs in zip(got, GOLDEN["plans"], strict=True):
        assert mine == theirs  # exact: floats too


def _move_mask_by_definition(blocked: np.ndarray) -> np.ndarray:
    free = np.pad(~blocked, 1)
    out = np.zeros(free.shape, dtype=np.uint8)
    moves = [(-1, -1), (-1, 1), (1, -1), (1, 1), (-1, 0), (1, 0), (0, -1), (0, 1)]
    for r, c in zip(*np.nonzero(free), strict=True):
        for k, (dr, dc) in enumerate(moves):
            if free[r + dr, c + dc] and (k >= 4 or (free[r + dr, c] and free[r, c + dc])):
                out[r, c] |= 1 << k
    return out.ravel()


def test_the_move_mask_is_its_definition(shared_data):
    rng = np.random.default_rng(14)
    grids = [rng.random((r, c)) < p for r, c, p in ((1, 1, 0.0), (3, 7, 0.3), (17, 9, 0.5),
                                                    (12, 12, 0.2))]
    grids.append(load_movingai_blocked(shared_data / "movingai" / "maze-32-32-2.map"))
    for b in grids:
        free, moves = kernels.prepare(b)
        np.testing.assert_array_equal(free, np.pad(~b, 1).astype(np.uint8).ravel())
        np.testing.assert_array_equal(moves, _move_mask_by_definition(b))
        np.testing.assert_array_equal(GridPlanner(b)._moves, moves)


def test_the_clearance_is_measured_when_read():
    b = np.zeros((5, 9), dtype=bool)
    b[0, :] = True
    calls = []
    gp = GridPlanner(b)
    res = gp.plan((2, 2), (6, 2), "classic")  # 2 from row 0, 3 from the border
    res = type(res)(**{**{k: getattr(res, k) for k in ("path", "length", "expanded", "seconds",
                                                        "found", "method", "saw_goal")},
                       "clearance_of": lambda p: calls.append(p) or gp.clearance(p)})
    assert calls == []
    assert res.min_clearance_cells == pytest.approx(2.0) and res.min_clearance_cells == 2.0
    assert len(calls) == 1  # kept once measured


def test_the_compiled_path_conversion_gives_path_length_bit_for_bit():
    """``kernels.path_cells`` replaced numpy's divmod and ``path_length``: the same cells and
    the same length, to the last bit, on random walks of every size up to 300 vertices."""
    rng = np.random.default_rng(3)
    gp = GridPlanner(np.zeros((40, 50), dtype=bool))
    for n in range(0, 300):
        cells = np.stack([rng.integers(0, 50, n), rng.integers(0, 40, n)], axis=1)
        nodes = (cells[:, 1] + 1) * gp.width + cells[:, 0] + 1
        path, length = gp._cells(nodes.astype(np.int64))
        assert path == [tuple(c) for c in cells.tolist()]
        assert length == path_length(cells)
