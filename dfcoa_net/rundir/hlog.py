"""``latency.hlog``: HdrHistogram's interval log, the format its own tools read (design 12).

One line per histogram and interval, in the log format version 1.3 of HdrHistogram (the Java
original; the ``hdrhistogram`` package reads it back, tags included)::

    #[Histogram log format version 1.3]
    #[StartTime: 1765791234.000 (seconds since epoch)]
    #[BaseTime: 1765791234.000 (seconds since epoch)]
    "StartTimestamp","Interval_Length","Interval_Max","Interval_Compressed_Histogram"
    Tag=control_loop.world,0.000,10.000,14.335,HISTFAAAA...

Timestamps are seconds after the base time (the soak's start), values are recorded in
microseconds and the interval's max is written in milliseconds. The tag names the metric and
the process that measured it. Lines are appended and flushed as they come, so a soak cut
short keeps every interval it closed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hdrh.histogram import HdrHistogram
from hdrh.log import HistogramLogReader

from dfcoa_net.metrics.latency import new_histogram


class HlogWriter:
    def __init__(self, path: Path, base_s: float):
        """Append to ``path`` (a restarted recorder keeps the base time already written)."""
        self.path, self.base_s = path, float(base_s)
        fresh = not path.exists() or path.stat().st_size == 0
        if not fresh:
            with open(path, encoding="utf-8") as fh:
                for line in fh:
                    if line.startswith("#[BaseTime:"):
                        self.base_s = float(line.split()[1])
                        break
        self._fh = open(path, "a", encoding="utf-8")  # noqa: SIM115 - held for the run
        if fresh:
            self._fh.write("#[Histogram log format version 1.3]\n"
                           f"#[StartTime: {self.base_s:.3f} (seconds since epoch)]\n"
                           f"#[BaseTime: {self.base_s:.3f} (seconds since epoch)]\n"
                           "#[values in microseconds; Interval_Max in milliseconds]\n"
                           '"StartTimestamp","Interval_Length","Interval_Max",'
                           '"Interval_Compressed_Histogram"\n')
            self._fh.flush()

    def write(self, tag: str, start_s: float, end_s: float, max_ms: float,
              payload: str) -> None:
        self._fh.write(f"Tag={tag},{start_s - self.base_s:.3f},{end_s - start_s:.3f},"
                       f"{max_ms:.3f},{payload}\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


@dataclass(frozen=True)
class Interval:
    tag: str
    start_s: float  # Unix time
    end_s: float
    histogram: HdrHistogram

    @property
    def metric(self) -> str:
        return self.tag.split(".", 1)[0]

    @property
    def source(self) -> str:
        return self.tag.split(".", 1)[1] if "." in self.tag else ""


def read_hlog(path: Path) -> list[Interval]:
    """Every interval of the log, read with the ``hdrhistogram`` package's own reader."""
    reader = HistogramLogReader(str(path), new_histogram())
    out = []
    try:
        while (h := reader.get_next_interval_histogram()) is not None:
            out.append(Interval(h.get_tag() or "", h.get_start_time_stamp() / 1000.0,
                                h.get_end_time_stamp() / 1000.0, h))
    finally:
        reader.close()
    return out
