"""Key expressions: the one home of every Zenoh topic name (docs/design.md section 2).

Everything lives under ``dfcoa/{fleet}/`` so several runs can share routers. No other module
writes a topic string; they call these functions.
"""

from __future__ import annotations

import re

ROOT = "dfcoa"
ROLES = ("router", "world", "leader", "agent", "recorder", "supervisor", "viewer")
_FLEET = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class KeyExprError(ValueError):
    """A fleet name or id that cannot be part of a key expression."""


def check_fleet(fleet: str) -> str:
    """Fleet names are plain words: no '/', '*', '$' or spaces can sneak into a key."""
    if not _FLEET.match(fleet):
        raise KeyExprError(f"fleet name {fleet!r}: use 1-64 letters, digits, '_' or '-'")
    return fleet


def _base(fleet: str) -> str:
    return f"{ROOT}/{check_fleet(fleet)}"


def _agent(agent_id: int) -> int:
    if not isinstance(agent_id, int) or isinstance(agent_id, bool) or agent_id < 1:
        raise KeyExprError(f"agent id {agent_id!r}: must be an integer >= 1")
    return agent_id


def clock(fleet: str) -> str:
    return f"{_base(fleet)}/world/clock"


def truth(fleet: str) -> str:
    return f"{_base(fleet)}/world/truth"


def mission_end(fleet: str) -> str:
    """The world's last word: its final tick and counters (``state.MissionEnd``)."""
    return f"{_base(fleet)}/world/end"


def scenario(fleet: str) -> str:
    """The world's scenario digest (``state.ScenarioDigest``), announced all run: every other
    process compares its own before it declares itself ready."""
    return f"{_base(fleet)}/world/scenario"


def vl_state(fleet: str) -> str:
    return f"{_base(fleet)}/vl/state"


def vl_plan(fleet: str) -> str:
    return f"{_base(fleet)}/vl/plan"


def sensors(fleet: str, agent_id: int) -> str:
    return f"{_base(fleet)}/ugv/{_agent(agent_id)}/sensors"


def cmd(fleet: str, agent_id: int) -> str:
    return f"{_base(fleet)}/ugv/{_agent(agent_id)}/cmd"


def status(fleet: str, agent_id: int) -> str:
    return f"{_base(fleet)}/ugv/{_agent(agent_id)}/status"


def all_cmds(fleet: str) -> str:
    """The world's one subscription for every agent's command."""
    return f"{_base(fleet)}/ugv/*/cmd"


def all_sensors(fleet: str) -> str:
    """What the world publishes: every agent's sensors."""
    return f"{_base(fleet)}/ugv/*/sensors"


def all_status(fleet: str) -> str:
    return f"{_base(fleet)}/ugv/*/status"


def events(fleet: str) -> str:
    """Faults started and ended, processes seen going down and up (``state.Event``)."""
    return f"{_base(fleet)}/events"


TELEMETRY = ("hdr", "seqs")


def bench(fleet: str, word: str) -> str:
    """A benchmark's own topic (``dfcoa-net bench shm``: ping/tcp, pong/shm, ...)."""
    return f"{_base(fleet)}/bench/{word}"


def telemetry(fleet: str, source: str, kind: str) -> str:
    """One process's interval telemetry: ``hdr`` (its latency histograms) or ``seqs`` (what
    it counted of the sequence numbers it received), e.g. ``dfcoa/default/telemetry/agent3/hdr``."""
    if kind not in TELEMETRY or not _FLEET.match(str(source)):
        raise KeyExprError(f"telemetry {source!r}/{kind!r}: a word and one of {TELEMETRY}")
    return f"{_base(fleet)}/telemetry/{source}/{kind}"


def all_telemetry(fleet: str, kind: str) -> str:
    return f"{_base(fleet)}/telemetry/*/{kind}"


def telemetry_of_prefix(fleet: str, prefix: str) -> str:
    """Both telemetry keys of every source whose name starts with ``prefix`` (the supervisors:
    ``supervisor-<host>-<pid>``); ``$*`` is Zenoh's wildcard inside one chunk."""
    if not _FLEET.match(prefix):
        raise KeyExprError(f"telemetry prefix {prefix!r}: a word")
    return f"{_base(fleet)}/telemetry/{prefix}$*/*"


def parse_telemetry(key: str, fleet: str) -> str | None:
    """The telemetry kind of ``dfcoa/{fleet}/telemetry/{source}/{kind}``, or None."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[:3] != [ROOT, fleet, "telemetry"] or parts[4] not in TELEMETRY:
        return None
    return parts[4]


def topic_word(key: str, fleet: str) -> str:
    """A key's name inside its fleet as one word, for counters and tags
    (``dfcoa/default/ugv/3/cmd`` -> ``ugv-3-cmd``); at most 32 characters."""
    prefix = f"{ROOT}/{fleet}/"
    rest = key[len(prefix):] if key.startswith(prefix) else key
    return re.sub(r"[^A-Za-z0-9_-]", "-", rest)[:32] or "-"


def everything(fleet: str) -> str:
    """The recorder's subscription: every topic of the fleet."""
    return f"{_base(fleet)}/**"


def alive(fleet: str, role: str, ident: str | int = "0") -> str:
    """Liveliness token of one process, e.g. ``dfcoa/default/alive/agent/3``."""
    if role not in ROLES:
        raise KeyExprError(f"role {role!r}: one of {', '.join(ROLES)}")
    ident = str(ident)
    if not _FLEET.match(ident):
        raise KeyExprError(f"process id {ident!r}: use letters, digits, '_' or '-'")
    return f"{_base(fleet)}/alive/{role}/{ident}"


def router_alive(zid: str) -> str:
    """A router's liveliness token: one per router, outside every fleet (a router serves all
    the fleets that use it). The root ``dfcoa-routers`` cannot clash with ``dfcoa/{fleet}``."""
    if not _FLEET.match(str(zid)):
        raise KeyExprError(f"router id {zid!r}: use letters, digits, '_' or '-'")
    return f"{ROOT}-routers/{zid}"


def all_routers() -> str:
    return f"{ROOT}-routers/*"


def all_alive(fleet: str) -> str:
    return f"{_base(fleet)}/alive/**"


def role_alive(fleet: str, role: str) -> str:
    """Every liveliness token of one role, e.g. the world's (``0`` and ``done``)."""
    if role not in ROLES:
        raise KeyExprError(f"role {role!r}: one of {', '.join(ROLES)}")
    return f"{_base(fleet)}/alive/{role}/*"


def parse_agent_id(key: str, fleet: str) -> int | None:
    """The agent id in ``dfcoa/{fleet}/ugv/{id}/...``, or None when the key is not one."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[1] != fleet or parts[2] != "ugv":
        return None
    return int(parts[3]) if parts[3].isdigit() and int(parts[3]) >= 1 else None


def parse_alive(key: str, fleet: str) -> tuple[str, str] | None:
    """(role, id) of a liveliness key of this fleet, or None."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[1] != fleet or parts[2] != "alive":
        return None
    return (parts[3], parts[4]) if parts[3] in ROLES else None
