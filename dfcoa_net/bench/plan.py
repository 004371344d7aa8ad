"""Planner benchmark: improved vs classic A* vs pyastar2d (docs/design.md section 5; paper
Eq. 12-13).

Owns ``run_plan_bench`` (measure), ``format_plan_bench`` (one Markdown table, for the docs) and
``plan_tables`` (the same figures as four narrower tables, for a terminal);
``dfcoa-net bench plan`` runs it. The MovingAI maps are found by ``dfcoa_net.bench.data``.
Every planner runs in the same process on the same queries, interleaved, each query repeated
and the fastest repeat kept, so machine noise hits all of them alike. Per-map work (padding,
move mask, the o(n) field, pyastar2d's weight array) is done before timing; the o(n)
precomputation is reported in its own column.

What "time" means: for classic and improved A*, ``PlanResult.seconds`` (search, path
reconstruction and, for improved, line-of-sight shortening; numba compilation excluded by a
warm-up); for pyastar2d, the wall time of ``pyastar2d.astar_path``. pyastar2d solves a slightly
different problem (a diagonal step costs 1 and corners may be cut), so its lengths are measured
Euclidean along its path, not compared for optimality.

The paper claims about 0.65x nodes and 0.73x time for improved vs classic A*; measure it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import PlannerConfig
from ..maps import MapError, OccupancyGrid, load_movingai_blocked, load_movingai_scen
from ..planning import GridPlanner, WorldPlanner, path_length, snap_to_free, warmup
from ..tables import TextTable, align_figures
from .data import DataError, find_scen, movingai_maps, resolve_data, scen_candidates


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
                names = ", ".join(p.name for p in scen_candidates(m))
                raise DataError(f"{m}: no scenario file (looked for {names})")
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


def pyastar_module():
    """The ``pyastar2d`` module, or None when it is not installed (the bench extra)."""
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


def run_plan_bench(
    maps: Iterable[str | Path | tuple[Path, Path]] | None = None,
    rows_per_map: int = 50,
    scenarios: Sequence[BenchCase] = (),
    planner: PlannerConfig | None = None,
    repeats: int = 3,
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
        weights = np.where(blocked, np.inf, 1.0).astype(np.float32)
        acc: dict[str, list[float]] = {}
        worst_opt_err = 0.0
        for qi, (s, g) in enumerate(queries):
            best = {"classic": math.inf, "improved": math.inf, "pyastar": math.inf}
            for _ in range(repeats):
                rc = gp.plan(s, g, "classic")
                ri = gp.plan(s, g, "improved", **params)
                best["classic"] = min(best["classic"], rc.seconds)
                best["improved"] = min(best["improved"], ri.seconds)
                if pyastar2d is not None:
                    t = time.perf_counter()
                    pp = pyastar2d.astar_path(weights, (s[1], s[0]), (g[1], g[0]),
                                              allow_diagonal=True)
                    best["pyastar"] = min(best["pyastar"], time.perf_counter() - t)
            if not rc.found:
                continue
            if qi < len(optimal):
                worst_opt_err = max(worst_opt_err, abs(rc.length - optimal[qi]))
            vals = {
                "classic_nodes": rc.expanded, "improved_nodes": ri.expanded,
                "classic_us": best["classic"] * 1e6, "improved_us": best["improved"] * 1e6,
                "classic_len": rc.length, "improved_len": ri.length,
                "classic_clear": rc.min_clearance_cells, "improved_clear": ri.min_clearance_cells,
            }
            if pyastar2d is not None and pp is not None:
                cells = [(int(c), int(r)) for r, c in pp]
                vals.update(pyastar_us=best["pyastar"] * 1e6, pyastar_len=path_length(cells),
                            pyastar_clear=gp.clearance(cells))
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
            if "pyastar_us" in row:
                row["improved_vs_pyastar_time"] = row["improved_us"] / row["pyastar_us"]
        out.append(row)
    return out


_COLUMNS = [
    ("map", "map", "{}"), ("size", "size", "{}"), ("plans", "plans", "{}"),
    ("alpha", "α", "{:g}"), ("weight_from", "r from", "{}"),
    ("classic_nodes", "nodes classic", "{:.0f}"), ("improved_nodes", "nodes improved", "{:.0f}"),
    ("nodes_ratio", "nodes i/c", "{:.3f}"),
    ("classic_us", "µs classic", "{:.1f}"), ("improved_us", "µs improved", "{:.1f}"),
    ("pyastar_us", "µs pyastar2d", "{:.1f}"), ("time_ratio", "time i/c", "{:.3f}"),
    ("improved_vs_pyastar_time", "time i/pyastar2d", "{:.2f}"),
    ("classic_len", "len classic", "{:.2f}"), ("improved_len", "len improved", "{:.2f}"),
    ("pyastar_len", "len pyastar2d", "{:.2f}"), ("len_ratio", "len i/c", "{:.3f}"),
    ("classic_clear", "clear classic", "{:.2f}"), ("improved_clear", "clear improved", "{:.2f}"),
    ("pyastar_clear", "clear pyastar2d", "{:.2f}"), ("field_ms", "o(n) ms", "{:.1f}"),
    ("classic_opt_err", "classic opt err", "{:.1e}"),
]


def format_plan_bench(rows: list[dict]) -> str:
    """Markdown table of ``run_plan_bench`` rows plus a mean-of-ratios line. Lengths and
    clearances are in cells of each map's planning grid; times are µs per plan. The columns α
    and "r from" give the improved planner's alpha and ``weight_from`` ("goal": r = |n - goal|
    as docs/design.md prints it; "start": r = |n - start|, Pohl's dynamic weighting)."""
    head = "| " + " | ".join(c[1] for c in _COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in _COLUMNS) + "|"
    lines = [head, sep]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r, key, fmt) for key, _, fmt in _COLUMNS) + " |")
    summary = _summary(rows)
    if summary:
        lines += ["", summary]
    return "\n".join(lines)


