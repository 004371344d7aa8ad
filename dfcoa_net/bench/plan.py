"""Planner benchmark: improved vs classic A* vs pyastar2d (docs/design.md section 5; paper
Eq. 12-13).

Owns ``run_plan_bench`` (measure), ``format_plan_bench`` (Markdown, for the docs) and
``plan_tables`` (the same figures as narrower tables, for a terminal); ``dfcoa-net bench plan``
runs it. The MovingAI maps are found by ``dfcoa_net.bench.data``. Every call runs in the same
process on the same queries, interleaved: per query one untimed warm-up of each, then
``repeats`` rounds of all of them, and the median of each call's rounds is kept.

Two comparisons with pyastar2d, each like for like:

- whole call against whole call: ``dfcoa_net.planning.plan(blocked, start, goal, "improved",
  ...)``, the public call a user makes with a grid (it builds its padded mask and move mask,
  searches, converts the path to cells and measures its length and clearance), against
  pyastar2d's weight array built from the same grid plus ``pyastar2d.astar_path(weights,
  start, goal, allow_diagonal=True)`` (which checks and flattens the weights);
- kernel against kernel: the compiled ``kernels.search`` alone (its arguments prepared by
  ``GridPlanner.search_args``) against pyastar2d's C++ ``astar`` alone on weights flattened
  beforehand. Classic A* is timed the same way, so "i/c" compares kernels too.

Numba compilation is excluded by ``warmup``. The means over maps are over the MovingAI maps
alone; the project's own scenario maps are listed apart and are in no mean.

pyastar2d solves an easier problem (``PYASTAR_NOTE``), so its lengths are measured Euclidean
along its path, not compared for optimality. The paper claims about 0.65x nodes and 0.73x time
for improved vs classic A*; measure it.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import PlannerConfig
from ..maps import MapError, OccupancyGrid, load_movingai_blocked, load_movingai_scen
from ..planning import (
    GridPlanner,
    WorldPlanner,
    kernels,
    path_length,
    plan,
    snap_to_free,
    warmup,
)
from ..tables import TextTable, align_figures
from .data import DataError, find_scen, movingai_maps, no_scen, resolve_data


@dataclass(frozen=True)
class BenchCase:
    """A scenario map for the benchmark: ``queries`` are ((x, y), (x, y)) start/goal pairs in
    metres, planned on the grid inflated by ``inflation_m`` and coarsened to ``resolution_m``,
    exactly as the leader plans (``WorldPlanner``)."""

    name: str
    grid: OccupancyGrid
    queries: Sequence[tuple[tuple[float, float], tuple[float, float]]]
    inflation_m: float = 0.0
    resolution_m: float | None = None


def scenario_case(name_or_path: str | Path) -> BenchCase:
    """A ``BenchCase`` from a scenario file (or bundled name): its map, start -> goal and back,
    at the leader's inflation and planning resolution."""
    from ..loader import load_scenario, resolve_scenario
    from ..maps import grid_from_config

    sc, base = load_scenario(resolve_scenario(name_or_path))
    lc = sc.leader
    s, g = tuple(sc.start), tuple(sc.goal)
    return BenchCase(sc.name, grid_from_config(sc.map, base), [(s, g), (g, s)],
                     lc.plan_inflation_m, lc.plan_resolution_m)


def _improved_params(cfg: PlannerConfig) -> dict:
    return {
        "alpha": cfg.alpha, "weight_from": cfg.weight_from, "c2": cfg.c2,
        "beta": cfg.beta, "c1": cfg.c1,
        "influence_radius_m": cfg.influence_radius_m, "eps_m": cfg.eps_m,
        "penalty_in_g": cfg.penalty_in_g, "los_early_exit": cfg.los_early_exit,
        "shorten": cfg.shorten,
    }


