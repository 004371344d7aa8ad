"""The MCL benchmark runs end to end, and its naive baseline computes the same likelihood."""

import math

import numpy as np

from dfcoa_net.bench.mcl import (
    bench_map,
    format_mcl_bench,
    naive_log_likelihood,
    run_mcl_bench,
)
from dfcoa_net.config import MclConfig
from dfcoa_net.localization import LikelihoodField


def test_baseline_agrees_with_the_vectorised_field():
    grid, cfg = bench_map(), MclConfig()
    field = LikelihoodField(grid, cfg)
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-1, 36, 40), rng.uniform(-1, 36, 40),
                             rng.uniform(-math.pi, math.pi, 40)])
    a = np.linspace(-math.pi, math.pi, 30, endpoint=False)
    r = rng.uniform(0.5, 9.0, 30)
    beams = np.column_stack([r * np.cos(a), r * np.sin(a)])
    fast = field.log_likelihood(poses, beams)
    slow = naive_log_likelihood(grid, cfg, field.range_max_m, poses, beams)
    assert np.mean(np.abs(fast - slow) < 1e-3) > 0.95  # float32 cell-boundary ties aside


def test_bench_smoke():
    rows = run_mcl_bench((40,), updates=3, warmup=1, baseline_updates=1)
    assert [r["mode"] for r in rows] == ["forced", "KLD [50, 5000]"]
    assert rows[0]["n_particles"] == 40 and rows[0]["n_beams"] == 120
    assert all(r["step_mean_ms"] > 0 and r["speedup_x"] > 0 for r in rows)
    table = format_mcl_bench(rows)
    assert table.count("\n") == 3 and "| 40 | forced | 120 |" in table
