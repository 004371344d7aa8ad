"""The decentralisation invariant, asked of the router: every agent session of a live fleet has
exactly two data subscribers, the VL state and its own sensors (docs/design.md section 1).

The fleet's router serves its admin space read-only; a probe session of the test asks it which
session declared what (``tests/adminspace.py``). Each agent's session is found by the agent's
liveliness token, not by anything the agent says about itself.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from adminspace import AdminSpaceError, subscribers, token_owner, tokens
from netutil import RouterProc, ctrl_c_when, free_port, slow_scenario1, ticking, wait_for

from dfcoa_net.config import NetworkConfig
from dfcoa_net.net import keys
from dfcoa_net.net.session import FleetSession

FLEET = "decentral"


@pytest.mark.slow
def test_each_agent_session_subscribes_to_exactly_its_two_topics(tmp_path):
    router = RouterProc(free_port())
    run = tmp_path / "up"
    proc = None
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "up", "--agents", "4", "--scenario",
             str(slow_scenario1(tmp_path)), "--fleet", FLEET, "--connect", router.endpoint,
             "--insecure", "--out", str(run)], cwd=tmp_path, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        with FleetSession(NetworkConfig(connect=[router.endpoint], fleet=FLEET)) as probe:
            session = probe.session
            alive = {i: keys.alive(FLEET, "agent", i) for i in range(1, 5)}

            def asked(query):
                try:
                    return query()
                except AdminSpaceError:  # a query that timed out: ask again
                    return None

            # asked twice a second: a probe that queried the router's admin space every 20 ms
            # kept it from accepting the fleet's sessions for a minute (1 run in 4)
            assert wait_for(lambda: asked(lambda: all(token_owner(session, k)
                                                      for k in alive.values()))
                            or proc.poll() is not None, timeout_s=180, step_s=0.5)
            # a live fleet: the world ticks (until then, an agent also listens for the
            # world's mission digest, once: net/mission_check.py)
            assert wait_for(lambda: ticking(run) or proc.poll() is not None, timeout_s=180,
                            step_s=0.5)
            assert proc.poll() is None, proc.communicate(timeout=60)
            owners = {i: token_owner(session, k) for i, k in alive.items()}
            assert len(set(owners.values())) == 4  # four agent processes, four sessions
            subs = subscribers(session)
            toks = tokens(session)
            for i, zid in owners.items():
                assert subs[zid] == sorted([keys.vl_state(FLEET), keys.sensors(FLEET, i)]), i
                assert toks[zid] == [keys.alive(FLEET, "agent", i)], i
            # the world, by contrast, hears every command: the probe sees the difference
            world = token_owner(session, keys.alive(FLEET, "world", "0"))
            assert keys.all_cmds(FLEET) in subs[world]
        ctrl_c_when(proc, run / "scenario.toml", 0.0)
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        router.stop()
