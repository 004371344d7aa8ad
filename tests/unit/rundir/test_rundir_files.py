"""The engine's recording: a short in-process run, saved as arrays.npz and loaded back unchanged."""

from __future__ import annotations

import numpy as np

from dfcoa_net.engine import run_simulation
from dfcoa_net.loader import load_scenario
from dfcoa_net.maps import grid_from_config
from dfcoa_net.metrics.run import run_metrics
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.files import load_recording, save_recording


def test_short_run_records_and_round_trips(configs_dir, tmp_path):
    sc, base = load_scenario(configs_dir / "scenario2.toml")
    sc = sc.with_overrides(duration_s=3.0)
    grid = grid_from_config(sc.map, base)
    rec = run_simulation(sc, grid)
    assert rec.ticks == 30 and rec.poses.shape == (30, 4, 3) and rec.cmd.shape == (30, 4, 2)
    # agents start on their slots: tick 0 has the VL pose plus the rotated offsets
    vl = rec.vl_pose[0]
    c, s = np.cos(vl[2]), np.sin(vl[2])
    slots = vl[:2] + rec.offsets @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(rec.poses[0, :, :2], slots, atol=1e-12)
    # every recorded mode is a real one (index -1 would mean a status with an unknown mode)
    assert rec.mode.min() >= 0 and rec.mode.max() < len(rec.mode_names)
    assert rec.mode_names[int(rec.mode[0, 0])] == "formation"
    save_recording(rec, tmp_path / "arrays.npz")
    assert [p.name for p in tmp_path.iterdir()] == ["arrays.npz"]  # no temporary left
    back = load_recording(tmp_path / "arrays.npz")
    for name in Recording.ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    assert back.collisions == rec.collisions and back.mode_names == rec.mode_names
    m1, _ = run_metrics(rec, grid, sc)
    m2, _ = run_metrics(back, grid, sc)
    assert m1 == m2 and m1["ticks"] == 30
