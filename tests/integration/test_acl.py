"""The fleet's router enforces who may do what (docs/design.md section 13), on a real router
process with a fleet's secrets: an outsider opens no session, and a process holding agent 2's
credentials reaches nothing outside agent 2's grant.

Every ACL test runs twice: with the generated access control (``on``) and with the same router
told by ``--zenoh-config`` to switch it off (``off``), where the same forbidden message must
arrive: each test is shown to fail without the ACL. "Receives nothing" is judged once a
control message, sent after the forbidden one on an allowed topic to the same receiver, has
arrived.
"""

from __future__ import annotations

import threading
import time

import pytest
from netutil import RouterProc, free_port, wait_for

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.secrets import FleetSecrets
from dfcoa_net.net.session import FleetSession, SessionError

FLEET = "acl"


@pytest.fixture(scope="module")
def secrets(tmp_path_factory):
    return FleetSecrets.create(tmp_path_factory.mktemp("sec") / "fleet", FLEET, 4)


@pytest.fixture(scope="module", params=["on", "off"])
def fleet_router(request, secrets, tmp_path_factory):
    extra = []
    if request.param == "off":
        off = tmp_path_factory.mktemp("zcfg") / "acl-off.json5"
        off.write_text("{ // the same router without its access control\n"
                       "  access_control: { enabled: false },\n}\n")
        extra = ["--zenoh-config", str(off)]
    r = RouterProc(free_port(), extra, secrets=secrets.root, fleet=FLEET)
    try:
        yield r, request.param == "on"
    finally:
        r.stop()


def _as(router, secrets, identity: str | None, password: str | None = None) -> FleetSession:
    net = NetworkConfig(connect=[router.endpoint], fleet=FLEET,
                        secrets=None if identity is None else secrets.root, identity=identity)
    if password is None:
        return FleetSession(net, name=identity or "outsider")
    # a wrong password: the identity's file with another password
    wrong = secrets.root.parent / f"wrong-{identity}"
    if not wrong.exists():
        import shutil

        shutil.copytree(secrets.root, wrong)
        (wrong / "identities" / f"{identity}.json").write_text(
            f'{{"user": "{identity}", "password": "{password}"}}')
    return FleetSession(net.model_copy(update={"secrets": wrong}), name=identity)


class _Inbox:
    def __init__(self):
        self.lock = threading.Lock()
        self.got: list[tuple[str, bytes]] = []

    def __call__(self, key: str, payload: bytes) -> None:
        with self.lock:
            self.got.append((key, payload))

    def has(self, payload: bytes) -> bool:
        with self.lock:
            return any(p == payload for _, p in self.got)


def _judge(inbox: _Inbox, forbidden, control, acl_on: bool) -> bool:
    """Send ``forbidden()`` then ``control()`` until the control's payload arrives (the
    declarations propagate asynchronously); True when the forbidden payload arrived."""
    assert wait_for(lambda: (forbidden(), control(), inbox.has(b"control"))[2], 20.0)
    if not acl_on:  # without the ACL it arrives along with the control
        wait_for(lambda: inbox.has(b"forbidden"), 10.0)
    else:
        time.sleep(0.3)  # anything in flight behind the control lands (not a timing assert)
    return inbox.has(b"forbidden")


# ------------------------------------------------------------------ outsiders
def test_no_credentials_wrong_password_or_unknown_user_open_no_session(secrets, tmp_path):
    r = RouterProc(free_port(), secrets=secrets.root, fleet=FLEET)
    try:
        with pytest.raises(SessionError):
            _as(r, secrets, None)
        with pytest.raises(SessionError):
            _as(r, secrets, "agent-2", password="not-its-password")
        with pytest.raises(SessionError):
            _as(r, secrets, "intruder", password="anything")
        _as(r, secrets, "agent-2").close()  # the genuine credentials do open one
    finally:
        r.stop()
    # the control: an --insecure router lets the outsider in (so the refusal above is the
    # credentials' doing)
    r = RouterProc(free_port())
    try:
        _as(r, secrets, None).close()
    finally:
        r.stop()


# ------------------------------------------------------------------ agent 2 as an insider
def test_agent2s_command_for_agent3_never_reaches_the_world(fleet_router, secrets):
    router, acl_on = fleet_router
    inbox = _Inbox()
    with _as(router, secrets, "world") as world, _as(router, secrets, "agent-2") as a2:
        world.subscribe(keys.all_cmds(FLEET), inbox)
        forged = a2.publisher(keys.cmd(FLEET, 3))
        own = a2.publisher(keys.cmd(FLEET, 2))
        arrived = _judge(inbox, lambda: forged.put(b"forbidden"), lambda: own.put(b"control"),
                         acl_on)
    assert arrived is not acl_on


@pytest.mark.parametrize("topic", ["ugv/3/sensors", "world/truth", "ugv/*/cmd"])
def test_agent2s_subscription_to_another_topic_receives_nothing(fleet_router, secrets, topic):
    router, acl_on = fleet_router
    key = f"dfcoa/{FLEET}/{topic}"
    inbox = _Inbox()
    with _as(router, secrets, "world") as world, _as(router, secrets, "agent-3") as a3, \
            _as(router, secrets, "agent-2") as a2:
        a2.subscribe(key, inbox)
        a2.subscribe(keys.sensors(FLEET, 2), inbox)  # its own sensors: the control
        # the genuine publisher of that topic
        src = a3.publisher(keys.cmd(FLEET, 3)) if topic.endswith("cmd") else world.publisher(
            key)
        own = world.publisher(keys.sensors(FLEET, 2))
        arrived = _judge(inbox, lambda: src.put(b"forbidden"), lambda: own.put(b"control"),
                         acl_on)
    assert arrived is not acl_on


def test_agent2s_vl_state_is_not_delivered(fleet_router, secrets):
    router, acl_on = fleet_router
    inbox = _Inbox()
    with _as(router, secrets, "agent-1") as a1, _as(router, secrets, "leader") as leader, \
            _as(router, secrets, "agent-2") as a2:
        a1.subscribe(keys.vl_state(FLEET), inbox)
        forged = a2.publisher(keys.vl_state(FLEET))
        genuine = leader.publisher(keys.vl_state(FLEET))
        arrived = _judge(inbox, lambda: forged.put(b"forbidden"),
                         lambda: genuine.put(b"control"), acl_on)
    assert arrived is not acl_on


def test_agent2s_liveliness_token_as_agent3_is_refused(fleet_router, secrets):
    router, acl_on = fleet_router
    seen: set[tuple[str, str]] = set()
    with _as(router, secrets, "supervisor") as sup, _as(router, secrets, "agent-2") as a2:
        sup.watch_alive(lambda role, ident, up: up and seen.add((role, ident)))
        a2.declare_alive("agent", 3)
        a2.declare_alive("agent", 2)  # its own: the control
        assert wait_for(lambda: ("agent", "2") in seen, 20.0)
        if not acl_on:
            wait_for(lambda: ("agent", "3") in seen, 10.0)
        else:
            time.sleep(0.3)
        # and a later look (the history of tokens) agrees
        replies = sup.session.liveliness().get(keys.all_alive(FLEET), timeout=2.0)
        listed = {str(r.ok.key_expr) for r in replies if r.ok is not None}
    assert (("agent", "3") in seen) is not acl_on
    assert (keys.alive(FLEET, "agent", 3) in listed) is not acl_on
    assert keys.alive(FLEET, "agent", 2) in listed
