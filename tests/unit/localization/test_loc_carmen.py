"""Recorded laser logs (CARMEN) and MCL on them (``dfcoa-net localize``): the parser, the raw
odometry between scans, the map from the log, and the filter against the corrected poses of
the project's real logs."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from dfcoa_net.cli import app
from dfcoa_net.config import MclConfig
from dfcoa_net.localization.carmen import LogError, map_from_log, parse_carmen
from dfcoa_net.ops.localize import localize


def _flaser(ranges, pose, t):
    r = " ".join(f"{v:g}" for v in ranges)
    x, y, th = pose
    return f"FLASER {len(ranges)} {r} {x} {y} {th} {x} {y} {th} {t} host {t}"


def test_raw_odometry_is_chained_from_the_odom_lines_between_scans():
    # the robot drives 1 m along x per scan; its wheels report 0.9 m (10 % short) each time
    lines = []
    for k in range(4):
        truth = (float(k), 0.0, 0.0)
        lines.append(_flaser([5.0, 50.0, 3.0], truth, k))
        lines.append(f"ODOM {k} 0 0 0 0 0 {k} host {k}")  # the restart from the corrected pose
        lines.append(f"ODOM {k + 0.9} 0 0 0 0 0 {k} host {k}")  # the wheels, up to the next
    log = parse_carmen(lines)
    assert log.n_beams == 3 and log.max_range_m == 50.0
    assert np.isinf(log.ranges_m[:, 1]).all()  # the no-return reading
    assert np.allclose(log.odometry[:, 0], [0.0, 0.9, 1.8, 2.7])
    assert np.allclose(log.truth[:, 0], [0.0, 1.0, 2.0, 3.0])


def test_a_turning_robot_keeps_its_heading_in_the_chain():
    lines = []
    for k in range(5):  # a quarter turn per scan, in place
        th = k * math.pi / 2
        lines += [_flaser([1.0, 2.0], (0.0, 0.0, th), k), f"ODOM 0 0 {th} 0 0 0 {k} h {k}",
                  f"ODOM 0 0 {th + math.pi / 2} 0 0 0 {k} h {k}"]
    log = parse_carmen(lines)
    assert np.allclose(np.cos(log.odometry[:, 2]), np.cos(log.truth[:, 2]), atol=1e-9)


def test_a_broken_log_is_one_clear_error(tmp_path):
    with pytest.raises(LogError, match="line 1"):
        parse_carmen(["FLASER 3 1.0 2.0"], "x.log")
    with pytest.raises(LogError, match="0 FLASER"):
        parse_carmen(["ODOM 0 0 0"], "x.log")
    bad = tmp_path / "bad.log"
    bad.write_text("FLASER 180 1 2 3\n")
    res = CliRunner().invoke(app, ["localize", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "bad.log" in res.output and "Traceback" not in res.output


def _log(shared_data, name):
    with gzip.open(shared_data / "laser" / f"{name}-corrected.log.gz", "rt") as fh:
        return parse_carmen(fh, name)


def test_the_map_from_the_log_holds_its_returns(shared_data):
    log = _log(shared_data, "aces")
    grid = map_from_log(log)
    # the returns of a scan seen from its corrected pose land on blocked cells (or next to one)
    k = 100
    ang = log.angle_min_rad + log.angle_increment_rad * np.arange(log.n_beams)
    ok = np.isfinite(log.ranges_m[k])
    x, y, th = log.truth[k]
    pts = np.column_stack([x + log.ranges_m[k][ok] * np.cos(th + ang[ok]),
                           y + log.ranges_m[k][ok] * np.sin(th + ang[ok])])
    assert np.mean(grid.distance_at(pts) <= 2 * grid.resolution_m) > 0.9


@pytest.mark.parametrize("name", ["aces", "csail", "freiburg-101"])
def test_mcl_follows_the_corrected_poses_of_a_real_log(shared_data, name):
    log = _log(shared_data, name)
    summary, _runs = localize(log, map_from_log(log), MclConfig(), seeds=[0])
    (row,) = summary["seeds"]
    assert row["lost_fraction"] == 0.0 and row["position_rms_m"] <= 0.2
    # the raw odometry alone drifts far away: the filter is what holds the track
    assert summary["raw_odometry_error_m"]["max"] > 1.0


def test_a_filter_that_starts_lost_recovers_with_lose_and_recover(shared_data):
    """Started 3 m off the first corrected pose (a kidnapped robot), the filter finds the
    track again with AMCL's lose-and-recover, and does not without it (aces, seed 1)."""
    from dfcoa_net.ops.localize import localize_config, run_seed

    log = _log(shared_data, "aces")
    grid = map_from_log(log)
    cfg, lidar = localize_config(log, MclConfig(), 1000)
    assert cfg.recovery_alpha_slow > 0 and cfg.recovery_alpha_fast > 0
    off = cfg.model_copy(update={"recovery_alpha_slow": 0.0, "recovery_alpha_fast": 0.0})
    with_r = run_seed(log, grid, cfg, lidar, 1, start_offset_m=3.0).figures(log, 1.0)
    without = run_seed(log, grid, off, lidar, 1, start_offset_m=3.0).figures(log, 1.0)
    assert with_r["on_track_from_scan"] is not None and not with_r["lost_after_on_track"]
    assert without["on_track_from_scan"] is None or without["lost_after_on_track"]
