"""Who may do what on a fleet's router: identities and the access-control list generated from
the key-expression module (docs/design.md section 13).

Pure: no Zenoh, no files. ``fleet_identities`` names one identity per role instance (its Zenoh
username and, for a router, its certificate's common name); ``grants`` says, per identity,
which keys it may publish on, subscribe to, declare liveliness tokens on and watch, each key
built by ``dfcoa_net.net.keys`` so the list cannot drift from the topics; ``access_control``
turns them into Zenoh's ``access_control`` section (rules, subjects, policies) with
``default_permission = "deny"``: an identity not listed, or a message no grant covers, gets
nothing.

The decentralisation rule (docs/design.md section 2) is the agent's grant: it hears the VL
state and its own sensors, says its own command and status, and sees only the world's and
the supervisor's liveliness tokens (the supervisor's: a process ``up`` started leaves with it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dfcoa_net.net import keys

# the message kinds of Zenoh's access control (zenoh 1.x), grouped by what a grant allows
_PUB = ["put", "delete"]
_LIVELY_WATCH = ["declare_liveliness_subscriber", "liveliness_query"]
ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"]


@dataclass(frozen=True)
class Identity:
    """One role instance's identity: ``name`` is its Zenoh username (and a router's
    certificate common name)."""

    name: str
    role: str  # one of keys.ROLES
    agent_id: int | None = None


@dataclass
class Grant:
    """What one identity may do; every entry is a key expression."""

    publish: list[str] = field(default_factory=list)
    subscribe: list[str] = field(default_factory=list)
    tokens: list[str] = field(default_factory=list)  # liveliness tokens it may declare
    watch: list[str] = field(default_factory=list)  # liveliness tokens it may see
    everything: list[str] = field(default_factory=list)  # a router link: every message


def fleet_identities(n_agents: int, routers: list[str] = ()) -> list[Identity]:
    """Every identity of a fleet: world, both leaders, recorder, supervisor, the live viewer,
    the agents and one per named router (``router-<name>``)."""
    if n_agents < 1:
        raise ValueError("a fleet has at least one agent")
    ids = [Identity("world", "world"), Identity("leader", "leader"),
           Identity("leader-standby", "leader"), Identity("recorder", "recorder"),
           Identity("supervisor", "supervisor"), Identity("viewer", "viewer")]
    ids += [Identity(f"agent-{i}", "agent", i) for i in range(1, n_agents + 1)]
    ids += [Identity(router_identity(r), "router") for r in routers]
    return ids


def router_identity(name: str) -> str:
    return f"router-{name}"


def identity_of(process: str) -> str:
    """The identity a process ``up`` starts uses: ``agent3`` -> ``agent-3``; the others by
    their own name (``world``, ``leader``, ``leader-standby``, ``recorder``)."""
    if process.startswith("agent") and process[5:].isdigit():
        return f"agent-{int(process[5:])}"
    return process


def _telemetry(fleet: str, source: str) -> list[str]:
    return [keys.telemetry(fleet, source, kind) for kind in keys.TELEMETRY]


def grants(fleet: str, ident: Identity) -> Grant:
    """The grant of one identity on ``fleet`` (the module docstring has the rules)."""
    base_watch = [keys.role_alive(fleet, "world"), keys.role_alive(fleet, "supervisor")]
    if ident.role == "agent":
        i = ident.agent_id
        return Grant(publish=[keys.cmd(fleet, i), keys.status(fleet, i),
                              *_telemetry(fleet, f"agent{i}")],
                     subscribe=[keys.vl_state(fleet), keys.sensors(fleet, i),
                                keys.scenario(fleet)],
                     tokens=[keys.alive(fleet, "agent", i)], watch=base_watch)
    if ident.role == "world":
        return Grant(publish=[keys.clock(fleet), keys.truth(fleet), keys.mission_end(fleet),
                              keys.events(fleet), keys.all_sensors(fleet), keys.scenario(fleet),
                              *_telemetry(fleet, "world")],
                     subscribe=[keys.vl_state(fleet), keys.all_cmds(fleet)],
                     tokens=[keys.alive(fleet, "world", "0"), keys.alive(fleet, "world", "done")],
                     watch=[keys.all_alive(fleet)])  # it waits for every process's token
    if ident.role == "leader":  # primary and standby alike: a restarted primary is a standby
        return Grant(publish=[keys.vl_state(fleet), keys.vl_plan(fleet), keys.events(fleet),
                              *_telemetry(fleet, "leader-primary"),
                              *_telemetry(fleet, "leader-standby")],
                     subscribe=[keys.clock(fleet), keys.vl_state(fleet), keys.scenario(fleet)],
                     tokens=[keys.alive(fleet, "leader", "primary"),
                             keys.alive(fleet, "leader", "standby")],
                     watch=[*base_watch, keys.role_alive(fleet, "leader")])
    if ident.role == "recorder":  # hears everything, says nothing but its own telemetry
        return Grant(publish=_telemetry(fleet, "recorder"),
                     subscribe=[keys.everything(fleet)],
                     tokens=[keys.alive(fleet, "recorder", "0")], watch=base_watch)
    if ident.role == "viewer":  # the live view hears the fleet and says nothing
        return Grant(subscribe=[keys.everything(fleet)],
                     tokens=[keys.alive(fleet, "viewer", "0")], watch=base_watch)
    if ident.role == "supervisor":  # readiness, the clock for faults, events, status, soak
        return Grant(publish=[keys.events(fleet), keys.telemetry_of_prefix(fleet, "supervisor-")],
                     subscribe=[keys.clock(fleet), keys.vl_state(fleet),
                                keys.all_status(fleet), keys.all_telemetry(fleet, "hdr")],
                     tokens=[keys.role_alive(fleet, "supervisor")],
                     watch=[keys.all_alive(fleet), keys.all_routers()])
    if ident.role == "router":  # a link between hosts' routers carries the whole fleet
        return Grant(everything=[keys.everything(fleet), keys.all_routers()])
    raise ValueError(f"identity {ident.name!r}: no grant for role {ident.role!r}")


def _rule(rid: str, messages: list[str], flows: list[str], key_exprs: list[str]) -> dict:
    return {"id": rid, "messages": messages, "flows": flows, "permission": "allow",
            "key_exprs": key_exprs}


def access_control(fleet: str, identities: list[Identity]) -> dict:
    """Zenoh's ``access_control`` section for a router of ``fleet``: one subject per identity
    (by username; a router also by certificate common name), its grant's rules, deny by
    default."""
    rules, subjects, policies = [], [], []
    for ident in identities:
        g, n = grants(fleet, ident), ident.name
        mine = []
        for suffix, messages, flows, exprs in (
                ("pub", _PUB, ["ingress"], g.publish),
                # a publisher learns of the fleet's subscriptions (their key expressions, no
                # data): zenoh's clients send only where the router declared a matching
                # subscriber, and a declaration is matched whole, so the recorder's
                # ``dfcoa/F/**`` is inside no single topic (measured: without it a publisher
                # declared before its first put sent nothing)
                ("reach", ["declare_subscriber"], ["egress"],
                 [keys.everything(fleet)] if g.publish else []),
                ("sub", ["declare_subscriber"], ["ingress"], g.subscribe),
                ("hear", _PUB, ["egress"], g.subscribe),
                ("token", ["liveliness_token"], ["ingress"], g.tokens),
                ("watch", _LIVELY_WATCH, ["ingress"], g.watch),
                ("see", ["liveliness_token", "reply"], ["egress"], g.watch),
                ("all", ALL_MESSAGES, ["ingress", "egress"], g.everything)):
            if exprs:
                rules.append(_rule(f"{n}-{suffix}", messages, flows, exprs))
                mine.append(f"{n}-{suffix}")
        subjects.append({"id": f"{n}-user", "usernames": [n]})
        ids = [f"{n}-user"]
        if ident.role == "router":
            subjects.append({"id": f"{n}-cert", "cert_common_names": [n]})
            ids.append(f"{n}-cert")
        policies.append({"id": n, "rules": mine, "subjects": ids})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
