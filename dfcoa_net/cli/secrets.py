"""``dfcoa-net secrets``: a fleet's credentials, access control and certificates for several
hosts (``up`` on one host makes its own for every run; docs/design.md section 13)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from dfcoa_net.cli.app import FleetOpt, app, console, fail

secrets_app = typer.Typer(no_args_is_help=True, help="A fleet's secrets directory: one "
                          "identity per process, the routers' access control, a fleet CA.")
app.add_typer(secrets_app, name="secrets")


def _routers(specs: list[str]) -> dict[str, list[str]]:
    from dfcoa_net.net.secrets import router_name_ok

    out: dict[str, list[str]] = {}
    for spec in specs:
        name, sep, hosts = spec.partition("=")
        hosts_l = [h.strip() for h in hosts.split(",") if h.strip()]
        if not sep or not hosts_l:
            raise ValueError(f"--router {spec!r}: NAME=HOST[,HOST...], e.g. a=10.0.0.1,hosta")
        out[router_name_ok(name.strip())] = hosts_l
    return out


@secrets_app.command("init")
def init(
    directory: Annotated[Path, typer.Argument(help="Directory to create (must not exist or "
                                              "be empty).")],
    agents: Annotated[int, typer.Option(min=1, max=256, help="Fleet size (its ACL names "
                                        "every agent).")],
    fleet: FleetOpt = "default",
    router: Annotated[list[str] | None, typer.Option(
        help="A host's router: NAME=HOST[,HOST] (the names and addresses other hosts dial; "
        "repeatable). Each gets a certificate from the fleet CA for tls/ links.")] = None,
    client_certs: Annotated[bool, typer.Option(
        help="Also give every process a certificate (clients over tls/).")] = False,
) -> None:
    """Make the secrets of one fleet: copy DIR to every host, then run each host's router
    with `--secrets DIR --name NAME` and `up` with `--secrets DIR` (see deploy/README.md)."""
    from dfcoa_net.net.keys import KeyExprError, check_fleet
    from dfcoa_net.net.secrets import FleetSecrets

    try:
        check_fleet(fleet)
        s = FleetSecrets.create(directory, fleet, agents, _routers(router or []),
                                client_certs=client_certs)
    except (KeyExprError, ValueError) as exc:
        raise fail(str(exc)) from exc
    except OSError as exc:
        raise fail(f"{directory}: {exc.strerror}") from exc
    names = [i.name for i in s.identities()]
    console.print(f"fleet '{fleet}': {len(names)} identities ({', '.join(names)}) in "
                  f"{directory}; access control in {directory / 'acl.json'}"
                  + (f"; CA and router certificates for {', '.join(s.routers)}"
                     if s.routers else ""), highlight=False, soft_wrap=True)


@secrets_app.command("show")
def show(directory: Annotated[Path, typer.Argument(help="A secrets directory.")]) -> None:
    """What a secrets directory holds (no secret is printed)."""
    from dfcoa_net.net.secrets import FleetSecrets, SecretsError

    try:
        s = FleetSecrets.load(directory)
    except SecretsError as exc:
        raise fail(str(exc)) from exc
    console.print_json(json.dumps({
        "fleet": s.fleet, "agents": s.n_agents, "routers": s.routers,
        "identities": {i.name: {"role": i.role, "certificate": s.cert(i.name) is not None}
                       for i in s.identities()}}))
