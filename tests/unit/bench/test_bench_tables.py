"""The benchmarks' terminal tables: the expected rows, figures the same as their Markdown, and
narrow enough for an 80-column terminal without folding a figure."""

from __future__ import annotations

from rich.console import Console

from dfcoa_net.bench.lidar import format_lidar_bench, lidar_table
from dfcoa_net.bench.mcl import format_mcl_bench, mcl_tables
from dfcoa_net.bench.plan import format_plan_bench, plan_tables
from dfcoa_net.bench.tick import format_tick_bench, tick_table
from dfcoa_net.bench.up import security_table, up_table


def _text(tables) -> str:
    console = Console(width=80, record=True, file=open("/dev/null", "w"))  # noqa: SIM115
    console.print(*(t.rich() for t in tables))
    text = console.export_text()
    assert max(len(ln) for ln in text.splitlines()) <= 80
    return text


def _body(text: str) -> list[list[str]]:
    return [[c.strip() for c in ln.split("│")[1:-1]] for ln in text.splitlines()
            if ln.startswith("│")]


MCL = [dict(mode="forced", n_particles=500, n_beams=120, updates=300, step_mean_ms=0.202,
            step_p90_ms=0.214, likelihood_mean_ms=0.126, likelihood_p90_ms=0.128,
            baseline_likelihood_ms=17.8, speedup_x=141.3),
       dict(mode="KLD [50, 5000]", n_particles=84, n_beams=120, updates=300, step_mean_ms=0.073,
            step_p90_ms=0.087, likelihood_mean_ms=0.027, likelihood_p90_ms=0.035,
            baseline_likelihood_ms=4.1, speedup_x=151.9)]


def test_mcl_tables():
    body = _body(_text(mcl_tables(MCL)))
    assert body == [["500", "forced", "120", "300", "0.202", "0.214"],
                    ["84", "KLD [50, 5000]", "120", "300", "0.073", "0.087"],
                    ["500", "0.126", "0.128", "17.8", "141x"],
                    ["84", "0.027", "0.035", "4.1", "152x"]]
    assert "| 500 | forced | 120 | 300 | 0.202 | 0.214 | 0.126 | 0.128 | 17.8 | 141x |" in (
        format_mcl_bench(MCL))


def test_lidar_and_tick_tables():
    rows = [dict(case="lidar scan", robots=64, beams=360, samples=100, mean_ms=2.52, p90_ms=2.67,
                 baseline_ms=615.5, speedup_x=244.2),
            dict(case="world sense+step", robots=4, beams=360, samples=200, mean_ms=0.41,
                 p90_ms=0.48, baseline_ms=None, speedup_x=None)]
    body = _body(_text([lidar_table(rows)]))
    assert body[0] == ["lidar scan", "64", "360", "100", "2.52", "2.67", "615.5", "244x"]
    assert body[1][1:] == ["4", "360", "200", "0.41", "0.48", "-", "-"]
    assert "| lidar scan | 64 | 360 | 100 | 2.52 | 2.67 | 615.5 | 244x |" in (
        format_lidar_bench(rows))
    tick = dict(agents=4, ticks=900, sim_s=90.0, build_s=0.3, run_s=1.66, dt_ms=100.0,
                parts_ms={"leader": (0.137, 0.185), "tick": (1.84, 2.309)})
    text = _text([tick_table(tick)])
    assert _body(text) == [["leader", "0.137", "0.185"], ["tick", "1.840", "2.309"]]
    assert "54.2x real time" in " ".join(text.split())
    assert format_tick_bench(tick).splitlines()[2:4] == ["| part | mean ms | p90 ms |",
                                                         "|---|---:|---:|"]


def test_up_and_security_tables():
    r = dict(agents=4, mode="lockstep", security="secured", speed=1.0, dt_s=0.1, ticks=865,
             startup_s=5.1, up_wall_s=4.59, simulate_wall_s=1.8, sim_ticks=900, deadline_misses=0,
             latency_ms=dict(p50=3.29, p90=4.68, p99=6.24, max=11.85),
             compute_ms=dict(p50=0.5, p99=1.2), rss_mb={"agent1": 202, "router": 80},
             cpu_s={"world": 3.1})
    body = _body(_text([up_table(r)]))
    assert ["start-up (supervisor start -> tick 0)", "5.10 s"] in body
    assert ["loop latency p50 / p90 / p99 / max", "3.29 / 4.68 / 6.24 / 11.85 ms"] in body
    slow = dict(r, up_wall_s=2 * 4.59)
    text = _text([security_table({"insecure": [r], "secured": [slow], "tls": [r]})])
    assert ["run after start-up, s", "4.59", "9.18", "4.59", "2.00", "1.00"] in _body(text)


def test_plan_tables_leave_out_pyastar_when_it_did_not_run():
    row = dict(map="room-32-32-4", kind="movingai", size="32x32", alpha=-0.5,
               weight_from="start", plans=50, field_ms=0.0, classic_opt_err=4.7e-9,
               classic_nodes=81.0, improved_nodes=43.0, classic_us=14.5, improved_us=11.8,
               classic_len=21.25, improved_len=20.79, classic_clear=1.0, improved_clear=0.8,
               nodes_ratio=0.533, time_ratio=0.813, len_ratio=0.977, whole_us=30.2)
    tables = plan_tables([row])
    assert [t.title for t in tables] == [
        f"MovingAI maps: {t}" for t in ("nodes expanded per plan",
                                        "whole call against whole call, µs per plan",
                                        "kernel against kernel, µs per plan",
                                        "path length, cells",
                                        "min clearance along the path, cells")]
    assert all("pyastar2d" not in t.columns and "i/pyastar2d" not in t.columns for t in tables)
    assert tables[1].rows == [("room-32-32-4", "30.2")]
    assert tables[2].rows == [("room-32-32-4", "14.5", "11.8", "0.813")]
    assert tables[-1].caption == format_plan_bench([row]).splitlines()[-1]
    assert _body(_text(tables))[0] == ["room-32-32-4", "32x32", "50", "81", "43", "0.533",
                                       "0.0"]
