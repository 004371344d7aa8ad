"""The Table 5 report: this run's figures beside the paper's, as Markdown and as a console table.

Pure formatting of a ``metrics.json`` dict; the paper's figures are the published Table 5 values
(FSE printed there in m^2; we report metres, docs/design.md section 7).
"""

from __future__ import annotations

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


def render_markdown(metrics: dict, extra_sections: list[str] | None = None) -> str:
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
    notes = ("\nFSE is reported in metres (the paper prints m^2). Paper figures are Table 5 of "
             "Rahaman et al.; 'Time to goal' for the paper is its 90 s run length (scenario 1) "
             "and 892 steps of 0.1 s (scenario 2).\n")
    extra = "".join("\n" + s for s in (extra_sections or []))
    return head + body + notes + extra


def console_table(metrics: dict):
    """A rich Table of the same rows, for printing at the end of a run."""
    from rich.table import Table

    t = Table(title=f"DFCOA {metrics.get('scenario')} - {metrics.get('agents')} UGVs, "
                    f"seed {metrics.get('seed')}, {metrics.get('mode')}")
    for name, justify in (("Metric", "left"), ("This run", "right"), ("Paper", "right"),
                          ("Unit", "left")):
        t.add_column(name, justify=justify)
    for row in table_rows(metrics):
        t.add_row(*row)
    if metrics.get("verdict"):
        t.caption = verdict_line(metrics["verdict"])
    return t
