"""The run directory's files: where a run goes, atomic writes, the scenario and the arrays.

Layout (docs/design.md section 9): ``runs/<utc-time>-<scenario>/`` with ``metrics.json`` (every
figure; wall-clock timings go to ``timing.json`` so that the same seed gives a byte-identical
``metrics.json``), ``report.md``, ``scenario.toml`` (the resolved scenario), ``arrays.npz`` (the
recording of a run), ``run.mcap`` (a networked run's messages), ``logs/`` and ``plots/*.png``.
``write_atomic`` is the one way the project writes a file that must never be half-written: a
temporary file beside it, then a rename (atomic against a kill).
"""

from __future__ import annotations

import csv
import io
import json
import os
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import tomli_w

from dfcoa_net.config import Scenario
from dfcoa_net.recording import Recording

# the exit code of a process that stopped because the run directory's disk is full (the
# recorder); its supervisor then stops the mission with "disk full at <path>"
EXIT_DISK_FULL = 5


def default_run_dir(scenario_name: str, root: str | Path = "runs") -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path(root) / f"{stamp}-{scenario_name}"


def write_atomic(path: Path, data: str | bytes, private: bool = False) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: a kill at any instant
    leaves the old file or the new one, never half of one. No fsync: a power cut is not in the
    fault model, and a sync every few ticks would stall the control loop. ``private``: the
    file is created readable by its owner only (mode 0600, a secret), never wider first."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    raw = data.encode() if isinstance(data, str) else data
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as fh:
        fh.write(raw)
    os.replace(tmp, path)


def _drop_none(x):
    if isinstance(x, dict):
        return {k: _drop_none(v) for k, v in x.items() if v is not None}
    if isinstance(x, list | tuple):
        return [_drop_none(v) for v in x]
    return x


def scenario_toml(scenario: Scenario) -> str:
    return tomli_w.dumps(_drop_none(scenario.model_dump(mode="json")))


def mission_files(scenario: Scenario) -> dict[str, bytes]:
    """The files a run was started from, for its recording (``run.mcap``'s attachments):
    ``scenario.toml`` and, for a map from a file, that file as ``map/<name>`` (a ROS map:
    its YAML and its image), with the scenario's map path pointing at it."""
    files: dict[str, bytes] = {}
    sc = scenario
    if scenario.map.source != "shapes" and scenario.map.path:
        path = Path(scenario.map.path)
        files[f"map/{path.name}"] = path.read_bytes()
        if scenario.map.source == "ros":  # its YAML names the image by the attached name
            import yaml

            meta = yaml.safe_load(path.read_text())
            image = path.parent / str(meta.get("image", ""))  # an absolute one stays itself
            files[f"map/{image.name}"] = image.read_bytes()
            meta["image"] = image.name
            files[f"map/{path.name}"] = yaml.safe_dump(meta).encode()
        sc = scenario.model_copy(update={"map": scenario.map.model_copy(
            update={"path": f"map/{path.name}"})})
    return {"scenario.toml": scenario_toml(sc).encode(), **files}


def unpack_mission(files: dict[str, bytes], into: Path) -> Path:
    """Write ``mission_files``' files under ``into``; returns its scenario.toml."""
    for name, data in files.items():
        target = into / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise ValueError(f"attachment {name!r}: not a file name inside the run directory")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    return into / "scenario.toml"


def save_recording(rec: Recording, path: Path) -> None:
    """``arrays.npz``: the recording's arrays and, as JSON, everything else."""
    meta = {"scenario_name": rec.scenario_name, "n_agents": rec.n_agents,
            "seed": rec.seed, "run_mode": rec.run_mode, "dt_s": rec.dt_s,
            "plan_stats": rec.plan_stats, "mode_names": list(rec.mode_names),
            "collisions": [list(c) for c in rec.collisions],
            "interrupted": rec.interrupted, "events": list(rec.events),
            "ticks_held": [int(k) for k in rec.ticks_held],
            "missing_ticks": [int(k) for k in rec.missing_ticks], "end": rec.end,
            "truth_digest": rec.truth_digest, "column_spacing_m": rec.column_spacing_m}
    arrays = {k: getattr(rec, k) for k in Recording.ARRAYS}
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(meta)), **arrays)
    write_atomic(path, buf.getvalue())


def load_recording(path: Path) -> Recording:
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        # a recording from before the formation could adapt has no vl_shape: nominal
        arrays = {k: z[k] for k in Recording.ARRAYS if k in z.files}
        arrays.setdefault("vl_shape", np.tile([1.0, 0.0], (len(arrays["t_s"]), 1)))
    mode_arr = arrays.pop("mode")
    rec = Recording(meta["scenario_name"], meta["n_agents"], meta["seed"], meta["run_mode"],
                    meta["dt_s"], arrays.pop("goal"), arrays.pop("offsets"),
                    arrays.pop("plan_waypoints"), meta["plan_stats"], **arrays)
    rec.mode = mode_arr
    rec.mode_names = tuple(meta["mode_names"])
    rec.collisions = [tuple(c) for c in meta["collisions"]]
    rec.interrupted = bool(meta.get("interrupted", False))
    rec.events = list(meta.get("events", []))
    rec.ticks_held = list(meta.get("ticks_held", range(rec.ticks)))
    rec.missing_ticks = list(meta.get("missing_ticks", []))
    rec.end = meta.get("end")
    rec.truth_digest = str(meta.get("truth_digest", ""))
    rec.column_spacing_m = float(meta.get("column_spacing_m", 1.5))
    return rec


class AppendCsv:
    """A CSV file written a row at a time and flushed after each, for the line files of a
    long run (a run cut short keeps every row written); the header is written only into a
    new or empty file, so a restarted writer appends to what is there."""

    def __init__(self, path: Path, fields: tuple[str, ...]):
        fresh = not path.exists() or path.stat().st_size == 0
        self._fh = open(path, "a", newline="", encoding="utf-8")  # noqa: SIM115 - held
        self._w = csv.DictWriter(self._fh, fieldnames=fields, extrasaction="ignore")
        if fresh:
            self._w.writeheader()
            self._fh.flush()

    def row(self, values: dict, flush: bool = True) -> None:
        self._w.writerow({k: ("" if v is None else v) for k, v in values.items()})
        if flush:
            self._fh.flush()

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def nothing_recorded(run_dir: Path) -> bool:
    """A run directory that holds only what ``up`` wrote before its fleet started (the scenario,
    fleet.json) and empty logs (a fork server or a role that never spoke): nothing to keep."""
    files = [p for p in run_dir.rglob("*") if p.is_file()] if run_dir.is_dir() else []
    said = [p.name for p in files if p.suffix != ".log" or p.stat().st_size]
    return sorted(said) in (["scenario.toml"], ["fleet.json", "scenario.toml"])
