"""The planner benchmark runs end to end on a small sample and renders a Markdown table."""

from __future__ import annotations

import math

from dfcoa_net.bench.plan import BenchCase, format_plan_bench, run_plan_bench
from dfcoa_net.config import PlannerConfig
from dfcoa_net.maps import OccupancyGrid


def test_bench_rows_and_table(shared_data):
    grid = OccupancyGrid.from_shapes(12.0, 8.0, 0.1, rects=[(5.5, 0.0, 6.5, 5.5)], border_m=0.2)
    case = BenchCase("walled", grid, [((2.0, 2.0), (10.0, 2.0))], inflation_m=0.4,
                     resolution_m=0.25)
    rows = run_plan_bench(maps=[shared_data / "movingai" / "room-32-32-4.map"], rows_per_map=4,
                          scenarios=[case], planner=PlannerConfig(alpha=-0.25, beta=0.05),
                          repeats=1)
    assert [r["map"] for r in rows] == ["room-32-32-4", "walled"]
    room, walled = rows
    assert room["plans"] == 4 and room["classic_opt_err"] < 1e-6
    assert walled["plans"] == 1 and math.isnan(walled["classic_opt_err"])
    for r in rows:
        assert r["improved_len"] <= 1.1 * r["classic_len"]
        assert r["improved_nodes"] > 0 and r["classic_nodes"] > 0
    table = format_plan_bench(rows)
    assert table.startswith("MovingAI maps (1;") and "\n| map |" in table
    assert "room-32-32-4" in table and "walled" in table
    assert "Mean over the 1 MovingAI map of" in table
    assert table.index("room-32-32-4 |") < table.index("scenario maps") < table.index("walled |")
