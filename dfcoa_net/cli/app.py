"""The command line's shared pieces: the typer apps, the consoles, one-line errors, loading a
scenario with its overrides, the global log options, the option types several commands share.

Exit codes: 0 success, 1 a run failed (its verdict: the mission did not complete as planned; or
a process crashed), 2 bad input (a wrong file, field or value; the message names the file, the
field and the reason), 130 interrupted.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError
from rich.console import Console
from rich.markup import escape

import dfcoa_net
from dfcoa_net.config import ConfigError, LogConfig, Mode
from dfcoa_net.loader import format_validation_error, load_scenario, resolve_scenario
from dfcoa_net.maps import MapError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="DFCOA multi-UGV formation control and obstacle avoidance over Zenoh.")
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks; each prints ratios against a "
                        "baseline run side by side in the same process.")
app.add_typer(bench_app, name="bench")
console = Console(stderr=False)
err_console = Console(stderr=True)


class LogLevel(StrEnum):
    debug = "debug"
    info = "info"
    warning = "warning"
    error = "error"


def _version(value: bool) -> None:
    if value:
        console.print(f"dfcoa-net {dfcoa_net.__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _global(
    ctx: typer.Context,
    log_level: Annotated[LogLevel, typer.Option(help="Lowest level of log lines written.")] = (
        LogLevel.info),
    log_json: Annotated[bool, typer.Option(help="Log lines as JSON objects.")] = False,
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Log options apply to every command (and to every process ``up`` starts)."""
    ctx.obj = LogConfig(level=log_level.value, json_lines=log_json)


def log_config(ctx: typer.Context) -> LogConfig:
    return ctx.obj if isinstance(ctx.obj, LogConfig) else LogConfig()


class Shape(StrEnum):
    rectangle = "rectangle"
    line = "line"
    column = "column"
    wedge = "wedge"
    diamond = "diamond"
    circle = "circle"
    grid = "grid"


class VfhProfile(StrEnum):
    paper = "paper"
    tuned = "tuned"


class Law(StrEnum):
    corrected = "corrected"
    paper = "paper"


def fail(msg: str, code: int = 2) -> typer.Exit:
    """Print ``error: MSG`` (one line per problem) and return the Exit to raise."""
    # soft_wrap: a long path in the message must stay on one line for grep and for tests
    # the message is text, not markup: "[maps] ros_dir ..." lost its "[maps]" to rich
    err_console.print("[red]error:[/red] " + escape(msg), highlight=False, soft_wrap=True)
    return typer.Exit(code)


def load(name_or_path: str, overrides: dict):
    """A bundled scenario or a TOML file, with dotted-path overrides; its map's grid."""
    from dfcoa_net.maps import grid_from_config

    try:
        path = resolve_scenario(name_or_path)
        scenario, base = load_scenario(path)
        if overrides:
            scenario = scenario.with_overrides(**overrides)
        grid = grid_from_config(scenario.map, base)
    except (ConfigError, MapError) as exc:
        raise fail(str(exc)) from exc
    except ValidationError as exc:  # a command-line override that the scenario rejects
        raise fail(format_validation_error(f"{name_or_path} (with command-line options)",
                                           exc)) from exc
    return scenario, grid


def fleet_overrides(agents: int | None = None, seed: int | None = None,
                    shape: Shape | None = None, vfh_profile: VfhProfile | None = None,
                    law: Law | None = None) -> dict:
    """The command-line options that override a scenario, as dotted-path overrides."""
    out: dict = {}
    for key, value in (("formation.n_agents", agents), ("seed", seed),
                       ("formation.shape", shape), ("vfh.profile", vfh_profile),
                       ("controller.law", law)):
        if value is not None:
            out[key] = value.value if isinstance(value, StrEnum) else value
    return out


ConnectOpt = Annotated[list[str], typer.Option(
    metavar="ENDPOINT", help="This host's router endpoint, e.g. tcp/127.0.0.1:7447 (repeatable).")]
FleetOpt = Annotated[str, typer.Option(
    metavar="NAME", help="Fleet name: several runs can share routers.")]
ScenarioOpt = Annotated[str, typer.Option(
    metavar="SCENARIO", help="Bundled scenario name or TOML file.")]
AgentsOpt = Annotated[int | None, typer.Option(min=1, max=256, metavar="N",
                                               help="Number of UGVs.")]
SeedOpt = Annotated[int | None, typer.Option(min=0, metavar="N",
                                             help="Seed (default: the file's).")]
ModeOpt = Annotated[Mode, typer.Option(help="lockstep (deterministic) or realtime.")]
SpeedOpt = Annotated[float, typer.Option(min=0.01, max=1000, metavar="X",
                                         help="Realtime speed-up.")]
SecretsOpt = Annotated[Path | None, typer.Option(
    metavar="DIR", help="The fleet's secrets directory (dfcoa-net secrets init): credentials, "
    "access control, certificates.")]
InsecureOpt = Annotated[bool, typer.Option(
    help="No credentials and no access control: any process that reaches the router can "
    "read and write every topic.")]
ZenohConfigOpt = Annotated[Path | None, typer.Option(
    metavar="FILE",
    help="A Zenoh configuration file (JSON5) whose settings go over the generated ones.")]


def security_of(secrets: Path | None, insecure: bool, zenoh_config: Path | None,
                tls: bool = False):
    """The command line's security options as one ``Security`` (checked by the request)."""
    from dfcoa_net.ops.request import Security

    return Security(insecure=insecure, secrets=secrets, tls=tls, zenoh_config=zenoh_config)