def _movingai_case(m: Path, scen: Path, rows_per_map: int) -> tuple:
    rows = load_movingai_scen(scen)
    if not rows:
        raise DataError(f"{scen}: no scenario rows (after its 'version' line)")
    blocked = load_movingai_blocked(m)
    idx = np.unique(np.linspace(0, len(rows) - 1, min(rows_per_map, len(rows))).round())
    picked = [rows[int(i)] for i in idx]
    h, w = blocked.shape
    for r in picked:
        for (x, y) in (r["start"], r["goal"]):
            inside = 0 <= x < w and 0 <= y < h
            if not inside or blocked[y, x]:
                raise MapError(f"{scen}: a row of bucket {r['bucket']}: cell ({x}, {y}) is "
                               f"{'blocked on' if inside else 'outside'} {m.name} "
                               f"({w} x {h} cells)")
    return (m.stem, "movingai", blocked, 1.0, [(r["start"], r["goal"]) for r in picked],
            [r["optimal_length"] for r in picked])


def _movingai_cases(maps: Iterable[str | Path | tuple[Path, Path]],
                    rows_per_map: int) -> list[tuple]:
    """``maps``: ``.map`` paths (their scenario file found by ``find_scen``) or (map,
    scenario file) pairs."""
    cases = []
    for item in maps:
        if isinstance(item, tuple):
            m, scen = Path(item[0]), Path(item[1])
        else:
            m, scen = Path(item), find_scen(Path(item))
            if scen is None:
                raise DataError(no_scen(m))
        cases.append(_movingai_case(m, scen, rows_per_map))
    return cases


def _scenario_case(case: BenchCase) -> tuple:
    wp = WorldPlanner(case.grid, case.inflation_m, case.resolution_m)
    g = wp.planning_grid
    queries = []
    radius = case.inflation_m + 2 * g.resolution_m  # the leader's default snap radius
    for s, t in case.queries:
        queries.append((snap_to_free(g, s, radius, "start")[0],
                        snap_to_free(g, t, radius, "goal")[0]))
    return (case.name, "scenario", g.blocked, g.resolution_m, queries, [])


PYASTAR_NOTE = (
    "pyastar2d solves an easier problem: it cuts corners (a diagonal step between two blocked "
    "cells is allowed) and a diagonal step costs 1, the same as a straight one (the cost of a "
    "step is the weight of the cell entered; Chebyshev heuristic). Improved A* costs a "
    "diagonal sqrt(2), never cuts a corner (both orthogonal neighbours must be free) and "
    "shortens its path by line of sight.")


def pyastar_module():
    """The ``pyastar2d`` module, or None when it is not installed (the bench extra)."""
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


def _pyastar_calls(pyastar2d, blocked: np.ndarray, s, g) -> dict:
    """pyastar2d's whole call (weights from the grid, then ``astar_path``) and its C++ search
    alone (``pyastar2d.astar.astar``, as ``astar_path`` calls it, on weights flattened once)."""
    ext = importlib.import_module("pyastar2d.astar")
    h, w = blocked.shape
    flat = np.where(blocked, np.inf, 1.0).astype(np.float32).ravel()
    si, gi, heuristic = s[1] * w + s[0], g[1] * w + g[0], int(pyastar2d.Heuristic.DEFAULT)

    def whole():
        weights = np.ones(blocked.shape, dtype=np.float32)
        weights[blocked] = np.inf
        return pyastar2d.astar_path(weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True)

    return {"pyastar_whole_us": whole,
            "pyastar_us": lambda: ext.astar(flat, h, w, si, gi, True, heuristic)}


def _calls(gp: GridPlanner, blocked: np.ndarray, s, g, params: dict, pyastar2d) -> dict:
    """The timed calls of one query, each a function of no arguments."""
    kc = gp.search_args(s, g, "classic")
    ki = gp.search_args(s, g, "improved", **params)
    calls = {"classic_us": lambda: kernels.search(*kc),
             "improved_us": lambda: kernels.search(*ki),
             "whole_us": lambda: plan(blocked, s, g, "improved", resolution_m=gp.resolution_m,
                                      **params)}
    if pyastar2d is not None:
        calls.update(_pyastar_calls(pyastar2d, blocked, s, g))
    return calls


