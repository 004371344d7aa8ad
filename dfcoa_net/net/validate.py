"""Checks behind ``dfcoa_net.net.messages``: bounded msgpack unpacking and array validation.

Everything here treats its input as hostile (DESIGN.md section 2: a bad message is dropped and
counted, it never crashes a process) and reports every failure as one ``DecodeError``. Also the
receiver-side helpers ``Freshness`` (monotonic ticks) and ``DropCounter`` (counted, rate-limited
drops); ``messages`` re-exports them.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Hashable
from dataclasses import dataclass

import msgpack
import numpy as np
from pydantic import ValidationError

SCHEMA_VERSION = 1
TWO_PI = 2.0 * math.pi
MAX_INT = 2**63 - 1  # ticks and counters must fit an int64 wherever numpy meets them


class DecodeError(Exception):
    """A received message was rejected. ``reason`` is a short category from a fixed set (so
    drop counters keyed on it stay bounded whatever an attacker sends); ``detail`` is for logs."""

    def __init__(self, topic: str, reason: str, detail: str = ""):
        super().__init__(f"{topic}: {reason}" + (f" ({detail})" if detail else ""))
        self.topic, self.reason, self.detail = topic, reason, detail


@dataclass(frozen=True)
class UnpackLimits:
    """msgpack limits for one topic: the largest message a well-behaved sender can produce."""

    max_buffer_size: int
    max_bin_len: int
    max_str_len: int
    max_array_len: int
    max_map_len: int


def unpack(topic: str, data: object, lim: UnpackLimits) -> dict:
    """Bytes to the top-level map, after size, version and kind checks."""
    if isinstance(data, bytearray | memoryview):
        data = bytes(data)
    if not isinstance(data, bytes):
        raise DecodeError(topic, "type", f"payload is {type(data).__name__}, not bytes")
    # unpackb takes no max_buffer_size (only Unpacker does): check the total length here
    if len(data) > lim.max_buffer_size:
        raise DecodeError(topic, "size", f"{len(data)} > {lim.max_buffer_size} bytes")
    try:
        # use_list=False: arrays become tuples, which pydantic's strict mode checks exactly;
        # max_ext_len=0: no extension types (timestamps included) are part of the schema
        obj = msgpack.unpackb(
            data, raw=False, strict_map_key=True, use_list=False, max_str_len=lim.max_str_len,
            max_bin_len=lim.max_bin_len, max_array_len=lim.max_array_len,
            max_map_len=lim.max_map_len, max_ext_len=0)
    except Exception as exc:  # noqa: BLE001 - untrusted input: every unpack failure is a drop
        raise DecodeError(topic, "msgpack", f"{type(exc).__name__}: {exc}") from None
    if not isinstance(obj, dict):
        raise DecodeError(topic, "type", f"top level is {type(obj).__name__}, not a map")
    v = obj.get("v")
    if type(v) is not int or v != SCHEMA_VERSION:  # type() check: True == 1 must not pass
        raise DecodeError(topic, "version", f"v={v!r:.20}, expected {SCHEMA_VERSION}")
    if obj.get("k") != topic:
        raise DecodeError(topic, "kind", f"k={obj.get('k')!r:.40}")
    return obj


_RANGE_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}


def schema_error(topic: str, exc: ValidationError) -> DecodeError:
    """The first pydantic error, mapped to a bounded reason."""
    e = exc.errors(include_url=False)[0]
    typ = e["type"]
    reason = {"missing": "missing", "extra_forbidden": "extra", "finite_number": "nonfinite",
              "literal_error": "value"}.get(typ, "range" if typ in _RANGE_ERRORS else "type")
    loc = ".".join(str(x) for x in e["loc"])
    return DecodeError(topic, reason, f"{loc}: {e['msg']}"[:200])


def pack_array(a, dtype: str) -> dict:
    """An array as raw little-endian bytes plus dtype and shape (``dtype`` like ``"<f8"``)."""
    arr = np.ascontiguousarray(a, dtype=np.dtype(dtype))
    return {"dtype": dtype, "shape": list(arr.shape), "data": arr.tobytes()}


def unpack_array(topic: str, name: str, wire, dtype: str, shape: tuple) -> np.ndarray:
    """Validate a ``WireArray`` against ``dtype`` and ``shape`` and return an owned, writable,
    native-order copy. ``shape`` entries are an exact int or an inclusive ``(lo, hi)`` range."""
    if wire.dtype != dtype:
        raise DecodeError(topic, "array", f"{name}: dtype {wire.dtype!r:.20}, expected {dtype}")
    if len(wire.shape) != len(shape):
        raise DecodeError(topic, "array", f"{name}: {len(wire.shape)} dims, expected "
                                          f"{len(shape)}")
    for n, want in zip(wire.shape, shape, strict=True):
        lo, hi = (want, want) if isinstance(want, int) else want
        if not lo <= n <= hi:
            raise DecodeError(topic, "array", f"{name}: shape {wire.shape}, expected {shape}")
    dt = np.dtype(dtype)
    # Python ints, so a lying shape cannot overflow the product
    if math.prod(wire.shape) * dt.itemsize != len(wire.data):
        raise DecodeError(topic, "array", f"{name}: {len(wire.data)} bytes do not match "
                                          f"{dtype} x {wire.shape}")
    if dt.kind == "b" and wire.data.translate(None, b"\x00\x01"):
        raise DecodeError(topic, "value", f"{name}: bool bytes other than 0/1")
    arr = np.frombuffer(wire.data, dtype=dt).reshape(wire.shape)
    return arr.astype(dt.newbyteorder("="), copy=True)


def check_values(topic: str, name: str, a: np.ndarray, bound: float) -> None:
    """All finite with magnitude at most ``bound``."""
    if a.size <= 32:  # poses, twists, covariances: plain floats beat numpy's call overhead
        values = a.ravel().tolist()
        if not all(map(math.isfinite, values)):
            raise DecodeError(topic, "nonfinite", name)
        if values and max(map(abs, values)) > bound:
            raise DecodeError(topic, "range", f"{name}: |value| > {bound:g}")
        return
    if not np.all(np.isfinite(a)):
        raise DecodeError(topic, "nonfinite", name)
    if a.size and np.max(np.abs(a)) > bound:
        raise DecodeError(topic, "range", f"{name}: |value| > {bound:g}")


def check_poses(topic: str, name: str, poses: np.ndarray, bound_m: float) -> None:
    """(..., 3) poses: finite positions within ``bound_m``, headings within 2 pi."""
    check_values(topic, name, poses[..., :2], bound_m)
    check_values(topic, f"{name}.theta", poses[..., 2], TWO_PI)


def check_ranges(topic: str, name: str, r: np.ndarray) -> None:
    """LiDAR ranges (REP-117): +inf (no return) and nan (dropout) are legal, -inf and negative
    values are not; ``nan < 0`` is False, so one comparison covers both."""
    if np.any(r < 0):
        raise DecodeError(topic, "range", f"{name}: negative or -inf range")


def check_scalar(topic: str, name: str, x: float | int, lo: float, hi: float) -> None:
    """A bound that depends on ``Limits`` (static bounds live on the pydantic fields)."""
    if not lo <= x <= hi:
        raise DecodeError(topic, "range", f"{name}={x!r:.30} outside [{lo:g}, {hi:g}]")


# --------------------------------------------------------------------------- receivers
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
        self.rejected: Counter[str] = Counter()  # by reason: old, duplicate, future

    def accept(self, source: Hashable, tick: int, seq: int = -1, *,
               horizon: int | None = None) -> bool:
        key = (tick, seq)
        if horizon is not None and tick > horizon:
            reason = "future"
        elif source in self._last and key <= self._last[source]:
            reason = "duplicate" if key == self._last[source] else "old"
        else:
            self._last[source] = key
            return True
        self.rejected[reason] += 1
        return False

    def last(self, source: Hashable) -> tuple[int, int] | None:
        return self._last.get(source)

    def reset(self, source: Hashable) -> None:
        """Forget a source, e.g. when its liveliness token is replaced by a new process."""
        self._last.pop(source, None)


class DropCounter:
    """Counts dropped messages per (topic, reason) and rate-limits their logging: ``record``
    returns True for a key's first drop and then at most once per ``interval_s`` of ``clock``
    (injected, so tests need not sleep)."""

    def __init__(self, interval_s: float = 10.0, clock: Callable[[], float] = time.monotonic):
        self.interval_s = interval_s
        self._clock = clock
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

    def note(self, err: DecodeError, log: Callable[[str], None] = print) -> None:
        """Count a rejected message and log it, rate-limited (a flood logs one line per key)."""
        if self.count(err):
            more = self.take_since_log(err.topic, err.reason) - 1
            extra = f" (+{more} more since the last line)" if more > 0 else ""
            log(f"dropped a {err.topic} message: {err.reason}"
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
