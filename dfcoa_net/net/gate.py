"""What a receiver does after decoding: the freshness gate and the drop counter.

``Freshness`` is the one tick-freshness rule of every process (docs/design.md section 2): per
source, a message is accepted only when its ``(tick, seq)`` is above the last accepted one, and
(given a horizon) not beyond the newest tick the receiver knows exists. ``DropCounter`` counts
every refused message per (topic, reason) and rate-limits the log lines about them. Both are
pure; ``dfcoa_net.net.scaffold.ProcessShell`` holds one of each per process.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable, Hashable

from dfcoa_net.net.validate import DecodeError


class Freshness:
    """Monotonic filter per source (one per receiver): a message is accepted only if its
    ``(tick, seq)`` is above the last accepted one from that source.

    Ordering on (tick, seq) rather than seq alone lets a restarted agent (whose seq starts over
    at 0) be heard again: the world's tick has moved on. ``horizon`` (the newest tick the
    receiver knows exists, e.g. the world's own clock) rejects ticks from the future, so one
    forged huge tick cannot lock a source out for good.
    """

    def __init__(self) -> None:
        self._last: dict[Hashable, tuple[int, int]] = {}
        self.rejected: Counter[str] = Counter()  # by reason: old, duplicate, future, seq

    def accept(self, source: Hashable, tick: int, seq: int = -1, *,
               horizon: int | None = None, seq_slack: int | None = None) -> bool:
        return self.check(source, tick, seq, horizon=horizon, seq_slack=seq_slack) is None

    def check(self, source: Hashable, tick: int, seq: int = -1, *,
              horizon: int | None = None, seq_slack: int | None = None) -> str | None:
        """None when accepted (and remembered), else the reason: future, duplicate, old or seq.

        ``seq_slack``: a publisher whose ``seq`` counts its messages, at most one a tick plus
        ``seq_slack`` (an agent's commands: one per answered tick, and a stop between two),
        cannot jump further ahead than that; a bigger jump is a forgery ("seq")."""
        key = (tick, seq)
        last = self._last.get(source)
        if horizon is not None and tick > horizon:
            reason = "future"
        elif last is not None and key <= last:
            reason = "duplicate" if key == last else "old"
        elif seq_slack is not None and seq > (
                tick + 1 if last is None else last[1] + max(tick - last[0], 0)) + seq_slack:
            reason = "seq"
        else:
            self._last[source] = key
            return None
        self.rejected[reason] += 1
        return reason

    def last(self, source: Hashable) -> tuple[int, int] | None:
        return self._last.get(source)

    def reset(self, source: Hashable) -> None:
        """Forget a source, e.g. when its liveliness token is replaced by a new process."""
        self._last.pop(source, None)


class DropCounter:
    """Counts dropped messages per (topic, reason) and rate-limits their logging: ``record``
    returns True for a key's first drop and then at most once per ``interval_s`` of ``clock``
    (injected, so tests need not sleep)."""

    def __init__(self, interval_s: float = 10.0, clock: Callable[[], float] = time.monotonic,
                 log: Callable[[str], None] | None = None):
        self.interval_s = interval_s
        self._clock = clock
        self._log = log or logging.getLogger("dfcoa.drops").warning
        self.counts: Counter[tuple[str, str]] = Counter()
        self._logged_at: dict[tuple[str, str], float] = {}
        self._since_log: Counter[tuple[str, str]] = Counter()

    def record(self, topic: str, reason: str) -> bool:
        key = (topic, reason)
        self.counts[key] += 1
        self._since_log[key] += 1
        last = self._logged_at.get(key)
        now = self._clock()
        if last is not None and now - last < self.interval_s:
            return False
        self._logged_at[key] = now
        return True

    def count(self, err: DecodeError) -> bool:
        """``record`` a rejected message; True when it should be logged now."""
        return self.record(err.topic, err.reason)

    def note(self, err: DecodeError) -> None:
        """Count a rejected message and log it, rate-limited (a flood logs one line per key)."""
        if self.count(err):
            more = self.take_since_log(err.topic, err.reason) - 1
            extra = f" (+{more} more since the last line)" if more > 0 else ""
            self._log(f"dropped a {err.topic} message: {err.reason}"
                f"{': ' + err.detail if err.detail else ''}{extra}")

    def summary(self) -> str:
        """One line for a process's exit: the total and the count per topic/reason."""
        parts = ", ".join(f"{t}/{r}={n}" for (t, r), n in sorted(self.counts.items()))
        return f"dropped {self.total} invalid messages" + (f": {parts}" if parts else "")

    def take_since_log(self, topic: str, reason: str) -> int:
        """Drops of this key since this was last called (for "N more dropped" log lines)."""
        return self._since_log.pop((topic, reason), 0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class Horizon:
    """How far ahead of a reference tick a stream's next tick may be (``horizon``), with
    re-anchoring: a genuine stream that jumped (the link was down, its ticks in between were
    lost) arrives as a run of ticks, each a little past the one before; ``resync`` of those in
    a row are taken as the stream's new present. One forged far-future tick, or scattered
    ones, never are."""

    def __init__(self, horizon: int, resync: int = 3):
        self.horizon, self.resync = horizon, resync
        self._run: list[int] = []

    def allows(self, tick: int, reference: int | None) -> bool:
        if reference is None or tick <= reference + self.horizon:
            self._run.clear()
            return True
        run = self._run
        if run and run[-1] < tick <= run[-1] + self.horizon:
            run.append(tick)
        else:
            run[:] = [tick]
        if len(run) >= self.resync:
            run.clear()
            return True
        return False
