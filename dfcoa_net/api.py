"""The Python API (README "Use it from Python"): the objects the command line uses, behind
three calls.

    import dfcoa_net as dn

    sc = dn.load_scenario("scenario1", agents=8, **{"formation.shape": "line"})
    res = dn.simulate(sc)                  # in this process, as ``dfcoa-net simulate``
    res.metrics["fce_rms_m"], res.metrics["verdict"]["ok"]
    res.series["e_c"]                      # FCE per tick, beside res.series["t_s"]
    res.dataframe()                        # the same, as a pandas DataFrame (pandas needed)
    res.plot("plots")                      # trajectories, velocities, errors, metrics
    res.gif("run.gif")                     # an animation of the run (GifOptions to tune)
    net = dn.up(sc, out="runs/net")        # the networked fleet, as ``dfcoa-net up``

Errors are the command line's: ``ConfigError``, ``MapError``, ``StartPoseError``,
``PlanningError`` and ``ValueError``, each with a one-line message.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from dfcoa_net.config import Mode, Scenario
from dfcoa_net.maps import OccupancyGrid, grid_from_config
from dfcoa_net.recording import Recording


@dataclass
class RunResult:
    """One run: its scenario, map, recording and figures (``metrics`` as in metrics.json);
    ``run_dir`` where it wrote its files (None: nothing written); ``rc`` the exit status a
    command would have given (0: the verdict passed)."""

    scenario: Scenario
    grid: OccupancyGrid
    recording: Recording
    metrics: dict
    run_dir: Path | None = None
    rc: int = 0

    @cached_property
    def series(self) -> dict[str, np.ndarray]:
        """Every per-tick metric series (docs/design.md section 7) and ``t_s``."""
        from dfcoa_net.metrics.core import metric_series
        from dfcoa_net.metrics.run import run_arrays

        out = metric_series(run_arrays(self.recording), self.scenario.metrics, self.grid)
        return {"t_s": np.asarray(self.recording.t_s, dtype=float), **out}

    def dataframe(self):
        """``series`` as a pandas DataFrame, one row per tick (the per-agent series as one
        column per agent)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("RunResult.dataframe needs pandas (pip install pandas); "
                              "RunResult.series has the same arrays") from None
        cols: dict[str, np.ndarray] = {}
        for name, a in self.series.items():
            a = np.asarray(a)
            if a.ndim == 1:
                cols[name] = a
            elif a.ndim == 2:
                cols.update({f"{name}_{i + 1}": a[:, i] for i in range(a.shape[1])})
        return pd.DataFrame(cols).set_index("t_s")

    def plot(self, out_dir: str | Path) -> list[Path]:
        """The run's plots into ``out_dir``; returns their paths."""
        from dfcoa_net.rundir.plots import write_plots

        return write_plots(self.recording, self.grid, self.series, Path(out_dir),
                           self.scenario)

    def gif(self, path: str | Path, options=None):
        """An animation of the run into the GIF ``path`` (``dfcoa-net simulate --gif``);
        ``options``: a ``dfcoa_net.rundir.animate.GifOptions``. Returns its ``GifInfo``."""
        from dfcoa_net.rundir.animate import render_gif

        return render_gif(self.recording, self.grid, Path(path),
                          self.scenario.robot.body_radius_m, options)


def load_scenario(name_or_path: str | Path = "scenario1", *, agents: int | None = None,
                  seed: int | None = None, **overrides: Any) -> Scenario:
    """A bundled scenario (``"scenario1"``) or a TOML file, with its fleet size, seed and any
    dotted-path overrides (``**{"formation.shape": "line"}``), validated."""
    from dfcoa_net.loader import load_scenario as load_file
    from dfcoa_net.loader import resolve_scenario

    sc, _ = load_file(resolve_scenario(name_or_path))
    changes = {**({"formation.n_agents": agents} if agents is not None else {}),
               **({"seed": seed} if seed is not None else {}), **overrides}
    return sc.with_overrides(**changes) if changes else sc


def simulate(scenario: Scenario | str = "scenario1", out: str | Path | None = None,
             plots: bool = False) -> RunResult:
    """Run ``scenario`` in this process (the reference engine). With ``out``, also write the
    run directory ``dfcoa-net simulate`` writes (``plots``: with its plots)."""
    from dfcoa_net.metrics.run import run_metrics

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    grid = grid_from_config(sc.map)
    if out is not None:
        from dfcoa_net.rundir.outputs import simulate_to_dir

        run_dir = Path(out)
        done = simulate_to_dir(sc, grid, run_dir, plots=plots, quiet=True)
        metrics, rec = done.metrics, done.rec
    else:
        from dfcoa_net.engine import run_simulation

        run_dir, rec = None, run_simulation(sc, grid)
        metrics, _ = run_metrics(rec, grid, sc)
    return RunResult(sc, grid, rec, metrics, run_dir, 0 if metrics["verdict"]["ok"] else 1)


def up(scenario: Scenario | str = "scenario1", out: str | Path = "runs/api-up", *,
       mode: Mode | str = Mode.lockstep, speed: float = 1.0, fleet: str = "default",
       connect: str | None = None, insecure: bool = False, secrets: str | Path | None = None,
       echo=print) -> RunResult:
    """Run ``scenario`` as the networked fleet, as ``dfcoa-net up`` does (secured by default;
    ``echo`` receives its progress lines), into ``out``."""
    import json

    from dfcoa_net.ops.request import Security, resolve_request
    from dfcoa_net.ops.supervisor import run_fleet
    from dfcoa_net.rundir.files import load_recording

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    grid = grid_from_config(sc.map)
    run_dir = Path(out)
    security = Security(insecure=insecure, secrets=None if secrets is None else Path(secrets))
    req = resolve_request(sc, grid, run_dir, mode=Mode(mode), speed=speed, fleet=fleet,
                          connect=connect, security=security)
    res = run_fleet(req, echo=echo)
    if not (run_dir / "arrays.npz").exists():
        raise RuntimeError(f"up: the fleet recorded nothing (exit {res.rc}); see the lines "
                           "it printed")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    return RunResult(sc, grid, load_recording(run_dir / "arrays.npz"), metrics, run_dir,
                     res.rc or 0)
