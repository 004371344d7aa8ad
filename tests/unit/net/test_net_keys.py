"""Key expressions: the layout of docs/design.md section 2, and names that cannot break it."""

from __future__ import annotations

import pytest

from dfcoa_net.net import keys


def test_layout():
    assert keys.clock("default") == "dfcoa/default/world/clock"
    assert keys.truth("default") == "dfcoa/default/world/truth"
    assert keys.vl_state("f1") == "dfcoa/f1/vl/state"
    assert keys.vl_plan("f1") == "dfcoa/f1/vl/plan"
    assert keys.sensors("f1", 3) == "dfcoa/f1/ugv/3/sensors"
    assert keys.cmd("f1", 3) == "dfcoa/f1/ugv/3/cmd"
    assert keys.status("f1", 12) == "dfcoa/f1/ugv/12/status"
    assert keys.all_cmds("f1") == "dfcoa/f1/ugv/*/cmd"
    assert keys.alive("f1", "agent", 4) == "dfcoa/f1/alive/agent/4"
    assert keys.all_alive("f1") == "dfcoa/f1/alive/**"
    assert keys.everything("f1") == "dfcoa/f1/**"


def test_parsers_round_trip_and_refuse_strangers():
    assert keys.parse_agent_id(keys.cmd("f", 9), "f") == 9
    assert keys.parse_agent_id(keys.cmd("f", 9), "g") is None
    assert keys.parse_agent_id("dfcoa/f/ugv/x/cmd", "f") is None
    assert keys.parse_agent_id("dfcoa/f/ugv/0/cmd", "f") is None
    assert keys.parse_alive(keys.alive("f", "leader", "standby"), "f") == ("leader", "standby")
    assert keys.parse_alive("dfcoa/f/alive/ghost/1", "f") is None


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "a b", "$x", "x" * 65])
def test_bad_fleet_names(bad):
    with pytest.raises(keys.KeyExprError):
        keys.clock(bad)


@pytest.mark.parametrize("bad", [0, -1, True, 2.0, "3"])
def test_bad_agent_ids(bad):
    with pytest.raises(keys.KeyExprError):
        keys.sensors("f", bad)


def test_bad_roles_and_ids():
    with pytest.raises(keys.KeyExprError):
        keys.alive("f", "wizard")
    with pytest.raises(keys.KeyExprError):
        keys.alive("f", "agent", "a/b")
