"""Malformed and hostile bytes on every topic of a live fleet: everyone survives, nothing moves
because of them (the lockstep figures still equal the reference run), the drops are counted."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest
from netutil import RouterProc, free_port, run_cli, wait_for

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys, messages
from dfcoa_net.net.session import FleetSession, SessionError
from dfcoa_net.state import Clock, Command, SensorFrame, TruthFrame, VLState

FLEET = "hostile"


def _payloads(rng: np.random.Generator) -> list[bytes]:
    """One of each kind of garbage, for any topic."""
    good_cmd = messages.encode(Command(1, 1, 0, 0.5, 0.1, 0.001))
    return [
        rng.bytes(int(rng.integers(0, 300))),  # random
        good_cmd[: len(good_cmd) // 2],  # truncated
        b"\xdb\xff\xff\xff\xff" + b"x" * 16,  # str32 claiming 4 GiB
        b"\xc6\xff\xff\xff\xf0" + b"\x00" * 16,  # bin32 claiming 4 GiB
        b"\xdd\xff\xff\xff\xff",  # array32 claiming 4 G items
        messages.encode(Command(1, 1, 0, float("nan"), 0.0, 0.0)),  # NaN
        messages.encode(Command(1, 1, 0, float("inf"), 0.0, 0.0)),  # Inf
        msgpack.packb({"v": 1, "k": "cmd", "agent_id": "one", "tick": 1, "seq": 0,
                       "v_mps": "fast", "w_radps": None, "compute_s": 0.0}),  # wrong types
        messages.encode(Command(99, 1, 0, 0.5, 0.0, 0.0)),  # unknown id
        msgpack.packb({"v": 99, "k": "cmd"}),  # unknown version
    ]


def _old_tick_messages() -> dict[str, bytes]:
    """Well-formed messages of tick 1, sent once the run is far past it."""
    z3 = np.zeros(3)
    return {
        keys.vl_state(FLEET): messages.encode(
            VLState(1, 0.1, np.array([1.0, 1.0, 0.0]), np.array([0.3, 0.0]), False, 0.0)),
        keys.cmd(FLEET, 2): messages.encode(Command(2, 1, 0, 0.6, 1.0, 0.0)),
        keys.sensors(FLEET, 3): messages.encode(SensorFrame(
            3, 1, 0.1, -np.pi, np.pi / 180, np.full(360, 1.0, np.float32), z3, np.zeros(2))),
        keys.truth(FLEET): messages.encode(TruthFrame(
            1, 0.1, np.zeros((4, 3)), np.zeros((4, 2)), np.ones(4, bool), [])),
        keys.clock(FLEET): messages.encode(Clock(1, 0.1)),
    }


def _implausible_messages(now: int) -> dict[str, bytes]:
    """Well-formed messages whose ticks or sequence numbers no genuine sender can have: one
    accepted far-future tick would lock the genuine stream out for the rest of the run."""
    far = 10**12
    return {
        keys.vl_state(FLEET): messages.encode(
            VLState(far, 0.1, np.array([1.0, 1.0, 0.0]), np.array([0.3, 0.0]), False, 0.0)),
        keys.sensors(FLEET, 3): messages.encode(SensorFrame(
            3, far, 0.1, -np.pi, np.pi / 180, np.full(360, 1.0, np.float32), np.zeros(3),
            np.zeros(2))),
        keys.clock(FLEET): messages.encode(Clock(now + 300, 0.1)),
        # the current tick, with a sequence number that would always win
        keys.cmd(FLEET, 2): messages.encode(Command(2, now, 2**62, 0.6, 1.0, 0.0)),
    }


def _secured_router(tmp_path, n_agents: int = 4):
    """A router with the fleet's secrets (dfcoa-net secrets init), and the directory."""
    secrets = tmp_path / "secrets"
    made = run_cli("secrets", "init", str(secrets), "--agents", str(n_agents), "--fleet", FLEET,
                   cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    return RouterProc(free_port(), secrets=secrets, fleet=FLEET), secrets


@pytest.mark.slow
@pytest.mark.parametrize("who", ["outsider", "agent2"])
def test_garbage_on_every_topic_changes_nothing(tmp_path, who):
    """``outsider``: an --insecure fleet, the hostile session has no credentials (today's
    defence: decoding, limits, the freshness gate). ``agent2``: a secured fleet; an outsider
    opens no session at all, and a session holding agent 2's genuine credentials sends the
    same garbage on every topic, those of its grant (its command, status, telemetry and token)
    reaching the world and the recorder, the rest stopped by the router."""
    if who == "outsider":
        router, secrets = RouterProc(free_port()), None
        security = ["--insecure"]
        hostile = NetworkConfig(connect=[router.endpoint], fleet=FLEET)
    else:
        router, secrets = _secured_router(tmp_path)
        security = ["--secrets", str(secrets)]
        hostile = NetworkConfig(connect=[router.endpoint], fleet=FLEET, secrets=secrets,
                                identity="agent-2")
    topics = [keys.clock(FLEET), keys.truth(FLEET), keys.vl_state(FLEET), keys.vl_plan(FLEET),
              *(f(FLEET, i) for i in (1, 2, 3, 4, 99) for f in (keys.sensors, keys.cmd,
                                                                 keys.status)),
              keys.telemetry(FLEET, "agent2", "hdr"), keys.telemetry(FLEET, "agent2", "seqs")]
    sent = 0
    try:
        up = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "up", "--agents", "4", "--scenario",
             "scenario1", "--fleet", FLEET, "--connect", router.endpoint, *security, "--out",
             str(tmp_path / "up")], cwd=tmp_path, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        try:
            if secrets is not None:  # no credentials: no session with the fleet's router
                with pytest.raises(SessionError):
                    FleetSession(NetworkConfig(connect=[router.endpoint], fleet=FLEET))
            ticks: list[int] = []
            with FleetSession(hostile) as fs:
                # agent 2 may not hear the clock: it follows the ticks of the VL state
                heard = "clock" if secrets is None else "vl_state"

                def on_tick(_key: str, payload: bytes) -> None:
                    try:  # our own garbage comes back on this topic too
                        ticks.append(messages.decode(heard, payload).tick)
                    except messages.DecodeError:
                        pass

                fs.subscribe(getattr(keys, heard)(FLEET), on_tick)
                assert wait_for(lambda: bool(ticks) and ticks[-1] >= 50, timeout_s=300)
                pubs = {t: fs.publisher(t) for t in topics}
                rng = np.random.default_rng(0)
                old = _old_tick_messages()
                fs.declare_alive("agent", 3)  # a duplicate token of a live agent
                fs.declare_alive("agent", 2)  # and of its own identity's agent
                for _round in range(15):
                    if up.poll() is not None:
                        break
                    for pub in pubs.values():
                        for payload in _payloads(rng):
                            pub.put(payload)
                            sent += 1
                    for t, payload in (*old.items(), *_implausible_messages(ticks[-1]).items()):
                        pubs[t].put(payload)
                        sent += 1
                    time.sleep(0.2)
            out, err = up.communicate(timeout=900)
        finally:
            if up.poll() is None:
                up.kill()
                up.wait(timeout=30)
    finally:
        router.stop()
    assert up.returncode == 0, out[-3000:] + err[-2000:]
    assert sent > 1000
    ref = run_cli("simulate", "scenario1", "--out", str(tmp_path / "sim"), "--no-plots",
                  cwd=tmp_path)
    assert ref.returncode == 0
    got = json.loads((tmp_path / "up" / "metrics.json").read_text())
    want = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    for key in ("fce_rms_m", "fse_rms_m", "vce_rms", "min_inter_vehicle_m", "loc_rms_m",
                "collisions", "ticks", "time_to_goal_s"):
        assert got[key] == pytest.approx(want[key], abs=1e-9), key
    assert got["invalid_messages"] > 0  # the recorder's own count, in metrics.json
    assert ("--insecure" in (tmp_path / "up" / "report.md").read_text()) is (secrets is None)
    if secrets is not None:  # no password of the fleet in anything the run wrote
        passwords = [json.loads(f.read_text())["password"]
                     for f in (secrets / "identities").iterdir()]
        written = [p for p in (tmp_path / "up").rglob("*") if p.is_file()]
        assert written and not any(pw.encode() in p.read_bytes() for p in written
                                   for pw in passwords)
    rebuilt = run_cli("report", str(tmp_path / "up"), cwd=tmp_path)
    assert rebuilt.returncode == 0, rebuilt.stderr[-2000:]
    assert ("--insecure" in (tmp_path / "up" / "report.md").read_text()) is (secrets is None)
    logs = tmp_path / "up" / "logs"
    # each process's own count: nothing else in the system holds it (the recorder's is in
    # metrics.json above). Agent 2's identity reaches only the world (its command) and the
    # recorder: the others never see its garbage.
    reached = ("world", "recorder") if secrets is not None else (
        "world", "leader", "agent1", "agent2", "agent3", "agent4", "recorder")
    for name in ("world", "leader", "agent1", "agent2", "agent3", "agent4", "recorder"):
        counts = re.findall(r" dropped (\d+) invalid messages", (logs / f"{name}.log").read_text())
        dropped = int(counts[-1]) if counts else 0
        assert (dropped > 0) is (name in reached), (name, dropped)
