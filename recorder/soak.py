"""What a soak's recorder writes besides the MCAP segments (docs/design.md section 12).

Appended and flushed line by line as the messages come, so that a soak cut short (Ctrl-C, a
crash, a full disk) keeps everything up to its last line, and bounded in memory whatever the
length of the soak:

- ``latency.hlog``: every process's latency histograms, one tagged line per interval;
- ``messages.csv``: what every receiver counted of the sequence numbers, per interval, topic
  and publisher;
- ``events.csv``: every event (faults, presence, takeovers);
- ``laps.csv``: each lap's figures (``metrics.laps.LapMeter``) as the lap closes.

``SoakFiles.segment_due`` says when the recording goes on in a new segment and which old ones
the ``keep_segments`` cap deletes.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from dfcoa_net.config import Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.metrics.laps import LAP_FIELDS, LapMeter
from dfcoa_net.rundir.files import AppendCsv
from dfcoa_net.rundir.hlog import HlogWriter

EVENT_FIELDS = ("wall_s", "t_s", "tick", "source", "what", "target", "phase", "text")
MESSAGE_FIELDS = ("receiver", "start_s", "end_s", "topic", "publisher", "reliable", "received",
                  "gaps", "duplicates", "reordered")


def segment_path(run_dir: Path, index: int) -> Path:
    return run_dir / f"run-{index:04d}.mcap"


def soak_segments(run_dir: Path) -> list[Path]:
    """The soak's MCAP segments still on disk, oldest first."""
    return sorted(run_dir.glob("run-[0-9][0-9][0-9][0-9].mcap"))


class SoakFiles:
    """The soak directory's line files; ``on(kind, msg)`` from any thread."""

    def __init__(self, run_dir: Path, scenario: Scenario, grid: OccupancyGrid, offsets, plan):
        self.run_dir, self.cfg = run_dir, scenario.soak
        self.lock = threading.Lock()
        iv = self.cfg.interval_s
        self.hlog = HlogWriter(run_dir / "latency.hlog", (time.time() // iv) * iv)
        self.events = AppendCsv(run_dir / "events.csv", EVENT_FIELDS)
        self.messages = AppendCsv(run_dir / "messages.csv", MESSAGE_FIELDS)
        self.laps = AppendCsv(run_dir / "laps.csv", LAP_FIELDS)
        self.meter = LapMeter(scenario, grid, offsets, plan)
        self.laps_closed = 0

    def on(self, kind: str, msg) -> None:
        with self.lock:
            if kind == "hdr":
                self.hlog.write(f"{msg.metric}.{msg.source}", msg.start_s, msg.end_s,
                                msg.max_ms, msg.histogram)
            elif kind == "seqs":
                for row in msg.rows:
                    self.messages.row({"receiver": msg.source, "start_s": f"{msg.start_s:.3f}",
                                       "end_s": f"{msg.end_s:.3f}",
                                       **dict(zip(MESSAGE_FIELDS[3:], row, strict=True))})
            elif kind in ("truth", "vl_state", "status", "event"):
                if kind == "event":
                    self.events.row(dict(vars(msg)))
                self.meter.add(kind, msg)
                self._laps(self.meter.take())

    def _laps(self, rows: list[dict]) -> None:
        for row in rows:
            self.laps.row(row)
            self.laps_closed += 1

    def segment_due(self, opened_at: float, size_bytes: int) -> bool:
        return (time.monotonic() - opened_at >= self.cfg.segment_s
                or size_bytes >= self.cfg.segment_mb * 1e6)

    def next_segment(self) -> tuple[Path, list[Path]]:
        """The next segment's path and the old segments the cap lets go."""
        have = soak_segments(self.run_dir)
        index = int(have[-1].stem.split("-")[1]) + 1 if have else 0
        keep = self.cfg.keep_segments
        drop = have[:max(len(have) + 1 - keep, 0)] if keep is not None else []
        return segment_path(self.run_dir, index), drop

    def close(self) -> None:
        with self.lock:
            self._laps(self.meter.finish())
            for f in (self.hlog, self.events, self.messages, self.laps):
                f.close()
