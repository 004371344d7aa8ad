"""Where the recorder writes: the run's MCAP file and the disk it is on (docs/design.md section 9).

Writes until the disk is full, then stops: a reserve file keeps room for finishing the files,
free space is watched, and a write that fails for lack of space is the end of writing, not a
crash; ``close`` frees the reserve where needed and finishes the MCAP file. A soak's recording
is split (``rotate``): each segment is a whole MCAP file, readable alone, and the oldest ones
beyond ``keep`` are deleted (docs/design.md section 12).

With a ``FleetScene`` every message is also written in Foxglove's schemas (docs/design.md
section 9, "Foxglove"), at its simulated time; the files the run was started from go in as
attachments, so that the recording alone rebuilds the report.
"""

from __future__ import annotations

import errno
import logging
import queue
import shutil
import threading
import time
from pathlib import Path

from dfcoa_net.rundir.mcap_log import McapLog
from dfcoa_net.viz.scene import encode

FULL = (errno.ENOSPC, errno.EDQUOT)


class Sink:
    """The MCAP file and the disk it is on: writes until the disk is full, then stops."""

    def __init__(self, run_dir: Path, segment: Path, reserve_mb: float, scene=None,
                 attachments: dict[str, bytes] | None = None):
        self.lock = threading.Lock()
        self.run_dir, self.closed, self.full = run_dir, False, False
        self.reserve = run_dir / ".disk-reserve"
        self.reserve_bytes = int(reserve_mb * 1e6)
        with open(self.reserve, "wb") as fh:  # room to finish the files when the disk fills
            fh.write(b"\0" * self.reserve_bytes)
        self.log = McapLog(segment)
        self.segment, self.opened_at = segment, time.monotonic()
        self.metadata: dict[str, dict] = {}  # written into every segment
        self.scene = scene  # a viz.scene.FleetScene, or None: the wire messages only
        for name, data in (attachments or {}).items():
            self.log.attach(name, data)
        self._queue: queue.SimpleQueue | None = None
        if scene is not None:
            for topic, msg, t_ns in scene.start():
                self.log.write_encoded(topic, encode(msg), t_ns)
            # the writing, the scene's included, happens on a thread of its own: a Zenoh
            # callback that waits for it would hold up the publishers (reliable, blocking) and
            # with them the fleet's ticks (measured: on two loaded cores the lockstep run
            # missed deadlines while the callback drew and wrote)
            self._queue = queue.SimpleQueue()
            self._writer = threading.Thread(target=self._drain, name="mcap-writer",
                                            daemon=True)
            self._writer.start()

    def rotate(self, segment: Path, keep: list[Path] | None = None) -> None:
        """Finish the current segment and go on in ``segment``; delete ``keep``'s overflow
        (the caller passes the segments to delete)."""
        with self.lock:
            if self.closed or self.full:
                return
            try:
                self.log.close()
                self.log = McapLog(segment)
                for name, values in self.metadata.items():
                    self.log.metadata(name, values)
            except OSError as exc:
                if exc.errno not in FULL:
                    raise
                self.full = True
                return
            self.segment, self.opened_at = segment, time.monotonic()
        for old in keep or ():
            old.unlink(missing_ok=True)

    def size_bytes(self) -> int:
        try:
            return self.segment.stat().st_size
        except OSError:
            return 0

    def describe(self, name: str, values: dict) -> None:
        """Metadata written now and into every later segment."""
        self.metadata[name] = values
        with self.lock:
            self.log.metadata(name, values)

    def write(self, key: str, kind: str, payload: bytes, msg=None) -> None:
        """One wire message, at the simulated time of ``msg`` (its decoded form) where it has
        one (else the receive time), and what the scene makes of it; with a scene it is queued
        for the writer thread and this returns at once."""
        if self._queue is not None:
            if not (self.closed or self.full):
                self._queue.put((key, kind, payload, msg, time.time_ns()))
            return
        self._write(key, kind, payload, msg, time.time_ns())

    def _drain(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self._write(*item)
            except Exception:  # noqa: BLE001 - one message the scene cannot draw, not the file
                logging.getLogger("dfcoa.recorder").exception("could not write a message")

    def _write(self, key: str, kind: str, payload: bytes, msg, now_ns: int) -> None:
        with self.lock:
            if self.closed or self.full:
                return
            try:
                if self.scene is None or msg is None:
                    self.log.write(key, kind, payload, now_ns)
                    return
                t_ns = self.scene.log_time_ns(msg)
                self.log.write(key, kind, payload, self.scene.t_ns if t_ns is None else t_ns,
                               now_ns)
                for topic, fox, at_ns in [] if t_ns is None else self.scene.draw(kind, msg, t_ns):
                    self.log.write_encoded(topic, encode(fox), at_ns, now_ns)
            except OSError as exc:
                if exc.errno not in FULL:
                    raise
                self.full = True

    def low_on_space(self) -> bool:
        """Free space below the reserve: stop before a write fails."""
        try:
            if shutil.disk_usage(self.run_dir).free < self.reserve_bytes // 2:
                with self.lock:
                    self.full = True
        except OSError:
            pass
        return self.full

    def close(self, metadata: dict) -> None:
        if self._queue is not None:  # everything queued reaches the file first
            self._queue.put(None)
            self._writer.join(timeout=300)
        with self.lock:
            self.closed = True
            if self.full:
                self.reserve.unlink(missing_ok=True)
            try:
                self.log.metadata("dfcoa.recorder", metadata)
            finally:
                self.log.close()
        self.reserve.unlink(missing_ok=True)
