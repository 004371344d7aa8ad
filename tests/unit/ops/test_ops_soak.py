"""A scenario made a soak: the patrol, the wall duration, the restart policy, the chaos."""

from __future__ import annotations

import pytest

from dfcoa_net.cli.soak import parse_duration
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.ops.faults import parse_fault
from dfcoa_net.ops.soak import FOREVER_KEEP_SEGMENTS, FOREVER_S, soak_scenario


def _sc(name="scenario1"):
    return load_scenario(resolve_scenario(name))[0]


def test_a_soak_patrols_the_bundled_cycle_for_the_wall_time_times_the_speed():
    sc = soak_scenario(_sc(), 1800.0, speed=2.0)
    assert sc.leader.loop and sc.leader.waypoints == _sc().leader.patrol
    assert sc.duration_s == 3600.0 and sc.n_ticks == 36_000
    assert sc.supervisor.restart == "on-failure" and sc.supervisor.restart_max >= 1000
    assert sc.faults == [] and sc.soak.keep_segments is None


def test_a_soak_without_an_end_keeps_a_bounded_number_of_segments():
    sc = soak_scenario(_sc(), None)
    assert sc.duration_s == FOREVER_S and sc.soak.keep_segments == FOREVER_KEEP_SEGMENTS


def test_chaos_adds_its_schedule_to_the_faults_asked_for():
    kill = parse_fault("kill:agent2@60s")
    sc = soak_scenario(_sc(), 3600.0, chaos=True, faults=[kill])
    assert sc.soak.chaos.enabled and sc.faults[0] == kill and len(sc.faults) > 2
    assert all(f.at_s >= sc.soak.chaos.first_at_s for f in sc.faults[1:])


def test_a_scenario_without_a_patrol_is_refused_by_name():
    sc = _sc().with_overrides(**{"leader.patrol": []})
    with pytest.raises(ValueError, match="has no patrol.*waypoints"):
        soak_scenario(sc, 60.0)


@pytest.mark.parametrize("text, seconds", [("90s", 90), ("30m", 1800), ("2h", 7200),
                                           ("1h30m", 5400), ("1.5m", 90)])
def test_durations(text, seconds):
    assert parse_duration(text) == seconds


@pytest.mark.parametrize("text", ["", "10", "5x", "h", "0s", "8d", "2w", "-5m"])
def test_bad_durations_say_what_is_expected(text):
    with pytest.raises(ValueError, match="--duration"):
        parse_duration(text)