def _timed(calls: dict, repeats: int) -> tuple[dict, dict]:
    """(median µs per call over ``repeats`` interleaved rounds, each call's warm-up result)."""
    first = {k: f() for k, f in calls.items()}
    times: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(repeats):
        for k, f in calls.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {k: float(np.median(v)) * 1e6 for k, v in times.items()}, first


def run_plan_bench(
    maps: Iterable[str | Path | tuple[Path, Path]] | None = None,
    rows_per_map: int = 200,
    scenarios: Sequence[BenchCase] = (),
    planner: PlannerConfig | None = None,
    repeats: int = 7,
    use_pyastar: bool = True,
    data_dir: str | Path | None = None,
) -> list[dict]:
    """One row per map: means over its queries. ``maps`` defaults to every ``*.map`` with a
    scenario file in ``data_dir`` (a folder or one ``.map``; default: ``resolve_data``'s
    search); ``planner`` defaults to ``PlannerConfig()``."""
    cfg = planner or PlannerConfig()
    if maps is None:
        maps = movingai_maps(resolve_data(data_dir))
    cases = _movingai_cases(maps, rows_per_map) + [_scenario_case(c) for c in scenarios]
    pyastar2d = pyastar_module() if use_pyastar else None
    warmup()
    out = []
    for name, kind, blocked, res, queries, optimal in cases:
        gp = GridPlanner(blocked, res)
        params = _improved_params(cfg)
        t0 = time.perf_counter()
        if cfg.beta > 0:
            gp.penalty_field(cfg.beta, cfg.c1, cfg.influence_radius_m / res, cfg.eps_m / res)
        field_ms = (time.perf_counter() - t0) * 1e3
        acc: dict[str, list[float]] = {}
        worst_opt_err = 0.0
        for qi, (s, g) in enumerate(queries):
            us, first = _timed(_calls(gp, blocked, s, g, params, pyastar2d), repeats)
            rc = gp.plan(s, g, "classic")
            ri = first["whole_us"]
            if not rc.found:
                continue
            if qi < len(optimal):
                worst_opt_err = max(worst_opt_err, abs(rc.length - optimal[qi]))
            vals = {
                "classic_nodes": rc.expanded, "improved_nodes": ri.expanded,
                "classic_len": rc.length, "improved_len": ri.length,
                "classic_clear": rc.min_clearance_cells, "improved_clear": ri.min_clearance_cells,
                **us,
            }
            pp = first.get("pyastar_whole_us")
            if pp is not None:
                if not np.array_equal(pp, first["pyastar_us"]):
                    raise RuntimeError("pyastar2d's C++ astar and its astar_path disagree: this "
                                       "bench calls the C++ search as pyastar2d 1.1 does")
                cells = [(int(c), int(r)) for r, c in pp]
                vals.update(pyastar_len=path_length(cells), pyastar_clear=gp.clearance(cells))
            for k, v in vals.items():
                acc.setdefault(k, []).append(float(v))
        row = {"map": name, "kind": kind, "size": f"{blocked.shape[1]}x{blocked.shape[0]}",
               "alpha": cfg.alpha, "weight_from": cfg.weight_from,
               "plans": len(acc.get("classic_nodes", [])), "field_ms": field_ms,
               "classic_opt_err": worst_opt_err if optimal else math.nan}
        row.update({k: float(np.mean(v)) for k, v in acc.items()})
        if acc:
            row["nodes_ratio"] = row["improved_nodes"] / row["classic_nodes"]
            row["time_ratio"] = row["improved_us"] / row["classic_us"]
            row["len_ratio"] = float(np.mean(np.array(acc["improved_len"]) /
                                             np.maximum(np.array(acc["classic_len"]), 1e-12)))
            if "pyastar_us" in row and "pyastar_len" in row:
                row["kernel_vs_pyastar"] = row["improved_us"] / row["pyastar_us"]
                row["whole_vs_pyastar"] = row["whole_us"] / row["pyastar_whole_us"]
        out.append(row)
    return out


