"""What each fault did (docs/design.md section 8), from a Recording's events.

Pure. For every fault the supervisor announced: its start and end in simulated time; the
metrics before, during and after it (``compute_metrics`` on those windows, survivors only: a
UGV whose agent is down is not part of the formation at that tick); and, by kind:

- kill/restart/freeze: ``detected_s``, from the signal to the world seeing the process's token
  go (one host's Unix clock); for an agent, ``rejoin_s``: from the fault's end until the agent
  is within ``tau_s_m`` of its slot (about the VL) for a whole FStE window;
- restart of an agent: ``restart_error_m``, its first estimate after the restart against the
  truth of that tick;
- partition/delay of the leader: ``no_leader_s`` per agent, from the start until its status
  first reads ``no_leader``;
- kill of the leader with a standby: ``takeover_s``, from the signal to the standby's takeover.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.metrics.core import RunArrays, compute_metrics, desired_slots
from dfcoa_net.recording import Recording

_KEYS = ("fce_rms_m", "fse_rms_m", "stability_pct", "min_inter_vehicle_m", "collisions",
         "vce_rms")


def _window_metrics(run, rec: Recording, scenario, grid, series, collisions, t0, t1):
    if t1 <= t0 or t0 >= rec.t_s[-1] + 1e-9 or t1 <= rec.t_s[0]:
        return None
    m = compute_metrics(run, scenario.metrics, grid, window=(t0, t1), series=series,
                        collisions=collisions)
    return {k: m[k] for k in _KEYS}


def _first(mask: np.ndarray, t_s: np.ndarray, after_s: float) -> float | None:
    idx = np.flatnonzero(mask & (t_s >= after_s - 1e-9))
    return None if idx.size == 0 else float(t_s[idx[0]])


def _rejoin_s(rec: Recording, agent: int, after_s: float, tau_m: float,
              hold_s: float) -> float | None:
    slots = desired_slots(rec.vl_pose, rec.slots())[:, agent]
    d = np.hypot(*(rec.poses[:, agent, :2] - slots).T)
    ok = (d <= tau_m) & rec.alive[:, agent]
    t = rec.t_s
    hold = int(round(hold_s / rec.dt_s))
    for k in np.flatnonzero(ok & (t >= after_s - 1e-9)):
        if k + hold <= len(ok) and ok[k:k + hold].all():
            return float(t[k] - after_s)
    return None


def fault_table(rec: Recording, run: RunArrays, scenario, grid, series,
                collisions) -> list[dict]:
    """One dict per fault the supervisor announced (see the module docstring); ``run`` is
    ``rec``'s arrays as the metrics take them."""
    t_end = float(rec.t_s[-1]) + rec.dt_s if rec.ticks else 0.0
    sup = [e for e in rec.events if e["source"] == "supervisor"]
    starts = [e for e in sup if e["phase"] == "start"]
    out = []
    for s in starts:
        target, what = s["target"], s["what"]
        end = next((e for e in sup if e["phase"] == "end" and e["target"] == target
                    and e["what"] == what and e["wall_s"] >= s["wall_s"]), None)
        t0 = float(s["t_s"])
        t1 = float(end["t_s"]) if end else (t0 if what == "reset" else t_end)
        row = {"fault": s["text"].split(": ", 1)[0], "kind": what, "target": target, "start_s": t0,
               "end_s": float(end["t_s"]) if end else None,
               "before": _window_metrics(run, rec, scenario, grid, series, collisions, 0.0, t0),
               "during": _window_metrics(run, rec, scenario, grid, series, collisions, t0,
                                         max(t1, t0 + rec.dt_s)),
               "after": _window_metrics(run, rec, scenario, grid, series, collisions,
                                        max(t1, t0 + rec.dt_s), t_end)}
        if what in ("kill", "restart", "freeze"):
            down = next((e for e in rec.events if e["source"] == "world"
                         and e["phase"] == "down" and e["target"] == target
                         and e["wall_s"] >= s["wall_s"] - 0.05), None)
            row["detected_s"] = None if down is None else down["wall_s"] - s["wall_s"]
            if what == "kill" and target == "leader":
                take = next((e for e in rec.events if e["phase"] == "takeover"
                             and e["wall_s"] >= s["wall_s"] - 0.05), None)
                row["takeover_s"] = None if take is None else take["wall_s"] - s["wall_s"]
                # a standby takes the primary's token: the world never sees the role go away
        if target.startswith("agent") and what in ("restart", "freeze") and end is not None:
            i = int(target[5:]) - 1
            row["rejoin_s"] = _rejoin_s(rec, i, t1, scenario.metrics.tau_s_m,
                                        scenario.metrics.fste_window_s)
            if what == "restart":
                back = np.flatnonzero(np.isfinite(rec.est_pose[:, i, 0])
                                      & (rec.t_s >= t1 - 1e-9))
                row["restart_error_m"] = None if back.size == 0 else float(np.hypot(
                    *(rec.est_pose[back[0], i, :2] - rec.poses[back[0], i, :2])))
        if target == "leader" and what in ("partition", "delay", "kill"):
            nl = rec.mode_names.index("no_leader") if "no_leader" in rec.mode_names else -1
            row["no_leader_s"] = [
                None if (t := _first(rec.mode[:, i] == nl, rec.t_s, t0)) is None else t - t0
                for i in range(rec.n_agents)]
        out.append(row)
    return out


def fault_markdown(rows: list[dict]) -> str:
    """The report's fault section: one table of the fault figures, one of the windows."""
    if not rows:
        return ""
    lines = ["## Faults", "", "| fault | start s | end s | detected s | rejoin s | other |",
             "|---|---:|---:|---:|---:|---|"]

    def f(x, nd=2):
        return "-" if x is None else f"{x:.{nd}f}"

    for r in rows:
        other = []
        if "restart_error_m" in r:
            other.append(f"restart error {f(r['restart_error_m'], 3)} m")
        if "takeover_s" in r:
            other.append(f"takeover {f(r['takeover_s'])} s")
        if "no_leader_s" in r:
            other.append("no_leader after " + ", ".join(f(x) for x in r["no_leader_s"]) + " s")
        lines.append(f"| {r['fault']} | {f(r['start_s'], 1)} | {f(r['end_s'], 1)} | "
                     f"{f(r.get('detected_s'), 3)} | {f(r.get('rejoin_s'), 1)} | "
                     f"{'; '.join(other)} |")
    lines += ["", "Survivors' metrics before, during and after each fault:", "",
              "| fault | window | FCE RMS m | FSE RMS m | stability % | min dist m | collisions |",
              "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        for w in ("before", "during", "after"):
            m = r.get(w)
            if m:
                lines.append(f"| {r['fault']} | {w} | {f(m['fce_rms_m'], 3)} | "
                             f"{f(m['fse_rms_m'], 3)} | {f(m['stability_pct'], 1)} | "
                             f"{f(m['min_inter_vehicle_m'], 3)} | {m['collisions']} |")
    return "\n".join(lines) + "\n"
