"""A fleet's secrets directory: one identity per role instance, the router's password
dictionary, its access-control list, the fleet's CA and its certificates (docs/design.md
section 13).

``up`` makes one per run in a private temporary directory and removes it at the end;
``dfcoa-net secrets init DIR`` makes one to copy to several hosts. Layout::

    DIR/                      mode 0700
      fleet.json              fleet, agents, routers and their hosts, tls (no secret)
      acl.json                the routers' access_control section (no secret)
      dictionary.txt          0600: user:password of every identity (the routers')
      identities/NAME.json    0600: {"user": NAME, "password": ...}
      ca.pem, ca.key          the fleet CA (the key 0600)
      certs/NAME.pem, .key    a router's certificate (every identity's with client_certs)

``settings`` turns one identity's files into Zenoh settings (key path -> value) for a client
or a router; nothing secret is ever put on a command line: a process is handed ``DIR`` and its
identity's name.
"""

from __future__ import annotations

import json
import os
import secrets as token
from dataclasses import dataclass, field
from pathlib import Path

from dfcoa_net.net import certs
from dfcoa_net.net.acl import Identity, access_control, fleet_identities
from dfcoa_net.rundir.files import write_atomic

LOOPBACK = ["127.0.0.1", "localhost"]


class SecretsError(ValueError):
    """A secrets directory that is missing, incomplete or for another fleet."""


