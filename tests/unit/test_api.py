"""The Python API (``dfcoa_net.api``): the same runs and figures as the command line."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

import dfcoa_net as dn
from dfcoa_net.config import ConfigError


def test_simulate_from_python_is_simulate_from_the_command_line(tmp_path):
    sc = dn.load_scenario("scenario1", agents=3, duration_s=8.0, **{"formation.shape": "line"})
    assert (sc.formation.n_agents, sc.formation.shape, sc.duration_s) == (3, "line", 8.0)
    res = dn.simulate(sc)
    assert res.run_dir is None and res.recording.ticks == 80
    written = dn.simulate(sc, out=tmp_path / "run")
    on_disk = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written.metrics == on_disk
    assert {k: v for k, v in res.metrics.items() if k != "verdict"} == {
        k: v for k, v in on_disk.items() if k != "verdict"}
    assert res.rc == 1 and "duration" in res.metrics["verdict"]["codes"]  # 8 s: no goal
    s = res.series
    assert len(s["t_s"]) == 80 and s["loc_err_m"].shape == (80, 3)
    assert np.sqrt(np.nanmean(s["e_c"] ** 2)) == pytest.approx(res.metrics["fce_rms_m"])
    paths = res.plot(tmp_path / "plots")
    assert [p.name for p in paths if p.stat().st_size > 0] == [
        "trajectories.png", "velocities.png", "pose_errors.png", "metrics.png"]


def test_the_api_says_what_is_wrong_and_what_is_missing():
    with pytest.raises(ConfigError, match="no such scenario file"):
        dn.load_scenario("nosuch")
    with pytest.raises(ValueError, match="n_agnts"):
        dn.load_scenario("scenario1", **{"formation.n_agnts": 3})
    res = dn.simulate(dn.load_scenario("scenario1", duration_s=1.0))
    if importlib.util.find_spec("pandas") is None:
        with pytest.raises(ImportError, match="pip install pandas"):
            res.dataframe()
    else:
        df = res.dataframe()
        assert len(df) == 10 and "e_c" in df.columns and "loc_err_m_4" in df.columns
