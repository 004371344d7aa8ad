"""``dfcoa-net experiment FILE`` with ``[maps]``: the fleet on many maps (docs/design.md
section 8, "Map sweeps").

The maps are every ROS map of a folder, MovingAI maps scaled to metres, and seeded random
obstacle fields (``dfcoa_net.mapgen``). On each, with each fleet size, the base scenario runs
with the ``simulate`` engine into ``OUT/<map>/<n>a/``: in this process, or with
``SweepOptions.workers`` > 1 in that many worker processes (``ops.workers``), with the same
rows. A random field's fleet starts near its lower-left corner and ends near the upper-right
one (``field_start_goal``); on other maps, the start and goal are the farthest pair of points
that ``mapgen.start_and_goal`` finds with room for the formation (a map too small for it gets
the formation shrunk).

A run succeeds when the formation reached the goal, with no collision and no agent stuck. A
map where no start fits, or where the leader finds no path, is a row with its reason, not the
end of the sweep. ``results.csv`` has one row per run, ``results.md`` the success table per map
group (``sweep_tables``, which a terminal prints as they are); both are rewritten after every
run.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from dfcoa_net.config import ExperimentConfig, MapConfig, Scenario
from dfcoa_net.control.formation import formation_gap, slot_offsets
from dfcoa_net.fleet import StartPoseError
from dfcoa_net.leader.core import PlanningError
from dfcoa_net.loader import format_validation_error, load_scenario, resolve_scenario
from dfcoa_net.mapgen import field_start_goal, random_field, start_and_goal
from dfcoa_net.maps import MapError, grid_from_config
from dfcoa_net.ops.experiment import make_out_dir
from dfcoa_net.ops.workers import (
    Done,
    Lost,
    SweepOptions,
    WorkerPool,
    in_order,
    sweep,
)
from dfcoa_net.rundir.files import write_atomic
from dfcoa_net.tables import TextTable, align_figures

COLUMNS = ("group", "map", "agents", "success", "reason", "goal_reached", "collisions",
           "stuck", "stability_pct", "fce_rms_m", "time_to_goal_formation_s",
           "time_to_goal_vl_s", "run_dir")


# the least room between two robots' bodies on their slots that a shrunk formation may
# leave (the safety layer's own floor for tight formations, control/vfh.py)
MIN_GAP_M = 0.1
# the shortest mission on a real map (or half the map's reach, where that is less)
MIN_MISSION_M = 5.0


def map_set(exp: ExperimentConfig, base_dir: Path) -> list[tuple[str, str, MapConfig]]:
    """(group, name, map) of every map the sweep covers, in order."""
    ms = exp.maps
    out: list[tuple[str, str, MapConfig]] = []
    if ms.ros_dir is not None:
        folder = (base_dir / ms.ros_dir).resolve()
        yamls = sorted(folder.rglob("*.yaml"))
        if not yamls:
            raise ValueError(f"[maps] ros_dir {folder}: no map_server YAML in it")
        out += [("ros", y.stem, MapConfig(source="ros", path=str(y))) for y in yamls]
    for m in ms.movingai:
        p = (base_dir / m).resolve()
        out.append(("movingai", p.stem, MapConfig(source="movingai", path=str(p),
                                                   cell_m=ms.cell_m)))
    rng = np.random.default_rng(exp.seeds[0])
    for k in range(ms.random):
        d = ms.densities[k % len(ms.densities)]
        out.append((f"random {round(100 * d)} %", f"random-{k:03d}-{round(100 * d)}pct",
                    random_field(ms.random_size_m, d, rng)))
    return out


def scenario_on(base: Scenario, group: str, cfg: MapConfig, agents: int,
                rng: np.random.Generator) -> Scenario:
    """``base`` with ``agents`` UGVs on map ``cfg``: its start and goal (and, on a map too
    small for it, a formation shrunk to fit); no faults, no disturbances."""
    sc = base.with_overrides(**{"formation.n_agents": agents})
    sc = Scenario.model_validate({**sc.model_dump(), "map": cfg.model_dump(), "faults": [],
                                  "disturbances": []})
    grid = grid_from_config(sc.map)
    if group.startswith("random"):
        start, goal = field_start_goal(cfg.width_m)
    else:
        sc, start, goal = _fitted(sc, grid, agents, rng)
    return Scenario.model_validate({**sc.model_dump(), "start": start, "goal": goal,
                                    "start_heading_rad": None})


def _fitted(sc: Scenario, grid, agents: int, rng: np.random.Generator):
    """The formation, start and goal on a real map: room for the formation in any heading (its
    farthest slot plus a body) at both ends, and the two ends ``MIN_MISSION_M`` apart, or half
    as far as any two points of the map one robot reaches where that is less. A map too small
    for that gets the formation shrunk, in steps of 10 %, down to ``MIN_GAP_M`` between two
    bodies; a formation that has no such mission at that size is no run. Measured: shrunk
    instead to what the roomiest place holds, the two small maps of the project's data put
    start and goal 0.45-1.1 m apart, a mission finished before it began."""
    r, res = sc.robot.body_radius_m, grid.resolution_m
    most = float(grid.distance_m.max())
    # the map's reach, from its own random stream so the runs' ends stay what they were
    a, b = start_and_goal(grid, min(r + 0.05, most - 0.05), np.random.default_rng(0))
    want_m = min(0.5 * float(np.hypot(a[0] - b[0], a[1] - b[1])), MIN_MISSION_M)
    fc, longest = sc.formation, 0.0
    for k in range(40):
        f = 0.9**k
        scf = sc if k == 0 else sc.with_overrides(**{
            "formation.width_m": fc.width_m * f, "formation.length_m": fc.length_m * f,
            "formation.spacing_m": fc.spacing_m * f})
        if formation_gap(scf) < MIN_GAP_M:  # the slots would overlap the bodies
            break
        need = _radius_m(scf) + r + res
        if need > most:
            continue
        start, goal = start_and_goal(grid, need, rng)
        length = float(np.hypot(start[0] - goal[0], start[1] - goal[1]))
        if length >= want_m:
            return scf, start, goal
        longest = max(longest, length)
    raise ValueError(f"no room for a formation of {agents} robots with {MIN_GAP_M} m between "
                     f"two and a mission of {want_m:.1f} m (the roomiest place is {most:.2f} m "
                     f"from any wall, and the longest mission found is {longest:.1f} m)")


def _radius_m(sc: Scenario) -> float:
    offs = slot_offsets(sc.formation, sc.formation.n_agents)
    return float(np.max(np.hypot(offs[:, 0], offs[:, 1])))


def _row(group: str, name: str, agents: int, run_dir: Path, m: dict | None,
         reason: str = "") -> dict:
    row = {k: None for k in COLUMNS}
    row.update(group=group, map=name, agents=agents, run_dir=str(run_dir), reason=reason)
    if m is None:
        row["success"] = False
        return row
    for k in ("goal_reached", "collisions", "stability_pct", "fce_rms_m",
              "time_to_goal_formation_s", "time_to_goal_vl_s"):
        row[k] = m.get(k)
    row["stuck"] = len(m.get("stuck") or [])
    row["success"] = bool(m["goal_reached"] and m["collisions"] == 0 and not row["stuck"])
    if not row["success"]:
        row["reason"] = "; ".join(m["verdict"]["failures"]) or "formation not at the goal"
    return row


def sweep_tables(rows: list[dict], terminal: bool = False) -> list[TextTable]:
    """Success per map group and fleet size (its caption: how many runs succeeded), and the
    failed runs with their reason when there are any; ``terminal``: with titles (results.md
    has none)."""
    cells = []
    for key in dict.fromkeys((r["group"], r["agents"]) for r in rows):
        rs = [r for r in rows if (r["group"], r["agents"]) == key]
        ran = [r for r in rs if r["goal_reached"] is not None]

        def mean(k, ran=ran):
            v = [r[k] for r in ran if r[k] is not None]
            return f"{np.mean(v):.2f}" if v else "-"

        cells.append((str(key[0]), str(key[1]), str(len(rs)),
                      f"{100 * sum(r['success'] for r in rs) / len(rs):.0f} %",
                      str(sum(1 for r in ran if r["collisions"])),
                      str(sum(1 for r in ran if r["stuck"])), mean("stability_pct"),
                      mean("fce_rms_m")))
    failed = [r for r in rows if not r["success"]]
    out = [TextTable(("maps", "agents", "runs", "success", "collisions (runs)", "stuck (runs)",
                      "stability (mean)", "FCE RMS (mean)"), cells,
                     title="map sweep: success per map group and fleet size" if terminal
                     else None, caption=f"{len(rows) - len(failed)} of {len(rows)} runs "
                     "succeeded (formation at the goal, no collision, no agent stuck).",
                     align=align_figures(8))]
    if failed:
        out.append(TextTable(("map", "agents", "why"), [
            (str(r["map"]), str(r["agents"]), str(r["reason"])) for r in failed],
            title="failed runs" if terminal else None, align="lrl"))
    return out


def _write(out: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / "results.csv", buf.getvalue())
    write_atomic(out / "results.md", "\n\n".join(t.markdown() for t in sweep_tables(rows))
                 + "\n")


def run_map_sweep(exp: ExperimentConfig, base_dir: Path, out: Path, progress=None,
                  opts: SweepOptions | None = None) -> list[dict]:
    """Run the sweep; returns the rows (also written to ``out``) in the sweep's order. With
    ``opts.workers`` > 1 the simulations run in that many worker processes; each run's
    scenario (start, goal, a shrunk formation: one random stream through the sweep) is made
    here in order, so the rows are the same for any number. Ctrl-C raises
    ``SweepInterrupted`` with the finished rows."""
    opts = opts or SweepOptions()
    path = resolve_scenario(exp.scenario) if not (base_dir / exp.scenario).exists() else (
        base_dir / exp.scenario)
    base, _ = load_scenario(path)
    if exp.duration_s is not None:
        base = base.with_overrides(duration_s=exp.duration_s)
    try:
        base = base.with_overrides(seed=exp.seeds[0], **{"formation.adapt": exp.maps.adapt,
                                                         **exp.maps.overrides})
    except ValidationError as exc:
        raise ValueError(format_validation_error("[maps] overrides", exc)) from None
    plans = list(enumerate((group, name, cfg, n) for group, name, cfg in map_set(exp, base_dir)
                           for n in exp.maps.agents))
    done: dict[int, dict] = {}
    rng = np.random.default_rng(exp.seeds[0] + 1)
    make_out_dir(out)
    pool = WorkerPool(map_run, opts.workers) if opts.workers > 1 else None

    def start(plan):
        _k, (group, name, cfg, n) = plan
        run_dir = out / name / f"{n}a"
        try:
            job = (group, name, n, scenario_on(base, group, cfg, n, rng), run_dir)
        except (StartPoseError, PlanningError, MapError, ValueError) as exc:
            return Done(_row(group, name, n, run_dir, None, str(exc).split(": ", 1)[-1]))
        return Done(map_run(job)) if pool is None else pool.submit(job)

    def finished(plan, row) -> None:
        k, (group, name, _cfg, n) = plan
        if isinstance(row, Lost):
            row = _row(group, name, n, out / name / f"{n}a", None,
                       f"its worker process exited with {row.exitcode}")
        done[k] = row
        _write(out, in_order(done))
        if progress is not None:
            progress(len(done), len(plans), row)

    return sweep(plans, start, finished, opts, done, pool)


def map_run(job: tuple) -> dict:
    """One run of the sweep, ``(group, name, agents, scenario, run_dir)``: the ``simulate``
    engine into ``run_dir``; its row (a run that cannot start: the row says why)."""
    from dfcoa_net.rundir.outputs import simulate_to_dir

    group, name, n, sc, run_dir = job
    try:
        m = simulate_to_dir(sc, grid_from_config(sc.map), run_dir, plots=False, console=None,
                            quiet=True).metrics
    except (StartPoseError, PlanningError, MapError, ValueError) as exc:
        return _row(group, name, n, run_dir, None, str(exc).split(": ", 1)[-1])
    return _row(group, name, n, run_dir, m)