@dataclass
class FleetSecrets:
    root: Path
    fleet: str
    n_agents: int
    routers: dict[str, list[str]] = field(default_factory=dict)  # name -> hosts it is dialled as
    client_certs: bool = False  # every identity has a certificate (clients over TLS)

    # ------------------------------------------------------------------ make, load
    @classmethod
    def create(cls, root: Path, fleet: str, n_agents: int,
               routers: dict[str, list[str]] | None = None,
               client_certs: bool = False) -> FleetSecrets:
        """Make every file of a new secrets directory (``root`` must be empty or absent)."""
        root = Path(root)
        if root.exists() and any(root.iterdir()):
            raise SecretsError(f"{root}: not empty (secrets are never overwritten)")
        s = cls(root, fleet, n_agents, dict(routers or {}), client_certs)
        root.mkdir(parents=True, exist_ok=True, mode=0o700)
        os.chmod(root, 0o700)
        for sub in ("identities", "certs"):
            (root / sub).mkdir(mode=0o700, exist_ok=True)
        lines = []
        for ident in s.identities():
            password = token.token_urlsafe(24)
            write_atomic(s.identity_file(ident.name),
                         json.dumps({"user": ident.name, "password": password}), private=True)
            lines.append(f"{ident.name}:{password}")
        write_atomic(s.dictionary_file, "\n".join(lines) + "\n", private=True)
        if s.routers or client_certs:
            ca = certs.make_ca(fleet)
            write_atomic(s.ca_file, ca.cert_pem)
            write_atomic(root / "ca.key", ca.key_pem, private=True)
            for ident in s.identities():
                hosts = s.routers.get(ident.name.removeprefix("router-"), LOOPBACK) \
                    if ident.role == "router" else LOOPBACK
                if ident.role == "router" or client_certs:
                    kp = certs.issue(ca, ident.name, hosts, fleet)
                    write_atomic(root / "certs" / f"{ident.name}.pem", kp.cert_pem)
                    write_atomic(root / "certs" / f"{ident.name}.key", kp.key_pem, private=True)
        write_atomic(root / "acl.json", json.dumps(s.acl(), indent=1) + "\n")
        write_atomic(root / "fleet.json", json.dumps(
            {"fleet": fleet, "agents": n_agents, "routers": s.routers,
             "client_certs": client_certs}, indent=1) + "\n")
        return s

    @classmethod
    def load(cls, root: Path) -> FleetSecrets:
        root = Path(root)
        try:
            meta = json.loads((root / "fleet.json").read_text())
            s = cls(root, str(meta["fleet"]), int(meta["agents"]),
                    {str(k): list(v) for k, v in meta.get("routers", {}).items()},
                    bool(meta.get("client_certs", False)))
        except FileNotFoundError:
            raise SecretsError(f"{root}: no fleet.json (make one with `dfcoa-net secrets "
                               "init DIR`)") from None
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise SecretsError(f"{root / 'fleet.json'}: unreadable ({exc})") from None
        return s

    # ------------------------------------------------------------------ contents
    def identities(self) -> list[Identity]:
        return fleet_identities(self.n_agents, list(self.routers))

    def acl(self) -> dict:
        return access_control(self.fleet, self.identities())

    def identity_file(self, name: str) -> Path:
        return self.root / "identities" / f"{name}.json"

    @property
    def dictionary_file(self) -> Path:
        return self.root / "dictionary.txt"

    @property
    def ca_file(self) -> Path:
        return self.root / "ca.pem"

    def credentials(self, name: str) -> tuple[str, str]:
        """(user, password) of identity ``name``."""
        path = self.identity_file(name)
        try:
            d = json.loads(path.read_text())
            return str(d["user"]), str(d["password"])
        except FileNotFoundError:
            raise SecretsError(f"{path}: no such identity in {self.root} (identities: "
                               + ", ".join(i.name for i in self.identities()) + ")") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SecretsError(f"{path}: unreadable ({exc})") from None

    def cert(self, name: str) -> tuple[Path, Path] | None:
        pem, key = self.root / "certs" / f"{name}.pem", self.root / "certs" / f"{name}.key"
        return (pem, key) if pem.exists() and key.exists() else None

    def check(self, fleet: str, n_agents: int) -> None:
        """The run's fleet and size must be this directory's (its ACL names them)."""
        if fleet != self.fleet:
            raise SecretsError(f"{self.root}: made for fleet {self.fleet!r}, not {fleet!r}")
        if n_agents > self.n_agents:
            raise SecretsError(f"{self.root}: made for {self.n_agents} agents, the run has "
                               f"{n_agents}")

    # ------------------------------------------------------------------ zenoh settings
    def settings(self, name: str | None, mode: str, tls: bool) -> dict:
        """Zenoh settings (``insert_json5`` path -> value) of identity ``name`` as a client or
        a router; ``tls``: some endpoint is ``tls/``. A router without ``name`` (one host's
        embedded router) checks every session but dials nobody."""
        out: dict = {}
        usrpwd: dict = {}
        if mode == "router":
            usrpwd["dictionary_file"] = str(self.dictionary_file)
            out["access_control"] = self.acl()
        if name is not None:
            usrpwd["user"], usrpwd["password"] = self.credentials(name)
        out["transport/auth/usrpwd"] = usrpwd
        if tls:
            if not self.ca_file.exists():
                raise SecretsError(f"{self.root}: no fleet CA for tls/ endpoints (make the "
                                   "directory with --router NAME=HOST, or use tcp/)")
            link = {"root_ca_certificate": str(self.ca_file), "verify_name_on_connect": True}
            mine = self.cert(name) if name is not None else None
            if mine is not None:
                # zenoh presents a client certificate only with enable_mtls on that side too
                link.update(connect_certificate=str(mine[0]), connect_private_key=str(mine[1]),
                            enable_mtls=True)
                if mode == "router":
                    link.update(listen_certificate=str(mine[0]), listen_private_key=str(mine[1]))
            elif mode == "router":
                raise SecretsError(f"{self.root}: a tls/ router needs its certificate "
                                   f"(--name, one of: {', '.join(self.routers) or 'none made'})")
            out["transport/link/tls"] = link
        return out


def router_name_ok(name: str) -> str:
    """A router's name as it appears in its identity (``router-<name>``)."""
    if not name or not all(c.isalnum() or c in "-_" for c in name):
        raise SecretsError(f"router name {name!r}: use letters, digits, '-' or '_'")
    return name


def redacted(settings: dict) -> dict:
    """``settings`` without the secrets (passwords), to write where a user can read it."""
    def strip(x):
        if isinstance(x, dict):
            return {k: ("(secret)" if k == "password" and v else strip(v)) for k, v in x.items()}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    return strip(settings)