_COLUMNS = [
    ("map", "map", "{}"), ("size", "size", "{}"), ("plans", "plans", "{}"),
    ("alpha", "α", "{:g}"), ("weight_from", "r from", "{}"),
    ("classic_nodes", "nodes classic", "{:.0f}"), ("improved_nodes", "nodes improved", "{:.0f}"),
    ("nodes_ratio", "nodes i/c", "{:.3f}"),
    ("whole_us", "whole call µs improved", "{:.1f}"),
    ("pyastar_whole_us", "whole call µs pyastar2d", "{:.1f}"),
    ("whole_vs_pyastar", "whole call i/pyastar2d", "{:.2f}"),
    ("classic_us", "kernel µs classic", "{:.1f}"), ("improved_us", "kernel µs improved", "{:.1f}"),
    ("pyastar_us", "kernel µs pyastar2d", "{:.1f}"), ("time_ratio", "kernel i/c", "{:.3f}"),
    ("kernel_vs_pyastar", "kernel i/pyastar2d", "{:.2f}"),
    ("classic_len", "len classic", "{:.2f}"), ("improved_len", "len improved", "{:.2f}"),
    ("pyastar_len", "len pyastar2d", "{:.2f}"), ("len_ratio", "len i/c", "{:.3f}"),
    ("classic_clear", "clear classic", "{:.2f}"), ("improved_clear", "clear improved", "{:.2f}"),
    ("pyastar_clear", "clear pyastar2d", "{:.2f}"), ("field_ms", "o(n) ms", "{:.1f}"),
    ("classic_opt_err", "classic opt err", "{:.1e}"),
]


def _sections(rows: list[dict]) -> list[tuple[str, str, list[dict], str | None]]:
    """(label, heading, rows, summary line) for the MovingAI maps, then the project's scenario
    maps, each when there is one."""
    movingai = [r for r in rows if r.get("kind") != "scenario"]
    own = [r for r in rows if r.get("kind") == "scenario"]
    out = []
    if movingai:
        out.append(("MovingAI maps", f"MovingAI maps ({len(movingai)}; the means are over "
                    "these alone):", movingai, _summary(movingai)))
    if own:
        out.append(("scenario maps", "The project's scenario maps (listed apart, in no "
                    "mean):", own, _own_summary(own)))
    return out


def format_plan_bench(rows: list[dict]) -> str:
    """Markdown: a table of ``run_plan_bench`` rows for the MovingAI maps and its line of
    means, a table for the scenario maps and its line, and ``PYASTAR_NOTE`` when pyastar2d
    ran. Lengths and clearances are in cells of each map's planning grid; times are µs per
    plan. α and "r from" give the improved planner's alpha and ``weight_from`` ("goal":
    r = |n - goal| as docs/design.md prints it; "start": r = |n - start|, Pohl's dynamic
    weighting)."""
    parts = []
    for _, heading, part, summary in _sections(rows):
        table = TextTable(tuple(c[1] for c in _COLUMNS), [
            tuple(_cell(r, key, fmt) for key, _, fmt in _COLUMNS) for r in part])
        parts += [heading, table.markdown()] + ([summary] if summary else [])
    if any("pyastar_us" in r for r in rows):
        parts.append(PYASTAR_NOTE)
    return "\n\n".join(parts)


def _mean(rows: list[dict], key: str) -> float | None:
    vals = [r[key] for r in rows if key in r]
    return float(np.mean(vals)) if vals else None