def _summary(rows: list[dict]) -> str | None:
    """The mean-of-ratios line, or None without any ratio."""
    summary = []
    for key, label in (("nodes_ratio", "nodes i/c"), ("time_ratio", "time i/c"),
                       ("len_ratio", "len i/c"),
                       ("improved_vs_pyastar_time", "time i/pyastar2d")):
        vals = [r[key] for r in rows if key in r]
        if vals:
            summary.append(f"{label} {np.mean(vals):.3f}")
    if not summary:
        return None
    setting = sorted({(r["alpha"], r["weight_from"]) for r in rows if "weight_from" in r})
    where = "; ".join(f"improved α={a:g}, r from {w}" for a, w in setting)
    return ("Mean over maps: " + ", ".join(summary) + " (paper: nodes 0.65, time 0.73)"
            + (f" [{where}]" if where else ""))


def _cell(r: dict, key: str, fmt: str) -> str:
    v = r.get(key)
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


# the terminal's tables: (title, ((row key, header), ...)); formats are those of _COLUMNS
_GROUPS = (
    ("nodes expanded per plan", (("map", "map"), ("size", "size"), ("plans", "plans"),
                                 ("classic_nodes", "classic"), ("improved_nodes", "improved"),
                                 ("nodes_ratio", "i/c"), ("field_ms", "o(n) ms"))),
    ("time per plan, µs", (("map", "map"), ("classic_us", "classic"),
                           ("improved_us", "improved"), ("pyastar_us", "pyastar2d"),
                           ("time_ratio", "i/c"), ("improved_vs_pyastar_time", "i/pyastar2d"))),
    ("path length, cells", (("map", "map"), ("classic_len", "classic"),
                            ("improved_len", "improved"), ("pyastar_len", "pyastar2d"),
                            ("len_ratio", "i/c"), ("classic_opt_err", "classic opt err"))),
    ("min clearance along the path, cells", (
        ("map", "map"), ("classic_clear", "classic"), ("improved_clear", "improved"),
        ("pyastar_clear", "pyastar2d"))),
)


def plan_tables(rows: list[dict]) -> list[TextTable]:
    """The figures of ``format_plan_bench`` as four tables narrow enough for a terminal
    (nodes, time, length, clearance); a column no row has (pyastar2d not run) is left out,
    the last table's caption is the mean-of-ratios line."""
    fmts = {key: fmt for key, _, fmt in _COLUMNS}
    out = []
    for title, cols in _GROUPS:
        cols = [(k, h) for k, h in cols if k == "map" or any(k in r for r in rows)]
        out.append(TextTable(tuple(h for _, h in cols), [
            tuple(_cell(r, k, fmts[k]) for k, _ in cols) for r in rows], title=title,
            align=align_figures(len(cols))))
    summary = _summary(rows)
    if summary:
        out[-1] = dataclasses.replace(out[-1], caption=summary)
    return out
