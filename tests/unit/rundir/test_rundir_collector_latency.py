"""metrics.json's loop latency comes from the world's histograms, each interval counted once."""

from __future__ import annotations

from dfcoa_net.metrics.latency import LatencyBook, decode, percentiles_ms
from dfcoa_net.rundir.collector import Collector
from dfcoa_net.state import LatencyInterval


def _interval(start: float, values, metric="control_loop", source="world"):
    book = LatencyBook()
    for v in values:
        book.record_ms(metric, v)
    (t,) = book.take()
    return LatencyInterval(source, metric, start, start + 10, t.count, t.p99_ms, t.max_ms,
                           t.payload)


def test_control_loop_intervals_add_up_and_a_repeat_adds_nothing():
    col = Collector(4, 100)
    assert col.add("hdr", _interval(0.0, [1.0] * 90)) is None
    assert col.add("hdr", _interval(10.0, [50.0] * 10)) is None
    assert col.add("hdr", _interval(10.0, [50.0] * 10)) == "repeat"  # a replayed interval
    assert col.add("hdr", _interval(20.0, [900.0], metric="compute", source="agent1")) is None
    p = percentiles_ms(col.loop_latency)
    assert p["count"] == 100 and abs(p["p50"] - 1.0) < 0.01 and abs(p["max"] - 50.0) < 0.1
    assert abs(percentiles_ms(decode(col.loop_latency.encode()))["p99"] - 50.0) < 0.1
