"""The Table 5 report: this run's figures beside the paper's, as Markdown and as a console table.

Pure formatting of a ``metrics.json`` dict; the paper's figures are the published Table 5 values
(FSE printed there in m^2; we report metres, docs/design.md section 7). ``footnotes`` is the one
home of the notes under the table (units, the paper's run length, centre distances and body
gaps, the risk's saturation), which report.md and the console table both print; ``RunNotes``
carries the two figures they need beyond metrics.json (the body radius, the share of ticks with
the risk at 1), so that metrics.json stays as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.metrics.verdict import verdict_line

# (key, label, unit, paper scenario 1, paper scenario 2)
TABLE5_ROWS: tuple[tuple[str, str, str, float | None, float | None], ...] = (
    ("fce_rms_m", "FCE (RMS)", "m", 0.9516, 1.0008),
    ("fce_mean_m", "FCE (Mean)", "m", 0.9486, 1.0002),
    ("fce_max_m", "FCE (Max)", "m", 1.1365, 1.1340),
    ("fce_x_rms_m", "FCE (X-RMS)", "m", 0.7880, 0.6648),
    ("fce_y_rms_m", "FCE (Y-RMS)", "m", 0.5334, 0.7481),
    ("fse_rms_m", "FSE (RMS)", "m", 1.0511, 0.6399),
    ("fse_mean_m", "FSE (Mean)", "m", 1.1047, 0.4094),
    ("stability_pct", "Formation stability", "%", 95.8, 94.6),
    ("vce_rms", "VCE (RMS)", "m/s", 0.2699, 0.1700),
    ("v_rms_mean_mps", "RMS linear velocity", "m/s", 0.3198, 0.3173),
    ("w_rms_mean_radps", "RMS angular velocity", "rad/s", 0.0539, 0.0654),
    ("risk_mean", "Average risk", "-", 0.7773, 0.5143),
    ("risk_max", "Max collision risk", "-", 1.0, 0.6237),
    ("min_inter_vehicle_m", "Min inter-vehicle distance", "m", 0.4702, 0.8763),
    ("min_obstacle_clearance_m", "Min obstacle clearance", "m", None, None),
    ("collisions", "Collisions", "-", 0, 0),
    ("loc_rms_m", "MCL position error (RMS)", "m", None, None),
    ("goal_reached", "Goal reached", "-", None, None),
    ("time_to_goal_s", "Time to goal", "s", 90.0, 89.2),
    ("time_to_goal_formation_s", "Time to goal (formation centroid)", "s", None, None),
    ("path_length_m", "VL path length", "m", None, None),
    ("command_step_max_mps", "Largest command step (v, one tick)", "m/s", None, None),
    ("command_step_max_radps", "Largest command step (omega, one tick)", "rad/s", None, None),
)


@dataclass(frozen=True)
class RunNotes:
    """What the footnotes measure beyond metrics.json (None: unknown, the note says less):
    the robot's body radius (the scenario's ``[robot] body_radius_m``) and the share (0-1) of
    ticks at which the normalised collision risk is 1."""

    body_radius_m: float | None = None
    risk_saturated_share: float | None = None


def saturated_share(risk_n) -> float | None:
    """Share (0-1) of the ticks with a known normalised risk at which it is 1; None: none."""
    rn = np.asarray(risk_n, dtype=float)
    ok = np.isfinite(rn)
    return float(np.mean(rn[ok] >= 1.0)) if ok.any() else None


def run_notes(scenario: Scenario, series: dict) -> RunNotes:
    """The footnotes' figures of a run: from its scenario and its metric series."""
    risk_n = series.get("risk_n")
    return RunNotes(scenario.robot.body_radius_m,
                    None if risk_n is None else saturated_share(risk_n))


def paper_column(scenario_name: str) -> int | None:
    """Which paper column to show: 3 for scenario 1, 4 for scenario 2, None otherwise."""
    name = scenario_name.lower()
    if name.startswith("scenario1"):
        return 3
    if name.startswith("scenario2"):
        return 4
    return None


