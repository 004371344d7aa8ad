"""The agent's pairing of sensor frames with VL states (lockstep and realtime)."""

from __future__ import annotations

from types import SimpleNamespace as NS

from dfcoa_net.agents.pairing import Pairing


def vl(t):
    return NS(tick=t)


def frame(t):
    return NS(tick=t)


def test_lockstep_waits_for_the_same_tick_in_either_order():
    p = Pairing(lockstep=True)
    assert p.add_sensors(frame(0)) == []  # VL(0) not here yet
    out = p.add_vl(vl(0))
    assert [(f.tick, v.tick) for f, v in out] == [(0, 0)]
    assert p.add_vl(vl(1)) == []
    assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(1))] == [(1, 1)]


def test_replayed_or_old_messages_are_refused():
    p = Pairing(lockstep=True)
    p.add_vl(vl(0))
    p.add_sensors(frame(0))
    assert p.add_sensors(frame(0)) is None  # already answered
    assert p.add_vl(vl(0)) is None  # the first VL(0) won
    p.add_vl(vl(5))
    assert p.add_sensors(frame(3)) == []  # newer than answered, waits for VL(3)
    assert p.add_sensors(frame(2)) is None  # older than the pending frame
    assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(5))] == [(5, 5)]
    assert p.add_sensors(frame(3)) is None  # older than the answered one


def test_realtime_uses_the_newest_vl():
    p = Pairing(lockstep=False)
    out = p.add_sensors(frame(0))  # no VL yet: answered at once (the agent brakes: no_leader)
    assert len(out) == 1 and out[0][0].tick == 0 and out[0][1] is None
    p = Pairing(lockstep=False)
    p.add_sensors(frame(6))
    p.add_vl(vl(3))
    p.add_vl(vl(7))
    out = p.add_sensors(frame(8))
    assert [(f.tick, v.tick) for f, v in out] == [(8, 7)]


def test_realtime_refuses_a_vl_state_older_than_the_newest():
    p = Pairing(lockstep=False)
    p.add_sensors(frame(6))
    p.add_vl(vl(7))
    assert p.add_vl(vl(5)) is None and p.add_vl(vl(7)) is None  # the one freshness rule
    assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(8))] == [(8, 7)]


def test_a_far_future_message_is_refused_and_locks_nothing_out():
    p = Pairing(lockstep=True, horizon=5, n_ticks=900)
    assert p.add_vl(vl(10**12)) is None  # no VL is that far ahead of any frame
    assert p.add_vl(vl(0)) == [] and p.add_vl(vl(1)) == []
    assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(0))] == [(0, 0)]
    assert p.add_sensors(frame(10**12)) is None  # nor a frame that far ahead of the last
    assert p.add_sensors(frame(900)) is None  # nor past the mission's last tick
    assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(1))] == [(1, 1)]
    assert p.add_vl(vl(7)) is None  # 6 ahead of the newest frame, horizon 5
    assert p.add_vl(vl(6)) == []


def test_a_restarted_agent_starts_from_its_first_frame_whatever_its_tick():
    p = Pairing(lockstep=False, horizon=5, n_ticks=900)
    assert p.add_vl(vl(300)) is None  # before any frame: only the start of a mission
    out = p.add_sensors(frame(300))  # the world's stream starts the pair
    assert [(f.tick, v) for f, v in out] == [(300, None)]
    assert p.add_vl(vl(301)) == []
    assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(301))] == [(301, 301)]


def test_frames_go_on_while_the_leader_is_silent():
    p = Pairing(lockstep=False, horizon=5, n_ticks=900)
    p.add_sensors(frame(0))
    p.add_vl(vl(1))
    for k in range(2, 40):  # the leader is cut off: every frame is still answered (no_leader)
        assert [(f.tick, v.tick) for f, v in p.add_sensors(frame(k))] == [(k, 1)]
