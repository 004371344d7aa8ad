"""Benchmark: the networked fleet (``dfcoa-net up``) against the in-process reference run.

For a given mode and fleet size it runs a real ``up`` (router, world, leader, recorder, N agent
processes) on a scenario shortened to ``sim_s`` seconds, and reports: start-up time (supervisor
start to the world's first tick), the run's speed against real time, loop latency
percentiles and deadline misses (from the run's metrics.json), and the peak resident memory of
each process. Start-up and speed come from the supervisor's own session: when it saw clock(0)
and the last clock tick (no log is parsed). The baseline side by side is ``simulate`` of the
same scenario in this process.

``run_security_bench`` runs the same benchmark with the fleet ``--insecure`` (the baseline),
secured (credentials per process and the router's access control, the default) and secured
over mutual TLS, interleaved ``repeat`` times, and ``format_security_bench`` prints the three
side by side with their ratios to the baseline (docs/design.md section 13).
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from pathlib import Path

import psutil

from dfcoa_net.config import Mode, Scenario
from dfcoa_net.maps import OccupancyGrid

SECURITY = {"insecure": {"insecure": True}, "secured": {}, "tls": {"tls": True}}


def run_up_bench(scenario: Scenario, grid: OccupancyGrid, sim_s: float, mode: Mode,
                 speed: float = 1.0, security: str = "secured") -> dict:
    from dfcoa_net.engine import run_simulation
    from dfcoa_net.ops.request import Security, resolve_request
    from dfcoa_net.ops.supervisor import run_fleet

    sc = scenario.with_overrides(duration_s=sim_s, settle_s=0.0)
    t0 = time.perf_counter()
    rec = run_simulation(sc, grid)
    sim_wall = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="dfcoa-bench-") as tmp:
        run_dir = Path(tmp) / "run"
        req = resolve_request(sc, grid, run_dir, mode=mode, speed=speed,
                              fleet=f"bench{int(time.time()) % 100000}",
                              security=Security(**SECURITY[security]))
        res = run_fleet(req, echo=lambda _m: None)
        # the mission is cut to sim_s on purpose: the time cap is the one expected failure
        capped = res.verdict is not None and set(res.verdict["codes"]) <= {"duration"}
        if (res.rc != 0 and not capped) or res.first_tick_at_s is None:
            # kept: the temporary directory goes when this block ends, the logs must not
            kept = shutil.move(run_dir, tempfile.mkdtemp(prefix="dfcoa-bench-failed-"))
            raise RuntimeError(f"up failed ({res.rc}); its run directory, logs included: "
                               f"{kept}")
        metrics = json.loads((run_dir / "metrics.json").read_text())
        procs = [*res.procs.procs, *([res.procs.forker] if res.procs.forker else [])]
        rss = {p.name: p.stats.max_rss_kb / 1024 for p in procs}
        uss = {p.name: p.stats.max_uss_kb / 1024 for p in procs}
        pss = {p.name: p.stats.max_pss_kb / 1024 for p in procs}
        cpu = {p.name: p.stats.cpu_s for p in procs}
        me = psutil.Process().memory_full_info()  # the supervisor: this process
    # the supervisor saw clock(0) and the last clock: the run between is (ticks - 1) periods
    ticks = res.last_tick + 1
    up_wall = (res.last_tick_at_s - res.first_tick_at_s) * ticks / max(ticks - 1, 1)
    return {"agents": sc.formation.n_agents, "mode": mode.value, "speed": speed, "dt_s": sc.dt_s,
            "security": security,
            "ticks": ticks, "up_wall_s": up_wall,
            "startup_s": res.first_tick_at_s - res.started_at_s, "sim_ticks": rec.ticks,
            "simulate_wall_s": sim_wall, "latency_ms": metrics["latency_ms"],
            "deadline_misses": metrics["deadline_misses"],
            "compute_ms": metrics["agent_compute_ms"], "rss_mb": rss, "uss_mb": uss,
            "pss_mb": pss, "supervisor_pss_mb": getattr(me, "pss", 0) / 2**20, "cpu_s": cpu,
            "fork_server": res.procs.forker is not None}


def up_table(r: dict):
    from dfcoa_net.tables import TextTable

    sim_s = r["ticks"] * r["dt_s"]
    lat = r["latency_ms"] or {}
    comp = r["compute_ms"] or {}
    agents_rss = [v for k, v in r["rss_mb"].items() if k.startswith("agent")]
    others = ", ".join(f"{k} {v:.0f}" for k, v in r["rss_mb"].items() if not k.startswith("agent"))
    rows = [
        ("start-up (supervisor start -> tick 0)", f"{r['startup_s']:.2f} s"),
        ("run after start-up", f"{r['up_wall_s']:.2f} s = {sim_s / r['up_wall_s']:.1f}x real "
         "time"),
        ("baseline: simulate in one process", f"{r['simulate_wall_s']:.2f} s = "
         f"{r['sim_ticks'] * r['dt_s'] / r['simulate_wall_s']:.1f}x real time"),
        ("up / simulate wall time", f"{r['up_wall_s'] / r['simulate_wall_s']:.2f}"),
        ("loop latency p50 / p90 / p99 / max", " / ".join(
            f"{lat.get(q, float('nan')):.2f}" for q in ("p50", "p90", "p99", "max")) + " ms"),
        ("deadline misses", f"{r['deadline_misses']}"),
        ("agent compute p50 / p99", " / ".join(
            f"{comp.get(q, float('nan')):.2f}" for q in ("p50", "p99")) + " ms"),
        *([("RSS per agent (max)", f"{max(agents_rss):.0f} MB")] if agents_rss else []),
        ("RSS of the others", f"{others} (MB)"),
        *_memory_rows(r),
        ("CPU time per process (s, sampled every 0.5 s)", ", ".join(
            f"{k} {v:.1f}" for k, v in r.get("cpu_s", {}).items())),
    ]
    title = (f"dfcoa-net up, {r['agents']} agents, {r['mode']}, {r.get('security', 'secured')}"
             + (f" at {r['speed']}x" if r["mode"] == "realtime" else "")
             + f", {r['ticks']} ticks ({sim_s:.0f} s of sim)")
    return TextTable(("figure", "value"), rows, title=title, align="lr")


def _memory_rows(r: dict) -> list[tuple[str, str]]:
    """USS (what each process alone holds) and PSS (shared pages split among their users):
    the fleet's real cost when its processes share the fork server's pages."""
    if "uss_mb" not in r:
        return []
    agents = [k for k in r["uss_mb"] if k.startswith("agent")]
    fleet = sum(r["pss_mb"].values()) + r["supervisor_pss_mb"]
    others = ", ".join(f"{k} {r['uss_mb'][k]:.0f}/{r['pss_mb'][k]:.0f}"
                       for k in r["uss_mb"] if not k.startswith("agent"))
    return [
        ("processes", "forked from the fork server" if r.get("fork_server") else
         "each a new interpreter"),
        *([("USS / PSS per agent (max)", f"{max(r['uss_mb'][k] for k in agents):.0f} / "
            f"{max(r['pss_mb'][k] for k in agents):.0f} MB")] if agents else []),
        ("USS / PSS of the others", f"{others} (MB)"),
        ("PSS of the whole fleet (every process, the supervisor included)", f"{fleet:.0f} MB"),
    ]


def format_up_bench(r: dict) -> str:
    return up_table(r).markdown()


def run_security_bench(scenario: Scenario, grid: OccupancyGrid, sim_s: float, mode: Mode,
                       speed: float = 1.0, repeat: int = 3, progress=None) -> dict:
    """Every security setting ``repeat`` times, interleaved (a slow spell of the machine
    falls on all three alike); the runs of each setting."""
    runs: dict[str, list[dict]] = {k: [] for k in SECURITY}
    for i in range(repeat):
        for name in SECURITY:
            if progress is not None:
                progress(f"run {i + 1}/{repeat}: {name}")
            runs[name].append(run_up_bench(scenario, grid, sim_s, mode, speed, name))
    return runs


def _median(xs: list[float]) -> float:
    ys = sorted(xs)
    n = len(ys)
    return ys[n // 2] if n % 2 else (ys[n // 2 - 1] + ys[n // 2]) / 2


def security_table(runs: dict[str, list[dict]]):
    """Medians of each setting side by side, and each setting's ratio to ``insecure``."""
    from dfcoa_net.tables import TextTable, align_figures

    figures = {
        "start-up (supervisor start -> tick 0), s": lambda r: r["startup_s"],
        "run after start-up, s": lambda r: r["up_wall_s"],
        "loop latency p50, ms": lambda r: r["latency_ms"]["p50"],
        "loop latency p99, ms": lambda r: r["latency_ms"]["p99"],
        "agent compute p50, ms": lambda r: r["compute_ms"]["p50"],
        "deadline misses": lambda r: r["deadline_misses"],
        "router RSS, MB": lambda r: r["rss_mb"].get("router", float("nan")),
    }
    names = list(runs)
    first = runs[names[0]][0]
    rows = []
    for label, get in figures.items():
        med = [_median([float(get(r)) for r in runs[n]]) for n in names]
        ratios = [f"{m / med[0]:.2f}" if med[0] else "-" for m in med[1:]]
        rows.append((label, *(f"{m:.2f}" for m in med), *ratios))
    sim_s = first["ticks"] * first["dt_s"]
    speed = [_median([sim_s / r["up_wall_s"] for r in runs[n]]) for n in names]
    rows.append(("speed, x real time", *(f"{v:.1f}" for v in speed),
                 *(f"{v / speed[0]:.2f}" for v in speed[1:])))
    return TextTable(("figure", *names, *(f"{n} / insecure" for n in names[1:])), rows,
                     title=f"dfcoa-net up, {first['agents']} agents, {first['mode']}, "
                     f"{first['ticks']} ticks, median of {len(runs[names[0]])} interleaved "
                     "runs each", align=align_figures(2 * len(names)))


def format_security_bench(runs: dict[str, list[dict]]) -> str:
    return security_table(runs).markdown()