def _summary(rows: list[dict]) -> str | None:
    """The line of means of the per-map ratios (MovingAI maps), or None without any ratio."""
    summary = []
    for key, label, fmt in (("nodes_ratio", "nodes i/c", "{:.3f}"),
                            ("time_ratio", "kernel time i/c", "{:.3f}"),
                            ("len_ratio", "len i/c", "{:.3f}"),
                            ("whole_vs_pyastar", "whole call i/pyastar2d", "{:.2f}x"),
                            ("kernel_vs_pyastar", "kernel i/pyastar2d", "{:.2f}x")):
        m = _mean(rows, key)
        if m is not None:
            summary.append(f"{label} {fmt.format(m)}")
    if not summary:
        return None
    setting = sorted({(r["alpha"], r["weight_from"]) for r in rows if "weight_from" in r})
    where = "; ".join(f"improved α={a:g}, r from {w}" for a, w in setting)
    maps = f"{len(rows)} MovingAI map" + ("s" if len(rows) != 1 else "")
    return (f"Mean over the {maps} of the per-map ratios: "
            + ", ".join(summary) + " (paper: nodes 0.65, time 0.73)"
            + (f" [{where}]" if where else ""))


def _own_summary(rows: list[dict]) -> str | None:
    """One clause per scenario map with its pyastar2d ratios (not averaged)."""
    each = [f"{r['map']} whole call {r['whole_vs_pyastar']:.2f}x, kernel "
            f"{r['kernel_vs_pyastar']:.2f}x" for r in rows if "whole_vs_pyastar" in r]
    return ("Improved A* / pyastar2d on the scenario maps, each on its own (in no mean): "
            + "; ".join(each)) if each else None


def _cell(r: dict, key: str, fmt: str) -> str:
    v = r.get(key)
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


# the terminal's tables: (title, ((row key, header), ...)); formats are those of _COLUMNS
_GROUPS = (
    ("nodes expanded per plan", (("map", "map"), ("size", "size"), ("plans", "plans"),
                                 ("classic_nodes", "classic"), ("improved_nodes", "improved"),
                                 ("nodes_ratio", "i/c"), ("field_ms", "o(n) ms"))),
    ("whole call against whole call, µs per plan", (
        ("map", "map"), ("whole_us", "improved"), ("pyastar_whole_us", "pyastar2d"),
        ("whole_vs_pyastar", "i/pyastar2d"))),
    ("kernel against kernel, µs per plan", (
        ("map", "map"), ("classic_us", "classic"), ("improved_us", "improved"),
        ("pyastar_us", "pyastar2d"), ("time_ratio", "i/c"),
        ("kernel_vs_pyastar", "i/pyastar2d"))),
    ("path length, cells", (("map", "map"), ("classic_len", "classic"),
                            ("improved_len", "improved"), ("pyastar_len", "pyastar2d"),
                            ("len_ratio", "i/c"), ("classic_opt_err", "classic opt err"))),
    ("min clearance along the path, cells", (
        ("map", "map"), ("classic_clear", "classic"), ("improved_clear", "improved"),
        ("pyastar_clear", "pyastar2d"))),
)


def plan_tables(rows: list[dict]) -> list[TextTable]:
    """The figures of ``format_plan_bench`` as tables narrow enough for a terminal (nodes,
    whole call, kernel, length, clearance), first for the MovingAI maps, then for the scenario
    maps; a column no row has (pyastar2d not run) is left out, the last table of each part has
    its summary line as caption."""
    fmts = {key: fmt for key, _, fmt in _COLUMNS}
    out = []
    for label, _, part, summary in _sections(rows):
        tables = []
        for title, cols in _GROUPS:
            cols = [(k, h) for k, h in cols if k == "map" or any(k in r for r in part)]
            tables.append(TextTable(tuple(h for _, h in cols), [
                tuple(_cell(r, k, fmts[k]) for k, _ in cols) for r in part],
                title=f"{label}: {title}", align=align_figures(len(cols))))
        if summary:
            tables[-1] = dataclasses.replace(tables[-1], caption=summary)
        out += tables
    return out
