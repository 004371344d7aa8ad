"""Planner benchmark: improved vs classic A* vs pyastar2d (docs/design.md section 5; paper
Eq. 12-13).

Owns ``run_plan_bench`` (measure) and ``format_plan_bench`` (Markdown table);
``dfcoa-net bench plan`` runs it.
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

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import PlannerConfig
from ..maps import OccupancyGrid, load_movingai_blocked, load_movingai_scen
from ..planning import GridPlanner, WorldPlanner, path_length, snap_to_free, warmup


def default_data_dir() -> Path:
    """``shared/data/movingai`` beside the repository (where CI and a checkout lay it)."""
    repo = Path(__file__).resolve().parents[2]
    for cand in (repo.parent / "shared", repo.parent.parent / "shared"):
        if (cand / "data" / "movingai").is_dir():
            return cand / "data" / "movingai"
    raise FileNotFoundError("no shared/data/movingai beside the repository: pass --data-dir")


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


def _movingai_cases(maps: Iterable[str | Path], rows_per_map: int) -> list[tuple]:
    cases = []
    for m in maps:
        m = Path(m)
        scen = m.with_name(f"{m.stem}-random-1.scen")
        rows = load_movingai_scen(scen)
        idx = np.unique(np.linspace(0, len(rows) - 1, min(rows_per_map, len(rows))).round())
        picked = [rows[int(i)] for i in idx]
        cases.append((m.stem, "movingai", load_movingai_blocked(m), 1.0,
                      [(r["start"], r["goal"]) for r in picked],
                      [r["optimal_length"] for r in picked]))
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


def _pyastar():
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


def run_plan_bench(
    maps: Iterable[str | Path] | None = None,
    rows_per_map: int = 50,
    scenarios: Sequence[BenchCase] = (),
    planner: PlannerConfig | None = None,
    repeats: int = 3,
    use_pyastar: bool = True,
    data_dir: str | Path | None = None,
) -> list[dict]:
    """One row per map: means over its queries. ``maps`` defaults to every ``*.map`` with a
    ``-random-1.scen`` in ``data_dir``; ``planner`` defaults to ``PlannerConfig()``."""
    cfg = planner or PlannerConfig()
    if maps is None:
        maps = sorted(p for p in Path(data_dir or default_data_dir()).glob("*.map")
                      if p.with_name(f"{p.stem}-random-1.scen").exists())
    cases = _movingai_cases(maps, rows_per_map) + [_scenario_case(c) for c in scenarios]
    pyastar2d = _pyastar() if use_pyastar else None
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
        cells = []
        for key, _, fmt in _COLUMNS:
            v = r.get(key)
            cells.append("–" if v is None or (isinstance(v, float) and math.isnan(v))
                         else fmt.format(v))
        lines.append("| " + " | ".join(cells) + " |")
    summary = []
    for key, label in (("nodes_ratio", "nodes i/c"), ("time_ratio", "time i/c"),
                       ("len_ratio", "len i/c"),
                       ("improved_vs_pyastar_time", "time i/pyastar2d")):
        vals = [r[key] for r in rows if key in r]
        if vals:
            summary.append(f"{label} {np.mean(vals):.3f}")
    if summary:
        lines.append("")
        setting = sorted({(r["alpha"], r["weight_from"]) for r in rows if "weight_from" in r})
        where = "; ".join(f"improved α={a:g}, r from {w}" for a, w in setting)
        lines.append("Mean over maps: " + ", ".join(summary) + " (paper: nodes 0.65, time 0.73)"
                     + (f" [{where}]" if where else ""))
    return "\n".join(lines)