def fmt_value(v) -> str:
    """A metrics.json value for a table cell: None as '-', bools as yes/no."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v)


def table_rows(metrics: dict) -> list[tuple[str, str, str, str]]:
    col = paper_column(str(metrics.get("scenario", "")))
    rows = []
    for key, label, unit, *paper in TABLE5_ROWS:
        p = paper[col - 3] if col else None
        rows.append((label, fmt_value(metrics.get(key)), fmt_value(p), unit))
    lat = metrics.get("latency_ms")
    if lat:
        for q in ("p50", "p90", "p99", "max"):
            rows.append((f"Loop latency {q}", fmt_value(lat.get(q)), "-", "ms"))
        rows.append(("Deadline misses", fmt_value(metrics.get("deadline_misses")), "-", "-"))
    rows.append(("Invalid messages dropped", fmt_value(metrics.get("invalid_messages")), "-", "-"))
    return rows


def _distance_note(metrics: dict, r: float | None) -> str:
    text = ("Distances are between robot centres (UGV to UGV) and from a centre to the nearest "
            "obstacle cell (clearance).")
    if r is None:
        return text + (" A gap between two bodies is the distance minus two robot radii "
                       "(the scenario's [robot] body_radius_m).")
    gaps = []
    if metrics.get("min_inter_vehicle_m") is not None:
        gaps.append(f"{metrics['min_inter_vehicle_m'] - 2 * r:.4f} m between two UGVs "
                    "(distance - 2 r)")
    if metrics.get("min_obstacle_clearance_m") is not None:
        gaps.append(f"{metrics['min_obstacle_clearance_m'] - r:.4f} m to an obstacle "
                    "(clearance - r)")
    return text + (f" Smallest body gaps, robot radius r = {r:g} m ([robot] body_radius_m): "
                   f"{', '.join(gaps)}." if gaps else "")


def _risk_note(metrics: dict, share: float | None) -> str:
    d = metrics.get("risk_d_crit_m")
    text = (f"Risk R_n = min(1, R d_crit^2){f' (d_crit = {d:g} m)' if d else ''} saturates at "
            "1 once R, the inverse-square sum over every pair of UGVs and every obstacle in "
            "range, reaches 1/d_crit^2 (one of them d_crit away, or many farther)")
    if share is None:
        return text + "; report.md gives the share of ticks at 1."
    return text + f": it is at 1 on {100 * share:.1f} % of this run's ticks."


def footnotes(metrics: dict, notes: RunNotes | None = None) -> list[str]:
    """The notes under the Table 5 rows, one string each (the same text in report.md and on
    the console)."""
    notes = notes or RunNotes()
    col = paper_column(str(metrics.get("scenario", "")))
    out = []
    if col:
        n = col - 2
        run = "90 s" if n == 1 else "89.2 s, 892 steps of 0.1 s"
        out.append(f"Paper: Table 5 of Rahaman et al., scenario {n}; its 'Time to goal' "
                   f"({run}) is the length of its run, not a time to reach the goal.")
    out.append("FSE is in metres here; the paper prints it in m^2.")
    out.append(_distance_note(metrics, notes.body_radius_m))
    out.append(_risk_note(metrics, notes.risk_saturated_share))
    return out


def render_markdown(metrics: dict, extra_sections: list[str] | None = None,
                    notes: RunNotes | None = None) -> str:
    sc = metrics.get("scenario", "?")
    v = metrics.get("verdict")
    head = ((f"**{verdict_line(v)}**\n\n" if v else "") + f"# DFCOA run report: {sc}\n\n"
            f"- agents: {metrics.get('agents')}, seed: {metrics.get('seed')}, "
            f"mode: {metrics.get('mode')}, ticks: {metrics.get('ticks')}\n"
            f"- VFH profile: {metrics.get('vfh_profile', '?')}, control law: "
            f"{metrics.get('control_law', 'corrected')}\n"
            f"- formation stability thresholds: FStE <= {metrics.get('stability_tau_c_m')} m, "
            f"E_s <= {metrics.get('stability_tau_s_m')} m, window "
            f"{metrics.get('fste_window_s')} s\n\n"
            "## Table 5 layout (this run beside the paper)\n\n"
            "| Metric | This run | Paper | Unit |\n|---|---:|---:|---|\n")
    body = "".join(f"| {a} | {b} | {c} | {d} |\n" for a, b, c, d in table_rows(metrics))
    foot = "\nNotes:\n\n" + "".join(f"- {n}\n" for n in footnotes(metrics, notes))
    extra = "".join("\n" + s for s in (extra_sections or []))
    return head + body + foot + extra


def console_table(metrics: dict, notes: RunNotes | None = None):
    """A rich Table of the same rows with the same footnotes under it, for printing at the end
    of a run."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    t = Table(title=f"DFCOA {metrics.get('scenario')} - {metrics.get('agents')} UGVs, "
                    f"seed {metrics.get('seed')}, {metrics.get('mode')}")
    for name, justify in (("Metric", "left"), ("This run", "right"), ("Paper", "right"),
                          ("Unit", "left")):
        t.add_column(name, justify=justify)
    for row in table_rows(metrics):
        t.add_row(*row)
    if metrics.get("verdict"):
        t.caption = verdict_line(metrics["verdict"])
    foot = Text("\n".join(f"* {n}" for n in footnotes(metrics, notes)))
    return Group(t, foot)
