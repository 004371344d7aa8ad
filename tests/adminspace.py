"""Ask a Zenoh router's admin space what each connected client session has declared.

A test uses this to prove what a process subscribes to by asking the router, not by trusting
the process's own log. The router must be started with ``ADMIN_CONFIG`` inserted into its
``zenoh.Config``; every function here takes an OPEN ``zenoh.Session`` that is a client of that
router (the test's own probe session) and never opens or closes a session.

What the router (zenoh 1.10, router mode) answers, one reply per key expression:

``@/<router_zid>/router``
    JSON ``{"zid", "version", "locators", "sessions": [{"peer": <zid>, "whatami": "client",
    "links": [...], ...}], ...}``: every transport session of the router (the querying session
    too), not the router's own session.
``@/<router_zid>/router/<kind>/<key expression>``, kind in ``ENTITY_KINDS``
    JSON ``{"routers": [...], "peers": [...], "clients": [<zid>, ...]}``: the key expression is
    in the reply key; the sessions that declared it are in ``clients``. Two sessions declaring
    the same key share one reply; one session declaring it twice shows once.

Caveats (checked on 1.10.2): liveliness SUBSCRIBERS are not reported anywhere (they are
interests, not subscriptions), so they cannot be proved this way; liveliness tokens are. The
router's own session's declarations appear with the router's zid in ``clients``. A declaration
or undeclaration shows within a few ms; a closed or killed process's entries vanish as soon as
its TCP link closes, a frozen one's after its lease. Only the router the probe session is
connected to is asked (``routers_zid()[0]``): clients of other routers are not in ``clients``.
"""

from __future__ import annotations

import json

import zenoh

# Router config (json5 key -> json5 value). read defaults to true in zenoh 1.x; it is set here
# so the intent is explicit. write stays false (the default): nothing here writes.
ADMIN_CONFIG: dict[str, str] = {
    "adminspace/enabled": "true",
    "adminspace/permissions/read": "true",
}

ENTITY_KINDS = ("subscriber", "publisher", "queryable", "querier", "token")


class AdminSpaceError(RuntimeError):
    """The router did not answer its admin space (not enabled, or not reachable)."""


def router_zid(session: zenoh.Session) -> str:
    """The zid of the router this client session is connected to."""
    zids = [str(z) for z in session.info.routers_zid()]
    if not zids:
        raise AdminSpaceError("this session is connected to no router")
    return zids[0]


def _router_entries(session: zenoh.Session, timeout_s: float,
                    subtree: str = "**") -> tuple[str, dict[str, object]]:
    """Everything under ``@/<zid>/router/<subtree>`` as {reply key: decoded JSON}, non-JSON
    skipped, plus the ``@/<zid>/router`` reply itself, which proves the admin space answered at
    all, so an empty listing is never confused with a disabled admin space. A query that times
    out (seen once while a fleet's processes were starting) raises ``AdminSpaceError``: the
    caller asks again."""
    rz = router_zid(session)
    prefix = f"@/{rz}/router"
    out: dict[str, object] = {}
    replies = list(session.get(f"{prefix}/{subtree}", timeout=timeout_s))
    if subtree != "**":
        replies += list(session.get(prefix, timeout=timeout_s))
    for reply in replies:
        if reply.ok is None:
            raise AdminSpaceError(f"{prefix}/**: {reply.err.payload.to_string()}")
        sample = reply.ok
        if not str(sample.encoding).startswith("application/json"):
            continue  # metrics (gzip) and linkstate (graphviz text)
        out[str(sample.key_expr)] = json.loads(sample.payload.to_bytes())
    if prefix not in out:
        raise AdminSpaceError(f"router {rz} did not answer {prefix}: start it with ADMIN_CONFIG")
    return prefix, out


def sessions(session: zenoh.Session, timeout_s: float = 2.0) -> dict[str, str]:
    """zid -> whatami ("client", "peer", "router") of every session connected to the router,
    this probe session included."""
    prefix, entries = _router_entries(session, timeout_s)
    info = entries[prefix]
    return {str(s["peer"]): str(s["whatami"]) for s in info.get("sessions", [])}


def entities(session: zenoh.Session, kind: str, timeout_s: float = 2.0) -> dict[str, list[str]]:
    """Client session zid -> sorted key expressions of its declared ``kind`` entities
    (``ENTITY_KINDS``), as the router reports them."""
    if kind not in ENTITY_KINDS:
        raise ValueError(f"kind {kind!r}: one of {ENTITY_KINDS}")
    prefix, entries = _router_entries(session, timeout_s, f"{kind}/**")
    head = f"{prefix}/{kind}/"
    by_zid: dict[str, set[str]] = {}
    for key, value in entries.items():
        if key.startswith(head) and isinstance(value, dict):
            for zid in value.get("clients", []):
                by_zid.setdefault(str(zid), set()).add(key[len(head):])
    return {zid: sorted(keys) for zid, keys in sorted(by_zid.items())}


def subscribers(session: zenoh.Session, timeout_s: float = 2.0) -> dict[str, list[str]]:
    """Client session zid -> sorted key expressions of its (data) subscribers. Liveliness
    subscribers are not included: the admin space does not report them at all."""
    return entities(session, "subscriber", timeout_s)


def tokens(session: zenoh.Session, timeout_s: float = 2.0) -> dict[str, list[str]]:
    """Client session zid -> sorted key expressions of its liveliness tokens."""
    return entities(session, "token", timeout_s)


def token_owner(session: zenoh.Session, key: str, timeout_s: float = 2.0) -> str | None:
    """The zid of the session that declared the liveliness token ``key`` (e.g. a process's
    ``alive`` token), or None; this finds a process's zid without trusting its output."""
    owners = [zid for zid, keys in tokens(session, timeout_s).items() if key in keys]
    if len(owners) > 1:
        raise AdminSpaceError(f"token {key} declared by several sessions: {owners}")
    return owners[0] if owners else None
