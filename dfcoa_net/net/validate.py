"""Checks behind ``dfcoa_net.net.messages``: bounded msgpack unpacking, arrays and values.

Everything here treats its input as hostile (docs/design.md section 2: a bad message is dropped and
counted, it never crashes a process) and reports every failure as one ``DecodeError``. What a
receiver does with valid messages (freshness, drop counting) is ``dfcoa_net.net.gate``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgpack
import numpy as np

from dfcoa_net.net.schema import TWO_PI

SCHEMA_VERSION = 1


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
        # use_list=False: arrays become tuples (immutable, checked like any other value);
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


def pack_array(a, dtype: str) -> dict:
    """An array as raw little-endian bytes plus dtype and shape (``dtype`` like ``"<f8"``)."""
    arr = np.ascontiguousarray(a, dtype=np.dtype(dtype))
    return {"dtype": dtype, "shape": list(arr.shape), "data": arr.tobytes()}


def check_keys(topic: str, obj: dict, names: dict) -> None:
    """The map has exactly the keys of ``names`` (a dict, for its ordered keys and fast set
    comparison; the first missing one in its order is reported)."""
    if obj.keys() != names.keys():
        for n in names:
            if n not in obj:
                raise DecodeError(topic, "missing", n)
        extra = [k for k in obj if k not in names]
        raise DecodeError(topic, "extra", f"{extra[0]!r:.40}")


_ARRAY_KEYS = dict.fromkeys(("dtype", "shape", "data"))


def unpack_array(topic: str, name: str, wire: object, dtype: str, shape: tuple) -> np.ndarray:
    """Validate a wire array (the map ``{"dtype", "shape", "data"}``) against ``dtype`` and
    ``shape`` and return it as a read-only view of the payload's bytes: no copy (a message is
    frozen, its arrays too), except on a big-endian host, where it is swapped into an owned
    copy. ``shape`` entries are an exact int or an inclusive ``(lo, hi)`` range."""
    if type(wire) is not dict:
        raise DecodeError(topic, "type", f"{name}: {type(wire).__name__}, not an array map")
    check_keys(topic, wire, _ARRAY_KEYS)
    wdtype, wshape, data = wire["dtype"], wire["shape"], wire["data"]
    if (type(wdtype) is not str or type(wshape) is not tuple or type(data) is not bytes
            or not all(type(n) is int for n in wshape)):
        raise DecodeError(topic, "type", f"{name}: dtype, shape or data of the wrong type")
    if wdtype != dtype:
        raise DecodeError(topic, "array", f"{name}: dtype {wdtype!r:.20}, expected {dtype}")
    if len(wshape) != len(shape):
        raise DecodeError(topic, "array", f"{name}: {len(wshape)} dims, expected {len(shape)}")
    for n, want in zip(wshape, shape, strict=True):
        lo, hi = (want, want) if isinstance(want, int) else want
        if not lo <= n <= hi:
            raise DecodeError(topic, "array", f"{name}: shape {wshape}, expected {shape}")
    dt = np.dtype(dtype)
    # Python ints, so a lying shape cannot overflow the product
    if math.prod(wshape) * dt.itemsize != len(data):
        raise DecodeError(topic, "array", f"{name}: {len(data)} bytes do not match "
                                          f"{dtype} x {wshape}")
    if dt.kind == "b" and data.translate(None, b"\x00\x01"):
        raise DecodeError(topic, "value", f"{name}: bool bytes other than 0/1")
    arr = np.frombuffer(data, dtype=dt).reshape(wshape)  # bytes are immutable: read-only
    return arr if dt.isnative else arr.astype(dt.newbyteorder("="))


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


def check_nan_or(topic: str, name: str, a: np.ndarray, lo: float, hi: float) -> None:
    """Each value nan or in ``[lo, hi]``."""
    if not np.all(np.isnan(a) | ((a >= lo) & (a <= hi))):
        raise DecodeError(topic, "range", f"{name} must be nan or in [{lo:g}, {hi:g}]")


def check_scalar(topic: str, name: str, x: float | int, lo: float, hi: float) -> None:
    """``lo <= x <= hi``."""
    if not lo <= x <= hi:
        raise DecodeError(topic, "range", f"{name}={x!r:.30} outside [{lo:g}, {hi:g}]")
