"""HdrHistogram per interval: what a process records and hands on."""

from __future__ import annotations

import math

from dfcoa_net.metrics.latency import LatencyBook, decode, percentiles_ms


def test_take_encodes_each_metric_and_starts_the_next_interval_empty():
    book = LatencyBook()
    for v in range(1, 1001):  # 0.01 .. 10 ms
        book.record_ms("control_loop", v / 100.0)
    book.record_ms("tick", 2.5)
    book.record_ms("tick", math.nan)  # no answer: not a latency
    taken = {t.metric: (t.count, t.payload) for t in book.take()}
    assert taken.keys() == {"control_loop", "tick"}
    n, payload = taken["control_loop"]
    p = percentiles_ms(decode(payload))
    assert n == 1000 and p["count"] == 1000
    assert abs(p["p50"] - 5.0) < 0.01 and abs(p["p99"] - 9.9) < 0.01 and abs(p["max"] - 10.0) < 0.01
    assert taken["tick"][0] == 1
    assert book.take() == []


def test_values_beyond_the_range_still_count():
    book = LatencyBook(highest_ms=100.0)
    book.record_ms("x", 1e9)
    book.record_ms("x", 0.0)
    ((_, n, p99_ms, max_ms, payload),) = book.take()
    h = decode(payload)
    assert max_ms == h.get_max_value() / 1000.0 and p99_ms <= max_ms
    assert n == 2 and h.get_max_value() / 1000.0 >= 99.9 and h.get_min_value() >= 1
