"""Fault windows from the event timeline: where a soak's criteria do not apply."""

from __future__ import annotations

import math

from dfcoa_net.metrics.windows import fault_windows, overlaps


def ev(t, source, what, target, phase):
    return {"t_s": t, "wall_s": 1000.0 + t, "source": source, "what": what, "target": target,
            "phase": phase}


def test_a_freeze_lasts_to_its_end_or_to_its_targets_return_plus_recovery():
    events = [ev(10, "supervisor", "freeze", "agent1", "start"),
              ev(11.5, "world", "presence", "agent1", "down"),
              ev(15, "supervisor", "freeze", "agent1", "end"),
              ev(17, "world", "presence", "agent1", "up")]
    assert fault_windows(events, 5.0) == [(10.0, 22.0, "freeze:agent1")]
    assert fault_windows(events, 5.0, clock="wall_s") == [(1010.0, 1022.0, "freeze:agent1")]


def test_a_kill_lasts_until_the_target_is_back_and_forever_if_it_never_is():
    back = [ev(30, "supervisor", "kill", "agent2", "start"),
            ev(30.1, "world", "presence", "agent2", "down"),
            ev(33, "world", "presence", "agent2", "up")]
    assert fault_windows(back, 10.0) == [(30.0, 43.0, "kill:agent2")]
    gone = back[:2]
    ((a, b, _),) = fault_windows(gone, 10.0)
    assert a == 30.0 and math.isinf(b)


def test_a_delay_without_presence_changes_is_its_window_plus_recovery():
    events = [ev(5, "supervisor", "delay", "agent3", "start"),
              ev(25, "supervisor", "delay", "agent3", "end")]
    w = fault_windows(events, 3.0)
    assert w == [(5.0, 28.0, "delay:agent3")]
    assert overlaps(27.9, 27.9, w) and not overlaps(28.1, 28.1, w)
    assert overlaps(0.0, 5.0, w) and not overlaps(28.5, 40.0, w)


def test_world_events_alone_open_no_window():
    assert fault_windows([ev(3, "world", "presence", "agent1", "down")], 1.0) == []
