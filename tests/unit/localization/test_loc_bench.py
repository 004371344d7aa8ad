"""The MCL benchmark runs end to end, and its naive baseline computes the same likelihood."""

import math

import numpy as np
import pytest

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
    diff = np.abs(fast - slow)
    assert np.mean(diff < 1e-3) > 0.95
    # the rest are float32 cell-boundary ties: a beam end on a cell edge is looked up in the
    # neighbouring cell, whose distance differs by at most one cell diagonal; a tie changes
    # that beam's log-likelihood by at most the steepest such step, and a particle has few
    sigma, dmax = cfg.measurement_noise_m, cfg.max_likelihood_distance_m
    d = np.linspace(0.0, dmax, 2001)
    norm = 1.0 / (sigma * math.sqrt(2 * math.pi))

    def logp(x):
        x = np.minimum(x, dmax)
        return np.log(cfg.z_hit * norm * np.exp(-0.5 * (x / sigma) ** 2)
                      + cfg.z_rand / field.range_max_m)

    one_tie = float(np.max(np.abs(logp(d) - logp(d + grid.resolution_m * math.sqrt(2)))))
    assert diff.max() <= 3 * one_tie + 1e-3


def test_bench_smoke():
    rows = run_mcl_bench((40,), updates=3, warmup=1, baseline_updates=1)
    assert [r["mode"] for r in rows] == ["forced", "KLD [50, 5000]"]
    assert rows[0]["n_particles"] == 40 and rows[0]["n_beams"] == 120
    # speed is the benchmark's to report; here: every figure is there and consistent
    for r in rows:
        assert r["step_mean_ms"] > 0 and r["step_p90_ms"] >= 0 and r["updates"] == 3
        assert r["speedup_x"] == pytest.approx(r["baseline_likelihood_ms"]
                                               / r["likelihood_mean_ms"])
    table = format_mcl_bench(rows)
    assert table.count("\n") == 3 and "| 40 | forced | 120 |" in table
