"""Per-publisher sequence numbers and their accounting at every receiver (docs/design.md 12).

Every publisher of a process stamps each message with a Zenoh attachment (``stamp``): its own
counter (1, 2, 3, ...), whether it delivers reliably, and its name ``role-ident-pid`` (so a
restarted process is a new publisher whose counter starts over, not a jump back). Every
subscription reads the stamp back into the process's ``SeqBook``, which counts per topic and
publisher: messages received, numbers skipped (``gaps``), numbers seen twice (``duplicates``)
and numbers that came after a later one (``reordered``, each of which had been counted as a
gap: ``lost = gaps - reordered``). On a reliable topic, outside a fault, ``lost`` must be 0.

Pure: the session calls ``stamp`` and ``SeqBook.observe``; the shell publishes
``SeqBook.take`` every telemetry interval (``state.SeqCounts``).
"""

from __future__ import annotations

import struct
import threading
from dataclasses import dataclass

_HEAD = struct.Struct("<QB")  # counter, flags (bit 0: reliable)
_MAX_NAME = 32
_MAX_HOLES = 4096  # numbers remembered as missing per publisher (a later arrival: reordered)


def stamp(seq: int, reliable: bool, publisher: str) -> bytes:
    """The attachment of a publisher's ``seq``-th message."""
    return _HEAD.pack(seq, 1 if reliable else 0) + publisher.encode()[:_MAX_NAME]


def read(attachment: bytes) -> tuple[int, bool, str] | None:
    """(seq, reliable, publisher) of an attachment; None when it is not a stamp."""
    if not _HEAD.size < len(attachment) <= _HEAD.size + _MAX_NAME:
        return None
    seq, flags = _HEAD.unpack_from(attachment)
    try:
        name = attachment[_HEAD.size:].decode()
    except UnicodeDecodeError:
        return None
    if flags > 1 or not name.replace("-", "").replace("_", "").isalnum():
        return None
    return seq, bool(flags), name


@dataclass
class _Stream:
    reliable: bool
    last: int = 0  # the highest number seen
    received: int = 0
    gaps: int = 0
    duplicates: int = 0
    reordered: int = 0
    holes: set | None = None

    def observe(self, seq: int) -> None:
        self.received += 1
        if self.last == 0 or seq == self.last + 1:  # the first one seen is the baseline
            self.last = seq
            return
        if seq > self.last:
            skipped = seq - self.last - 1
            self.gaps += skipped
            if skipped <= _MAX_HOLES:
                holes = self.holes if self.holes is not None else set()
                holes.update(range(self.last + 1, seq))
                while len(holes) > _MAX_HOLES:
                    holes.remove(min(holes))
                self.holes = holes
            self.last = seq
        elif self.holes and seq in self.holes:
            self.holes.discard(seq)
            self.reordered += 1
        else:
            self.duplicates += 1


class SeqBook:
    """A receiver's counts per (topic, publisher), thread-safe (Zenoh's threads observe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._streams: dict[tuple[str, str], _Stream] = {}
        self._taken: dict[tuple[str, str], tuple[int, int, int, int]] = {}
        self.unstamped = 0  # messages that came without a valid stamp

    def observe(self, topic: str, attachment: bytes | None) -> None:
        got = None if attachment is None else read(attachment)
        with self._lock:
            if got is None:
                self.unstamped += 1
                return
            seq, reliable, publisher = got
            stream = self._streams.get((topic, publisher))
            if stream is None:
                stream = self._streams[(topic, publisher)] = _Stream(reliable)
            stream.observe(seq)

    def take(self) -> list[tuple[str, str, bool, int, int, int, int]]:
        """Rows ``(topic, publisher, reliable, received, gaps, duplicates, reordered)`` of what
        was counted since the last ``take`` (streams with nothing new are left out)."""
        rows = []
        with self._lock:
            for key, s in self._streams.items():
                now = (s.received, s.gaps, s.duplicates, s.reordered)
                before = self._taken.get(key, (0, 0, 0, 0))
                delta = tuple(a - b for a, b in zip(now, before, strict=True))
                if any(delta):
                    rows.append((*key, s.reliable, *delta))
                    self._taken[key] = now
        return rows
