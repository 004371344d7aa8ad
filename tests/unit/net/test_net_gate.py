"""The receiver's gate: tick freshness per source and counted, rate-limited drops."""

from dfcoa_net.net.gate import DropCounter, Freshness
from dfcoa_net.net.validate import DecodeError


def test_freshness_rejects_old_and_repeated_ticks():
    f = Freshness()
    assert f.accept("vl", 5) and f.accept("vl", 6)
    assert not f.accept("vl", 6) and not f.accept("vl", 2)
    assert f.accept("other", 1)  # per source
    assert f.rejected == {"duplicate": 1, "old": 1}
    assert f.last("vl") == (6, -1)


def test_freshness_orders_on_tick_then_seq_and_limits_the_future():
    f = Freshness()
    assert f.accept(1, 10, 100)
    assert not f.accept(1, 10, 100) and not f.accept(1, 9, 101)
    assert f.accept(1, 11, 0)  # a restarted agent (seq from 0) is heard on a newer tick
    assert not f.accept(1, 2**62, 1, horizon=12)  # a forged future tick is not adopted...
    assert f.accept(1, 12, 1, horizon=12)  # ... so the real next one still gets in
    f.reset(1)
    assert f.accept(1, 3, 0) and f.rejected["future"] == 1


def test_drop_counter_counts_and_rate_limits_logging():
    now = [100.0]
    d = DropCounter(interval_s=5.0, clock=lambda: now[0])
    err = DecodeError("cmd", "range")
    assert d.count(err)  # the first drop of a key is logged
    assert not d.count(err) and not d.count(err)
    assert d.record("sensors", "msgpack")  # another key has its own budget
    now[0] += 4.9
    assert not d.count(err)
    now[0] += 0.2
    assert d.count(err)
    assert d.counts[("cmd", "range")] == 5 and d.total == 6
    assert d.take_since_log("cmd", "range") == 5 and d.take_since_log("cmd", "range") == 0


def test_freshness_refuses_an_implausible_sequence_jump():
    f = Freshness()
    assert not f.accept(1, 5, 2**62, seq_slack=2)  # a first command cannot be that far ahead
    assert f.accept(1, 5, 5, seq_slack=2) and f.accept(1, 6, 6, seq_slack=2)
    assert f.accept(1, 6, 7, seq_slack=2)  # a stop command: same tick, the next seq
    assert not f.accept(1, 6, 2**62, seq_slack=2)  # the forged "always newer" command
    assert f.accept(1, 9, 12, seq_slack=2)  # three ticks on: at most 3 + 2 more
    assert f.accept(1, 40, 0, seq_slack=2)  # a restarted agent counts from 0 again
    assert f.rejected["seq"] == 2


def test_a_horizon_refuses_a_jump_but_follows_a_stream_that_jumped():
    from dfcoa_net.net.gate import Horizon

    h = Horizon(5, resync=3)
    assert h.allows(3, None) and h.allows(8, 3) and not h.allows(9, 3)
    assert not h.allows(10**12, 8)  # a forged far-future tick ...
    assert not h.allows(10**12 + 1, 8)  # ... and its echo: still two, not a run of three
    assert not h.allows(40, 8) and not h.allows(41, 8)  # after an outage, the genuine stream
    assert h.allows(42, 8)  # third in a row: the stream's new present
    assert not h.allows(90, 42) and not h.allows(200, 42) and not h.allows(300, 42)
