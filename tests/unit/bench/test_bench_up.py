"""``bench up`` when the fleet fails: the error names a run directory that still holds the
processes' logs (the benchmark's temporary directory goes; what explains the failure must not)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

from dfcoa_net.bench.up import run_up_bench
from dfcoa_net.config import Mode
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config
from dfcoa_net.ops import supervisor


def test_a_failed_fleet_keeps_its_logs(monkeypatch):
    def failing_fleet(req, echo):
        logs = req.run_dir / "logs"
        logs.mkdir(parents=True)
        (logs / "world.log").write_text("error: the world could not start\n")
        return SimpleNamespace(rc=1, verdict=None, first_tick_at_s=None)

    monkeypatch.setattr(supervisor, "run_fleet", failing_fleet)
    sc, base = load_scenario(resolve_scenario("scenario1"))
    grid = grid_from_config(sc.map, base)
    with pytest.raises(RuntimeError, match=r"up failed \(1\)") as err:
        run_up_bench(sc, grid, 1.0, Mode.lockstep)
    kept = Path(re.search(r"logs included: (\S+)$", str(err.value)).group(1))
    try:
        assert (kept / "logs" / "world.log").read_text().startswith("error: the world")
    finally:
        shutil.rmtree(kept.parent)  # the kept directory's own temporary folder
