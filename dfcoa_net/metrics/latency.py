"""Latencies recorded the way the field records them: HdrHistogram, per interval (design 12).

``LatencyBook`` holds one HdrHistogram (the ``hdrhistogram`` package) per metric for the
current interval; ``take`` hands back each non-empty one, encoded as HdrHistogram's
compressed base64 payload, and starts the next interval. Values are recorded in microseconds,
from 1 us to ``highest_ms`` (a value above is recorded as the highest: it still counts).

Which latencies (and where measured) is docs/design.md section 12: every one is taken against
the moment its tick was *due*, not when it actually ran, so a stall shows up as the latencies
it delayed (coordinated omission). Pure: no I/O, no Zenoh.
"""

from __future__ import annotations

import threading
from typing import NamedTuple

import numpy as np
from hdrh.histogram import HdrHistogram

SIGNIFICANT_DIGITS = 3
HIGHEST_MS = 60_000.0  # a minute: longer than any fault the soak injects

# the metrics a fleet records, with where: world (control_loop, tick, clock_lateness),
# agents (vl_receipt, compute)
METRICS = ("control_loop", "vl_receipt", "compute", "tick", "clock_lateness")


def new_histogram(highest_ms: float = HIGHEST_MS) -> HdrHistogram:
    return HdrHistogram(1, int(highest_ms * 1000), SIGNIFICANT_DIGITS)


def decode(payload: str) -> HdrHistogram:
    return HdrHistogram.decode(payload.encode() if isinstance(payload, str) else payload)


def percentiles_ms(h: HdrHistogram, pcts=(50.0, 90.0, 99.0, 99.9)) -> dict[str, float]:
    """``{"p50": ..., "max": ...}`` in milliseconds (empty histogram: {})."""
    if h.get_total_count() == 0:
        return {}
    out = {f"p{p:g}": h.get_value_at_percentile(p) / 1000.0 for p in pcts}
    out["max"] = h.get_max_value() / 1000.0
    out["count"] = int(h.get_total_count())
    return out


class Taken(NamedTuple):
    metric: str
    count: int
    p99_ms: float
    max_ms: float
    payload: str  # HdrHistogram's compressed base64 encoding


class LatencyBook:
    """One process's histograms of the current interval, thread-safe."""

    def __init__(self, highest_ms: float = HIGHEST_MS):
        self._highest_us = int(highest_ms * 1000)
        self._lock = threading.Lock()
        self._hists: dict[str, HdrHistogram] = {}

    def record_ms(self, metric: str, value_ms: float) -> None:
        if not np.isfinite(value_ms):
            return
        us = min(max(int(round(value_ms * 1000.0)), 1), self._highest_us)
        with self._lock:
            h = self._hists.get(metric)
            if h is None:
                h = self._hists[metric] = new_histogram(self._highest_us / 1000.0)
            h.record_value(us)

    def take(self) -> list[Taken]:
        """What every metric recorded this interval; the next interval starts empty (the
        same histograms, reset: no allocation per interval)."""
        out = []
        with self._lock:
            for m, h in sorted(self._hists.items()):
                if h.get_total_count():
                    out.append(Taken(m, int(h.get_total_count()),
                                     h.get_value_at_percentile(99.0) / 1000.0,
                                     h.get_max_value() / 1000.0, h.encode().decode()))
                    h.reset()
        return out
