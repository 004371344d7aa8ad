"""The security of one supervisor's run (docs/design.md section 13): which secrets directory
its processes are handed, the arguments that hand it over, what its router enforces.

By default a run gets a private secrets directory made for it (``XDG_RUNTIME_DIR`` or the
system's temporary directory, mode 0700) with one identity per process it may start, removed
when the run ends; ``Security.secrets`` names a fleet's own (several hosts); ``insecure`` none.
A process is handed the directory's path and its identity's name, never a secret.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net.acl import router_identity
from dfcoa_net.net.secrets import LOOPBACK, FleetSecrets
from dfcoa_net.net.session import effective_config
from dfcoa_net.ops.request import Security
from dfcoa_net.rundir.files import write_atomic

# the name of the router a TLS run starts on this host (its certificate's identity)
LOCAL_ROUTER = "local"


class RunSecurity:
    """The secrets of one run: made in ``prepare``, handed to every process, removed in
    ``close``."""

    def __init__(self, sec: Security):
        self.sec = sec
        self.dir: Path | None = sec.secrets
        self._own: Path | None = None  # the private directory made for this run

    @property
    def scheme(self) -> str:
        return "tls" if self.sec.tls else "tcp"

    @property
    def router_identity(self) -> str | None:
        """The identity of the router this run starts (a TLS router needs its certificate)."""
        return router_identity(LOCAL_ROUTER) if self._own and self.sec.tls else None

    def prepare(self, fleet: str, n_agents: int) -> None:
        if self.sec.insecure or self.dir is not None:
            return
        base = os.environ.get("XDG_RUNTIME_DIR")
        self._own = Path(tempfile.mkdtemp(prefix="dfcoa-secrets-",
                                          dir=base if base and os.path.isdir(base) else None))
        routers = {LOCAL_ROUTER: LOOPBACK} if self.sec.tls else {}
        FleetSecrets.create(self._own / "fleet", fleet, n_agents, routers,
                            client_certs=self.sec.tls)
        self.dir = self._own / "fleet"

    def net_for(self, net: NetworkConfig, identity: str | None) -> NetworkConfig:
        """``net`` with this run's secrets and ``identity`` (the supervisor's own session)."""
        return net.model_copy(update={"secrets": self.dir,
                                      "identity": identity if self.dir else None,
                                      "zenoh_config": self.sec.zenoh_config})

    def args(self, identity: str | None) -> list[str]:
        """The command-line options that hand a process its identity (never a secret)."""
        out = [] if self.sec.zenoh_config is None else [
            "--zenoh-config", str(self.sec.zenoh_config)]
        if self.dir is None:
            return [*out, "--insecure"]
        return [*out, "--secrets", str(self.dir),
                *([] if identity is None else ["--identity", identity])]

    def router_args(self) -> list[str]:
        named = ["--name", LOCAL_ROUTER] if self.router_identity else []
        return [*named, *self.args(None)]

    def write_router_config(self, run_dir: Path, fleet: str, endpoint: str) -> Path:
        """``RUN_DIR/zenoh/router.json``: the whole configuration of the router this run
        starts, passwords removed (what it enforces, for the user to read)."""
        router = self.net_for(NetworkConfig(fleet=fleet, listen=[endpoint]),
                              self.router_identity)
        out = run_dir / "zenoh" / "router.json"
        out.parent.mkdir(exist_ok=True)
        write_atomic(out, json.dumps(effective_config(router, "router"), indent=1,
                                     sort_keys=True) + "\n")
        return out

    def close(self) -> None:
        if self._own is not None:  # every process that used it has stopped
            shutil.rmtree(self._own, ignore_errors=True)
            self._own = None
