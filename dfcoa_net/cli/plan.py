"""``dfcoa-net plan``: load any supported map, plan one path, return JSON-ready statistics.

Scenario files and ROS maps take start/goal in metres (map frame) and plan like the leader does
(inflated, at the leader's planning resolution); MovingAI ``.map`` files take (col, row) cells in
the file's own orientation, as their ``.scen`` files do.

The numba kernels compile (or load from numba's cache) on their first call, which takes far
longer than a plan; ``plan_command`` warms them up first, so ``seconds`` is one warm call and
``warmup_s`` the warm-up (``timing`` says so in the output).
"""

from __future__ import annotations

import time
from pathlib import Path

from dfcoa_net.config import PlannerConfig
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config, load_movingai_blocked, load_ros_map
from dfcoa_net.planning import plan, plan_world, warmup

IMAGE_SUFFIXES = (".pgm", ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".gif")


def _warm() -> dict:
    t0 = time.perf_counter()
    warmup()
    return {"timing": "warm call; numba compile or cache load before it: warmup_s",
            "warmup_s": round(time.perf_counter() - t0, 4)}


def plan_command(map_arg: str, start: tuple[float, float], goal: tuple[float, float],
                 method: str, inflation_m: float | None = None) -> dict:
    """``inflation_m``: for ROS maps (default 0, the raw map); scenarios use their leader's."""
    p = Path(map_arg)
    if p.suffix.lower() in IMAGE_SUFFIXES:
        yamls = [y for y in sorted(p.parent.glob("*.y*ml")) if p.name in y.read_text()]
        raise ValueError(f"{p}: a map image, which has no resolution or origin of its own; give "
                         + (f"its map_server YAML ({yamls[0]})" if yamls else
                            "its map_server YAML") + ", a scenario TOML or a MovingAI .map")
    if p.suffix == ".scen":
        raise ValueError(f"{p}: a MovingAI scenario file (start and goal rows), not a map; "
                         "give its .map and the cells with --start/--goal")
    if p.suffix == ".map":
        for what, xy in (("start", start), ("goal", goal)):
            if not all(float(v).is_integer() for v in xy):
                raise ValueError(f"--{what}: a MovingAI .map takes whole cells COL,ROW, got "
                                 f"{xy[0]:g},{xy[1]:g}")
        blocked = load_movingai_blocked(p)
        warm = _warm()
        res = plan(blocked, (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1])),
                   method=method)
        return {"map": str(p), "frame": "cells (col, row), MovingAI orientation",
                "method": method, "found": res.found, "length_cells": res.length,
                "expanded": res.expanded, "seconds": res.seconds, **warm,
                "min_clearance_cells": res.min_clearance_cells,
                "path": [list(map(int, c)) for c in res.path]}
    if p.suffix in (".yaml", ".yml"):
        grid = load_ros_map(p)
        cfg, res_m = PlannerConfig(method=method), None
        inflation_m = inflation_m or 0.0
    else:
        sc, base = load_scenario(resolve_scenario(map_arg))
        grid = grid_from_config(sc.map, base)
        cfg = sc.leader.planner.model_copy(update={"method": method})
        res_m = sc.leader.plan_resolution_m
        inflation_m = sc.leader.plan_inflation_m if inflation_m is None else inflation_m
    warm = _warm()
    wp = plan_world(grid, start, goal, cfg, inflation_m, res_m)
    st = wp.stats
    return {"map": map_arg, "frame": "metres (map frame)", "method": method,
            "found": st.found, "length_m": wp.length_m if st.found else None,
            "expanded": st.expanded, "seconds": st.seconds, **warm,
            "min_clearance_cells": st.min_clearance_cells,
            "path": [[round(float(x), 4), round(float(y), 4)] for x, y in wp.waypoints]}
