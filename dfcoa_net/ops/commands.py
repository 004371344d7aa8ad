"""The command line of each process ``up`` starts (docs/design.md section 1): ``dfcoa-net
<role>`` with the router's endpoint, the fleet, the run's scenario file, its mode, the lease,
the supervisor's id (the process leaves with it) and the process's own credentials. The units
and compose files in deploy/ start the same commands by hand."""

from __future__ import annotations

from dfcoa_net.net.acl import identity_of
from dfcoa_net.ops.request import RunRequest
from dfcoa_net.ops.security import RunSecurity


def role_args(name: str, req: RunRequest, endpoint: str, lease_s: float, supervisor: str,
              security: RunSecurity, resume: bool = False) -> list[str]:
    """The arguments of process ``name`` (router, world, leader, leader-standby, recorder,
    viewer, agentN); ``endpoint``: the router's listener for the router, else where the
    process connects (a link fault's proxy, or the router)."""
    lease = ["--lease-s", f"{lease_s:g}"]
    if name == "router":
        return ["router", "--listen", endpoint, *lease, *security.router_args()]
    joined = ["--connect", endpoint, "--fleet", req.fleet, "--scenario", str(req.scenario_file),
              "--supervisor", supervisor, *lease, *security.args(identity_of(name))]
    if name == "viewer":  # it leaves when the mission is over, with the others
        return ["view", *joined, "--port", str(req.view_port), "--until-done"]
    common = [*joined, "--mode", req.mode.value]
    if name == "recorder":
        return ["record", *common, "--out", str(req.run_dir),
                *(["--resume"] if resume else []), *(["--soak"] if req.soak else [])]
    if name.startswith("leader"):
        return ["leader", *common, *(["--standby"] if resume or name != "leader" else [])]
    if name == "world":
        return ["world", *common, "--speed", str(req.speed)]
    ckpt = req.run_dir / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    return ["agent", "--id", name.removeprefix("agent"), *common, "--speed", str(req.speed),
            "--checkpoint", str(ckpt / f"{name}.json"), *(["--resume"] if resume else [])]
