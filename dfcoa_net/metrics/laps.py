"""Per-lap figures of a patrol, computed online with bounded memory (docs/design.md 12).

``LapMeter`` takes the recorder's messages (truth, VL states, statuses) as they come, settles a
tick once it is ``lag_ticks`` behind the newest truth (its stragglers have had their time), and
keeps only the current lap's ticks, as a ``Recording`` of that lap. When the VL's lap counter
moves on (or the lap has run ``max_lap_ticks``), the lap's figures are computed with the same
functions as ``metrics.json`` (docs/design.md section 7) and its ticks are let go: memory is
one lap, however long the soak. Lap 0 is the lead-in from the start to the cycle.

``stability_clean_pct`` counts only ticks outside the fault windows known at the lap's end
(``metrics.windows``), for the soak's criterion; ``stability_pct`` counts every tick.
Pure: no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.metrics.core import compute_metrics, metric_series, stable_ticks
from dfcoa_net.metrics.run import collisions_per_tick, run_arrays
from dfcoa_net.metrics.windows import Window, fault_windows, overlaps
from dfcoa_net.recording import Recording
from dfcoa_net.state import MODES

LAP_FIELDS = ("lap", "finished", "t_start_s", "t_end_s", "lap_time_s", "ticks",
              "missing_ticks", "fce_rms_m", "fse_rms_m", "vce_rms", "stability_pct",
              "stability_clean_pct", "clean_ticks", "min_inter_vehicle_m",
              "min_obstacle_clearance_m", "collisions", "loc_rms_m", "faults")


def _num(x) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else round(float(x), 6)


class LapMeter:
    """The current lap of a patrol, and the figures of each lap closed (``take``)."""

    def __init__(self, scenario: Scenario, grid: OccupancyGrid, offsets, plan,
                 lag_ticks: int = 20):
        self.sc, self.grid, self.offsets, self.plan = scenario, grid, offsets, plan
        self.lag = lag_ticks
        self.max_lap_ticks = max(1, int(round(scenario.soak.lap_max_s / scenario.dt_s)))
        self._pending: dict[int, dict] = {}
        self._newest = -1
        self._settled = -1  # every tick up to here is settled (kept or counted missing)
        self._vl = None  # the newest VL state settled (a tick without one holds it)
        self._lap: int | None = None
        self._rec: Recording | None = None
        self._missing = 0
        self.events: list[dict] = []
        self._closed: list[dict] = []

    # ------------------------------------------------------------------ input
    def add(self, kind: str, msg) -> None:
        if kind == "event":
            self.events.append(dict(vars(msg)))
            return
        if kind not in ("truth", "vl_state", "status") or msg.tick <= self._settled:
            return
        slot = self._pending.setdefault(msg.tick, {"status": {}})
        if kind == "status":
            slot["status"].setdefault(msg.agent_id, msg)
        else:
            slot.setdefault(kind, msg)
        if kind == "truth" and msg.tick > self._newest:
            if self._newest < 0:  # a recorder that joined late starts at its first tick
                self._settled = min(self._pending) - 1
            self._newest = msg.tick
            self._settle(self._newest - self.lag)

    def _settle(self, upto: int) -> None:
        for k in range(self._settled + 1, upto + 1):
            slot = self._pending.pop(k, None)
            if slot is None or "truth" not in slot:
                if self._rec is not None:
                    self._missing += 1
                continue
            self._vl = slot.get("vl_state", self._vl)
            if self._vl is None:
                continue  # before the first VL state: nothing to measure against
            if self._lap is not None and (self._vl.lap != self._lap
                                          or self._rec.ticks >= self.max_lap_ticks):
                self._close(finished=self._vl.lap != self._lap)
            if self._rec is None:
                self._rec = Recording.empty(self.sc, self.offsets, self.plan, "soak")
                self._lap, self._missing = self._vl.lap, 0
            tr = slot["truth"]
            self._rec.append(k * self.sc.dt_s, tr.poses, tr.twists, tr.alive, self._vl,
                             slot["status"], np.zeros((len(tr.poses), 2)), tr.collisions,
                             tr.latency_ms, tr.deadline_misses, tick=k)
        self._settled = max(self._settled, upto)
        for k in [k for k in self._pending if k <= self._settled]:
            del self._pending[k]

    # ------------------------------------------------------------------ output
    def take(self) -> list[dict]:
        """The laps closed since the last call (one dict of ``LAP_FIELDS`` each)."""
        out, self._closed = self._closed, []
        return out

    def finish(self) -> list[dict]:
        """Settle everything held and close the lap in progress (``finished`` False)."""
        self._settle(self._newest)
        if self._rec is not None and self._rec.ticks:
            self._close(finished=False)
        return self.take()

    def _close(self, finished: bool) -> None:
        rec, lap, missing = self._rec.finish(MODES), self._lap, self._missing
        self._rec, self._lap = None, None
        if rec.ticks < 2:
            return
        self._closed.append(lap_figures(rec, lap, finished, missing, self.sc, self.grid,
                                        fault_windows(self.events, self.sc.soak.recovery_s)))


def lap_figures(rec: Recording, lap: int, finished: bool, missing: int, sc: Scenario,
                grid: OccupancyGrid, windows: list[Window]) -> dict:
    """One lap's row of ``laps.csv``."""
    run = run_arrays(rec)
    series = metric_series(run, sc.metrics, grid)
    m = compute_metrics(run, sc.metrics, grid, series=series,
                        collisions=collisions_per_tick(rec))
    t = np.asarray(rec.t_s, dtype=float)
    clean = np.array([not overlaps(x, x, windows) for x in t], dtype=bool)
    counted, stable = stable_ticks(series["fste"], series["e_s"], sc.metrics.tau_c_m,
                                   sc.metrics.tau_s_m)
    n_clean = int((counted & clean).sum())
    t0, t1 = float(t[0]), float(t[-1])
    return {"lap": int(lap), "finished": bool(finished), "t_start_s": _num(t0),
            "t_end_s": _num(t1), "lap_time_s": _num(t1 - t0 + sc.dt_s), "ticks": int(rec.ticks),
            "missing_ticks": int(missing), "fce_rms_m": _num(m["fce_rms_m"]),
            "fse_rms_m": _num(m["fse_rms_m"]), "vce_rms": _num(m["vce_rms"]),
            "stability_pct": _num(m["stability_pct"]),
            "stability_clean_pct": _num(100.0 * (stable & clean).sum() / n_clean)
            if n_clean else None, "clean_ticks": n_clean,
            "min_inter_vehicle_m": _num(m["min_inter_vehicle_m"]),
            "min_obstacle_clearance_m": _num(m["min_obstacle_clearance_m"]),
            "collisions": int(m["collisions"]), "loc_rms_m": _num(m["loc_rms_m"]),
            "faults": sum(1 for a, b, _ in windows if a <= t1 and t0 <= b)}
