"""One command per role: the processes ``up`` starts (and an operator may start by hand on
another host). Each loads the run's scenario, joins the fleet and runs its role's shell."""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from pydantic import ValidationError

from dfcoa_net.cli.app import (
    AgentsOpt,
    ConnectOpt,
    FleetOpt,
    InsecureOpt,
    ModeOpt,
    ScenarioOpt,
    SecretsOpt,
    SeedOpt,
    SpeedOpt,
    ZenohConfigOpt,
    app,
    fail,
    fleet_overrides,
    load,
    log_config,
)
from dfcoa_net.config import Mode, NetworkConfig, check_endpoint
from dfcoa_net.loader import format_validation_error
from dfcoa_net.logs import setup_logging

LeaseOpt = Annotated[float, typer.Option(min=0.2, max=60, help="Zenoh lease in seconds: a "
                                          "link silent this long is dead.")]
IdentityOpt = Annotated[str | None, typer.Option(
    help="This process's identity in --secrets (default: its role's, e.g. agent-3).")]
SupervisorOpt = Annotated[str | None, typer.Option(
    hidden=True, help="The id of the supervisor that started this process (it stops when that "
    "supervisor's token has gone).")]


def _exit(rc: int) -> NoReturn:
    """End a role's process now that its shell has closed its session (or given up after
    ``close_timeout_s``): zenoh-python's threads can otherwise hang the interpreter's own exit,
    which left an agent running 30 s after its supervisor was SIGKILLed. Everything the role
    writes is closed by then; only the standard streams need flushing."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def _security(secrets: Path | None, identity: str | None, insecure: bool,
              zenoh_config: Path | None) -> dict:
    """The NetworkConfig fields of the security options: credentials, or --insecure."""
    if insecure and secrets is not None:
        raise fail("--insecure: cannot go with --secrets")
    if not insecure and secrets is None:
        raise fail("give the fleet's --secrets DIR (dfcoa-net secrets init), or --insecure")
    return {"secrets": secrets, "identity": None if insecure else identity,
            "zenoh_config": zenoh_config}


def _setup(ctx: typer.Context, role: str, ident, scenario: str, agents: int | None,
           seed: int | None, connect: list[str], fleet: str, supervisor: str | None,
           lease_s: float, security: dict):
    setup_logging(log_config(ctx), role, ident)
    sc, grid = load(scenario, fleet_overrides(agents, seed))
    try:
        net = NetworkConfig(connect=connect, fleet=fleet, supervisor=supervisor, lease_s=lease_s,
                            telemetry_interval_s=sc.soak.interval_s, **security)
    except ValidationError as exc:
        raise fail(format_validation_error("command line", exc)) from exc
    return sc, grid, net


@app.command()
def world(ctx: typer.Context, connect: ConnectOpt, scenario: ScenarioOpt = "scenario1",
          agents: AgentsOpt = None, fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep,
          speed: SpeedOpt = 1.0, seed: SeedOpt = None, supervisor: SupervisorOpt = None,
          lease_s: LeaseOpt = 1.0,
          secrets: SecretsOpt = None, identity: IdentityOpt = None, insecure: InsecureOpt = False,
          zenoh_config: ZenohConfigOpt = None) -> None:
    """The world server: clock, kinematics, collisions, LiDAR and odometry of every UGV."""
    from dfcoa_net.world.process import run_world

    sc, grid, net = _setup(ctx, "world", 0, scenario, agents, seed, connect, fleet, supervisor,
                           lease_s,
                           _security(secrets, identity or "world", insecure, zenoh_config))
    _exit(run_world(sc, grid, net, mode, speed))


@app.command()
def leader(ctx: typer.Context, connect: ConnectOpt, scenario: ScenarioOpt = "scenario1",
           agents: AgentsOpt = None, fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep,
           seed: SeedOpt = None, supervisor: SupervisorOpt = None, lease_s: LeaseOpt = 1.0,
           standby: Annotated[bool, typer.Option(
               help="Hot standby: follow the primary's VL state and take over from it when "
               "its liveliness token goes away.")] = False,
           secrets: SecretsOpt = None, identity: IdentityOpt = None, insecure: InsecureOpt = False,
           zenoh_config: ZenohConfigOpt = None) -> None:
    """The virtual leader: plans with improved A*, follows with pure pursuit, broadcasts VL."""
    from dfcoa_net.leader.process import run_leader

    sc, grid, net = _setup(ctx, "leader", "standby" if standby else "primary", scenario, agents,
                           seed, connect, fleet, supervisor, lease_s,
                           _security(secrets, identity or (
                               "leader-standby" if standby else "leader"), insecure,
                               zenoh_config))
    _exit(run_leader(sc, grid, net, mode, standby=standby))


@app.command()
def agent(ctx: typer.Context, connect: ConnectOpt,
          id: Annotated[int, typer.Option("--id", min=1, help="This UGV's id (1-based).")],
          scenario: ScenarioOpt = "scenario1", agents: AgentsOpt = None,
          fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep, seed: SeedOpt = None,
          supervisor: SupervisorOpt = None, lease_s: LeaseOpt = 1.0,
          checkpoint: Annotated[Path | None, typer.Option(
              help="Write the estimate here (atomically) every timeouts.checkpoint_every_ticks."
          )] = None,
          resume: Annotated[bool, typer.Option(
              help="Start from --checkpoint instead of the initial pose (after a restart).")
          ] = False,
          speed: SpeedOpt = 1.0,
          secrets: SecretsOpt = None, identity: IdentityOpt = None, insecure: InsecureOpt = False,
          zenoh_config: ZenohConfigOpt = None) -> None:
    """One UGV: its own MCL, neighbour detection, formation law and VFH* safety layer."""
    from dfcoa_net.agents.process import run_agent

    sc, grid, net = _setup(ctx, "agent", id, scenario, agents, seed, connect, fleet, supervisor,
                           lease_s,
                           _security(secrets, identity or f"agent-{id}", insecure, zenoh_config))
    if id > sc.formation.n_agents:
        raise fail(f"--id {id}: the fleet has {sc.formation.n_agents} agents")
    if resume and checkpoint is None:
        raise fail("--resume needs --checkpoint FILE")
    _exit(run_agent(id, sc, grid, net, mode, checkpoint=checkpoint, resume=resume,
                    speed=speed))


@app.command()
def record(ctx: typer.Context, connect: ConnectOpt,
           out: Annotated[Path, typer.Option(help="Run directory to write.")],
           scenario: ScenarioOpt = "scenario1", agents: AgentsOpt = None,
           fleet: FleetOpt = "default", mode: ModeOpt = Mode.lockstep, seed: SeedOpt = None,
           supervisor: SupervisorOpt = None, lease_s: LeaseOpt = 1.0,
           plots: Annotated[bool, typer.Option(help="Write plots/*.png.")] = True,
           resume: Annotated[bool, typer.Option(
               help="A restarted recorder: write the next run.N.mcap segment.")] = False,
           soak: Annotated[bool, typer.Option(
               help="A soak's recorder: MCAP segments, latency.hlog, laps.csv, events.csv, "
                    "messages.csv; nothing kept per tick.")] = False,
           secrets: SecretsOpt = None, identity: IdentityOpt = None, insecure: InsecureOpt = False,
           zenoh_config: ZenohConfigOpt = None) -> None:
    """The recorder: keeps what the fleet publishes and writes the run directory at the end."""
    from dfcoa_net.recorder.process import run_recorder

    sc, grid, net = _setup(ctx, "recorder", 0, scenario, agents, seed, connect, fleet,
                           supervisor, lease_s,
                           _security(secrets, identity or "recorder", insecure, zenoh_config))
    if resume and not soak and (out / "metrics.json").exists():
        # a restart resumes an unfinished run; a unit that always passes --resume
        # (deploy/systemd) must not add a new mission to a finished one
        raise fail(f"--resume: {out} holds a finished mission (its metrics.json): give the "
                   "recorder a new run directory")
    _exit(run_recorder(sc, grid, net, out, mode, plots=plots, resume=resume, soak=soak))


@app.command()
def router(
    ctx: typer.Context,
    listen: Annotated[list[str], typer.Option(help="Endpoint to listen on, e.g. "
                                              "tcp/127.0.0.1:7447 (repeatable).")],
    connect: Annotated[list[str] | None, typer.Option(
        help="Another host's router to link to (repeatable).")] = None,
    lease_s: LeaseOpt = 1.0,
    secrets: SecretsOpt = None,
    name: Annotated[str | None, typer.Option(
        help="This router's name in --secrets (its certificate for tls/ endpoints, its "
        "credentials for --connect).")] = None,
    insecure: InsecureOpt = False,
    zenoh_config: ZenohConfigOpt = None,
) -> None:
    """Run this host's Zenoh router (router mode of the Python library) until Ctrl-C: it checks
    every session's credentials and applies the fleet's access control (--secrets)."""
    from dfcoa_net.net.acl import router_identity
    from dfcoa_net.router.process import run_router

    setup_logging(log_config(ctx), "router", 0)
    for opt, e in [*(("--listen", e) for e in listen), *(("--connect", e) for e in connect or [])]:
        try:
            check_endpoint(e)
        except ValueError as exc:
            raise fail(f"{opt}: {exc}") from exc
    wide = [e for e in [*listen, *_file_listeners(zenoh_config)] if not _loopback(e)]
    if wide and secrets is None:
        raise fail(f"--listen {wide[0]}: a router reachable beyond this host must check "
                   "credentials: give --secrets DIR (dfcoa-net secrets init)")
    sec = _security(secrets, None if name is None else router_identity(name), insecure,
                    zenoh_config)
    try:
        net = NetworkConfig(listen=listen, connect=connect or [], lease_s=lease_s, **sec)
        _exit(run_router(net))
    except ValidationError as exc:
        raise fail(format_validation_error("command line", exc)) from exc
    except (ValueError, RuntimeError) as exc:  # bad secrets; a listener zenoh refused
        raise fail(str(exc)) from exc


def _file_listeners(zenoh_config: Path | None) -> list[str]:
    """The listen endpoints an operator's --zenoh-config file sets (they replace --listen's,
    so the rule for a router reachable beyond this host applies to them too)."""
    if zenoh_config is None:
        return []
    from dfcoa_net.config import ConfigError
    from dfcoa_net.net.session import operator_settings

    try:
        settings = operator_settings(zenoh_config)
    except ConfigError as exc:
        raise fail(f"--zenoh-config {exc}") from exc
    out: list[str] = []
    for key, value in settings.items():
        if key == "listen/endpoints" or key.startswith("listen/endpoints/"):
            out += [e for e in (value if isinstance(value, list) else [value])
                    if isinstance(e, str)]
    return out


def _loopback(endpoint: str) -> bool:
    """tcp/127.0.0.1:7447, tls/localhost:7447, tcp/[::1]:7447: reachable from this host only."""
    host = endpoint.partition("/")[2].rpartition(":")[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


@app.command()
def view(ctx: typer.Context, connect: ConnectOpt, scenario: ScenarioOpt = "scenario1",
         agents: AgentsOpt = None, fleet: FleetOpt = "default", seed: SeedOpt = None,
         port: Annotated[int, typer.Option(min=0, max=65535, help="The Foxglove WebSocket "
                                           "server's port (0: any free one).")] = 8765,
         host: Annotated[str, typer.Option(help="The address the WebSocket server listens "
                                           "on.")] = "127.0.0.1",
         until_done: Annotated[bool, typer.Option(
             help="Stop when the mission is over (default: run until Ctrl-C).")] = False,
         supervisor: SupervisorOpt = None, lease_s: LeaseOpt = 1.0,
         secrets: SecretsOpt = None, identity: IdentityOpt = None, insecure: InsecureOpt = False,
         zenoh_config: ZenohConfigOpt = None) -> None:
    """The live view: a Foxglove WebSocket server fed from the fleet's topics (map, robots,
    scans, slots, plan, metrics, events). Open Foxglove, 'Open connection', ws://HOST:PORT."""
    from dfcoa_net.viewer.process import run_viewer

    sc, grid, net = _setup(ctx, "viewer", 0, scenario, agents, seed, connect, fleet, supervisor,
                           lease_s, _security(secrets, identity or "viewer", insecure,
                                              zenoh_config))
    try:
        rc = run_viewer(sc, grid, net, host, port, until_done=until_done)
    except RuntimeError as exc:  # the port is taken, the address is not this host's
        raise fail(f"--host {host} --port {port}: {exc}") from exc
    _exit(rc)
