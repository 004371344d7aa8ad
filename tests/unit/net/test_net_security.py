"""The generated access control, the secrets directory and the certificates (no Zenoh)."""

from __future__ import annotations

import json
import stat

import pytest
from cryptography import x509

from dfcoa_net.net import certs, keys
from dfcoa_net.net.acl import Identity, access_control, fleet_identities, grants, identity_of
from dfcoa_net.net.secrets import FleetSecrets, SecretsError, redacted


def _policy(acl: dict, name: str) -> list[dict]:
    pol = next(p for p in acl["policies"] if p["id"] == name)
    return [r for r in acl["rules"] if r["id"] in pol["rules"]]


def _allowed(acl: dict, name: str, message: str, flow: str) -> set[str]:
    return {k for r in _policy(acl, name) if message in r["messages"] and flow in r["flows"]
            for k in r["key_exprs"]}


def test_an_agent_hears_the_vl_state_and_its_own_sensors_and_says_its_own_command():
    acl = access_control("f", fleet_identities(4))
    assert acl["default_permission"] == "deny" and acl["enabled"] is True
    # the VL state, its own sensors, and the world's mission digest (net/mission_check.py)
    assert _allowed(acl, "agent-3", "declare_subscriber", "ingress") == {
        keys.vl_state("f"), keys.sensors("f", 3), keys.scenario("f")}
    assert _allowed(acl, "agent-3", "put", "egress") == {
        keys.vl_state("f"), keys.sensors("f", 3), keys.scenario("f")}
    assert _allowed(acl, "agent-3", "put", "ingress") == {
        keys.cmd("f", 3), keys.status("f", 3), keys.telemetry("f", "agent3", "hdr"),
        keys.telemetry("f", "agent3", "seqs")}
    assert _allowed(acl, "agent-3", "liveliness_token", "ingress") == {
        keys.alive("f", "agent", 3)}
    assert _allowed(acl, "agent-3", "liveliness_token", "egress") == {
        keys.role_alive("f", "world"), keys.role_alive("f", "supervisor")}


def test_the_world_the_leader_and_the_recorder_get_their_roles_topics_only():
    acl = access_control("f", fleet_identities(2))
    assert _allowed(acl, "world", "put", "ingress") >= {
        keys.clock("f"), keys.truth("f"), keys.all_sensors("f"), keys.scenario("f")}
    assert _allowed(acl, "world", "declare_subscriber", "ingress") == {
        keys.vl_state("f"), keys.all_cmds("f")}
    assert keys.vl_state("f") in _allowed(acl, "leader", "put", "ingress")
    assert _allowed(acl, "leader", "declare_subscriber", "ingress") == {
        keys.clock("f"), keys.vl_state("f"), keys.scenario("f")}
    # the recorder hears everything and says only its own telemetry
    assert _allowed(acl, "recorder", "declare_subscriber", "ingress") == {keys.everything("f")}
    assert _allowed(acl, "recorder", "put", "ingress") == {
        keys.telemetry("f", "recorder", k) for k in keys.TELEMETRY}
    # nothing is ever allowed by a rule of "deny": the list only allows
    assert {r["permission"] for r in acl["rules"]} == {"allow"}


def test_every_identity_is_a_subject_and_a_router_is_matched_by_its_certificate_too():
    ids = fleet_identities(3, routers=["a", "b"])
    acl = access_control("f", ids)
    by_id = {s["id"]: s for s in acl["subjects"]}
    assert {p["id"] for p in acl["policies"]} == {i.name for i in ids}
    assert by_id["router-a-cert"] == {"id": "router-a-cert", "cert_common_names": ["router-a"]}
    assert by_id["agent-2-user"] == {"id": "agent-2-user", "usernames": ["agent-2"]}
    assert "intruder" not in json.dumps(acl["subjects"])


def test_identity_names_of_processes():
    assert identity_of("agent12") == "agent-12"
    assert identity_of("leader-standby") == "leader-standby"
    assert identity_of("world") == "world"
    with pytest.raises(ValueError):
        grants("f", Identity("x", "pilot"))
    with pytest.raises(ValueError):
        fleet_identities(0)


def test_secrets_are_owner_only_and_never_overwritten(tmp_path):
    s = FleetSecrets.create(tmp_path / "s", "f1", 2, routers={"a": ["10.0.0.1", "hosta"]})
    mode = lambda p: stat.S_IMODE(p.stat().st_mode)  # noqa: E731
    assert mode(s.root) == 0o700
    for p in [s.dictionary_file, s.root / "ca.key", s.root / "certs" / "router-a.key",
              *(s.root / "identities").iterdir()]:
        assert mode(p) == 0o600, p
    user, password = s.credentials("agent-2")
    assert user == "agent-2" and len(password) >= 24
    assert f"agent-2:{password}\n" in s.dictionary_file.read_text()
    # no secret in the files meant to be read
    for public in ("acl.json", "fleet.json", "ca.pem"):
        assert password not in (s.root / public).read_text()
    with pytest.raises(SecretsError, match="not empty"):
        FleetSecrets.create(s.root, "f1", 2)
    again = FleetSecrets.load(s.root)
    assert (again.fleet, again.n_agents, again.routers) == ("f1", 2, {"a": ["10.0.0.1",
                                                                          "hosta"]})


def test_a_router_certificate_is_signed_by_the_fleet_ca_and_names_its_hosts(tmp_path):
    s = FleetSecrets.create(tmp_path / "s", "f1", 1, routers={"a": ["10.0.0.1", "hosta"]})
    pem, _key = s.cert("router-a")
    cert = x509.load_pem_x509_certificate(pem.read_bytes())
    ca = x509.load_pem_x509_certificate(s.ca_file.read_bytes())
    cert.verify_directly_issued_by(ca)
    assert certs.common_name(pem.read_bytes()) == "router-a"
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {str(v) for v in san.get_values_for_type(x509.IPAddress)} == {"10.0.0.1"}
    assert san.get_values_for_type(x509.DNSName) == ["hosta"]
    assert s.cert("agent-1") is None  # clients dial their own host's router over tcp


def test_settings_of_a_client_and_a_router(tmp_path):
    s = FleetSecrets.create(tmp_path / "s", "f1", 1, routers={"a": ["127.0.0.1"]})
    client = s.settings("agent-1", "client", tls=False)
    assert client["transport/auth/usrpwd"]["user"] == "agent-1"
    assert "access_control" not in client
    router = s.settings("router-a", "router", tls=True)
    assert router["access_control"]["default_permission"] == "deny"
    assert router["transport/link/tls"]["enable_mtls"] is True
    assert router["transport/auth/usrpwd"]["dictionary_file"] == str(s.dictionary_file)
    with pytest.raises(SecretsError, match="certificate"):
        s.settings(None, "router", tls=True)
    with pytest.raises(SecretsError, match="no such identity"):
        s.settings("agent-9", "client", tls=False)
    shown = json.dumps(redacted({"transport": {"auth": {"usrpwd": router[
        "transport/auth/usrpwd"]}}}))
    assert router["transport/auth/usrpwd"]["password"] not in shown


def test_a_secrets_directory_for_another_fleet_is_refused(tmp_path):
    s = FleetSecrets.create(tmp_path / "s", "f1", 2)
    s.check("f1", 2)
    with pytest.raises(SecretsError, match="fleet 'f1'"):
        s.check("f2", 2)
    with pytest.raises(SecretsError, match="2 agents"):
        s.check("f1", 3)
    with pytest.raises(SecretsError, match="no fleet.json"):
        FleetSecrets.load(tmp_path / "nothing")
