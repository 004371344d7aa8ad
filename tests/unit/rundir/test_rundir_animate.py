"""The run's animation (``rundir/animate.py``): a short simulated run rendered to a GIF that
Pillow opens, with the frames, size and timing asked for, written atomically."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from smallworld import small_grid, small_scenario

from dfcoa_net.engine import run_simulation
from dfcoa_net.rundir.animate import GifOptions, frame_ticks, render_gif


@pytest.fixture(scope="module")
def short_run():
    sc = small_scenario(duration_s=4.0)
    grid = small_grid(sc)
    return sc, grid, run_simulation(sc, grid)


def test_a_short_run_renders_to_a_gif(short_run, tmp_path):
    sc, grid, rec = short_run
    assert rec.ticks == 40
    calls = []
    path = tmp_path / "run.gif"
    info = render_gif(rec, grid, path, sc.robot.body_radius_m,
                      GifOptions(fps=5.0, speed=4.0, width_px=320),
                      progress=lambda done, total: calls.append((done, total)))
    assert [p.name for p in tmp_path.iterdir()] == ["run.gif"]  # no temporary left
    # 5 frames per simulated second at dt 0.1 s: every 2nd tick, and the last
    assert list(info.ticks) == list(range(0, 40, 2)) + [39]
    assert calls[-1] == (21, 21) and len(calls) == 21
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == info.frames == 21
        assert im.size == (320, info.height_px) and 80 < info.height_px <= 320
        assert im.info["duration"] == 50  # 0.2 s of simulated time, played 4x faster
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert not np.array_equal(first, last)  # the fleet moved
    assert info.bytes == path.stat().st_size


def test_frames_are_subsampled_and_capped():
    assert len(frame_ticks(895, 0.1, 5.0, 500)) == 448  # scenario 1: 90 s at 5 fps
    capped = frame_ticks(895, 0.1, 10.0, 100)
    assert len(capped) <= 101 and capped[-1] == 894
    assert list(frame_ticks(5, 0.1, 100.0, 500)) == [0, 1, 2, 3, 4]  # at most one per tick


def test_bad_options_and_a_bad_path_leave_nothing(short_run, tmp_path):
    sc, grid, rec = short_run
    for bad in ({"fps": 0.0}, {"width_px": 50}, {"speed": -1.0}, {"trail_s": 0.0}):
        with pytest.raises(ValueError, match="GifOptions"):
            GifOptions(**bad)
    with pytest.raises(FileNotFoundError):
        render_gif(rec, grid, tmp_path / "nosuch" / "run.gif", sc.robot.body_radius_m,
                   GifOptions(width_px=200, fps=1.0))
    assert list(tmp_path.iterdir()) == []


def test_the_python_api_writes_the_same_animation(short_run, tmp_path):
    from dfcoa_net.api import RunResult

    sc, grid, rec = short_run
    info = RunResult(sc, grid, rec, {}).gif(tmp_path / "api.gif", GifOptions(fps=2.0,
                                                                              width_px=200))
    with Image.open(tmp_path / "api.gif") as im:
        assert im.n_frames == info.frames == 9 and im.size[0] == 200
