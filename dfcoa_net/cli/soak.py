"""``dfcoa-net soak``: hours of patrol with recorded latencies; ``soak report DIR`` rebuilds."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError

from dfcoa_net.cli.app import (
    AgentsOpt,
    InsecureOpt,
    ModeOpt,
    SeedOpt,
    SpeedOpt,
    ZenohConfigOpt,
    app,
    console,
    fail,
    fleet_overrides,
    load,
    log_config,
    security_of,
)
from dfcoa_net.config import Mode
from dfcoa_net.loader import format_validation_error
from dfcoa_net.logs import setup_logging

soak_app = typer.Typer(invoke_without_command=True,
                       help="A soak test: the fleet patrols (a looping mission) for --duration "
                       "or until Ctrl-C, with recorded latencies (latency.hlog), resources, "
                       "laps, message accounting and a verdict per criterion.")
app.add_typer(soak_app, name="soak")

_DURATION = re.compile(r"^(?:(\d+(?:\.\d+)?)h)?(?:(\d+(?:\.\d+)?)m)?(?:(\d+(?:\.\d+)?)s)?$")


def parse_duration(text: str) -> float:
    """Wall seconds of ``90s``, ``30m``, ``2h``, ``1h30m``."""
    m = _DURATION.match(text.strip())
    if not text.strip() or m is None or not any(m.groups()):
        raise ValueError(f"--duration {text!r}: expected e.g. 90s, 30m, 2h or 1h30m")
    h, mi, s = (float(g or 0) for g in m.groups())
    seconds = 3600 * h + 60 * mi + s
    if not 0 < seconds <= 604_800:
        raise ValueError(f"--duration {text!r}: between 1 s and a week")
    return seconds


@soak_app.callback()
def soak(
    ctx: typer.Context,
    scenario: Annotated[str, typer.Option(help="Bundled scenario (its patrol) or a TOML file "
                                          "with leader.waypoints.")] = "scenario1",
    agents: AgentsOpt = None,
    seed: SeedOpt = None,
    duration: Annotated[str | None, typer.Option(
        help="Wall time: 90s, 30m, 2h, 1h30m (default: until Ctrl-C, keeping the newest 12 "
        "segments).")] = None,
    chaos: Annotated[bool, typer.Option(
        help="Inject a seeded random schedule of faults (kill, freeze, restart, delay, "
        "partition, leader kill) at --chaos-rate; the restart policy brings processes "
        "back.")] = False,
    chaos_rate: Annotated[float | None, typer.Option(
        help="Faults per hour (default: the scenario's soak.chaos.rate_per_h, 6).")] = None,
    chaos_seed: Annotated[int | None, typer.Option(help="Seed of the chaos schedule.")] = None,
    fault: Annotated[list[str] | None, typer.Option(
        help="A fault as for `up --fault` (repeatable), e.g. kill:agent2@60s.")] = None,
    warmup: Annotated[str | None, typer.Option(
        help="Warm-up excluded from the RSS slopes and the latency baseline (default "
        "5m).")] = None,
    keep_segments: Annotated[int | None, typer.Option(
        min=1, help="Keep only the newest N MCAP segments.")] = None,
    mode: ModeOpt = Mode.realtime,
    speed: SpeedOpt = 1.0,
    out: Annotated[Path | None, typer.Option(
        help="Soak directory (default runs/<utc>-soak-<scenario>).")] = None,
    plots: Annotated[bool, typer.Option(help="Write plots/*.png.")] = True,
    force: Annotated[bool, typer.Option(
        help="Start even where this machine's memory looks too small.")] = False,
    tls: Annotated[bool, typer.Option(
        help="Every link over mutual TLS (certificates made for the soak).")] = False,
    insecure: InsecureOpt = False,
    zenoh_config: ZenohConfigOpt = None,
) -> None:
    """Run a soak (see ``dfcoa-net soak --help``); exits 1 when a criterion fails."""
    if ctx.invoked_subcommand is not None:
        return
    from dfcoa_net.fleet import StartPoseError
    from dfcoa_net.leader.core import PlanningError
    from dfcoa_net.ops.faults import FaultSpecError, parse_fault
    from dfcoa_net.ops.request import resolve_request
    from dfcoa_net.ops.soak import run_soak, soak_scenario
    from dfcoa_net.rundir.files import default_run_dir

    setup_logging(log_config(ctx), "supervisor", 0)
    overrides = fleet_overrides(agents, seed)
    try:
        wall_s = None if duration is None else parse_duration(duration)
        for key, value in (("soak.chaos.rate_per_h", chaos_rate),
                           ("soak.chaos.seed", chaos_seed),
                           ("soak.warmup_s", None if warmup is None else parse_duration(warmup)),
                           ("soak.keep_segments", keep_segments)):
            if value is not None:
                overrides[key] = value
        extra = [parse_fault(f) for f in fault or ()]
    except (FaultSpecError, ValueError) as exc:
        raise fail(str(exc)) from exc
    sc, grid = load(scenario, overrides)
    try:
        sc = soak_scenario(sc, wall_s, speed, chaos, extra)
        run_dir = out or default_run_dir(f"soak-{sc.name}")
        req = resolve_request(sc, grid, run_dir, mode=mode, speed=speed, standby=True,
                              log=log_config(ctx), force=force, soak=True,
                              security=security_of(None, insecure, zenoh_config, tls))
    except ValidationError as exc:
        raise fail(format_validation_error("soak", exc)) from exc
    except (StartPoseError, PlanningError, ValueError) as exc:
        raise fail(str(exc)) from exc
    rc, _summary = run_soak(req, wall_s, echo=lambda m: console.print(
        m, highlight=False, markup=False), plots=plots)
    console.print(f"soak directory: {run_dir}", highlight=False)
    raise typer.Exit(rc)


@soak_app.command("report")
def soak_report(
    directory: Annotated[Path, typer.Argument(help="A soak directory.")],
    plots: Annotated[bool, typer.Option(help="Write plots/*.png.")] = True,
    warmup: Annotated[str | None, typer.Option(
        help="Judge again with another warm-up (default: the soak's own).")] = None,
) -> None:
    """Rebuild summary.json, report.md and the plots of a soak directory from its files."""
    from dfcoa_net.config import ConfigError
    from dfcoa_net.loader import load_scenario
    from dfcoa_net.soak.report import verdict_line, write_report

    if not (directory / "soak.json").is_file() or not (directory / "scenario.toml").is_file():
        raise fail(f"{directory}: not a soak directory (no soak.json and scenario.toml)")
    try:
        sc, _ = load_scenario(directory / "scenario.toml")
        cfg = sc.soak if warmup is None else sc.soak.model_copy(
            update={"warmup_s": parse_duration(warmup)})
        summary = write_report(directory, cfg, plots=plots)
    except ConfigError as exc:
        raise fail(str(exc)) from exc
    except (OSError, ValueError) as exc:
        raise fail(f"{directory}: {exc}") from exc
    console.print(verdict_line(summary), highlight=False, markup=False)
    console.print(f"report: {directory / 'report.md'}", highlight=False)
    raise typer.Exit(0 if summary["verdict"]["ok"] else 1)
