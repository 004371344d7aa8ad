"""The wire codec (docs/design.md section 2): ``encode(msg)`` and ``decode(kind, payload)``.

Every process encodes and decodes the Zenoh payloads here, and nowhere else. The messages are
the ``dfcoa_net.state`` dataclasses, each declaring its kind and its fields' wire specs
(``dfcoa_net.net.schema``); this module interprets those declarations and holds no per-message
code. A message is a msgpack map with a schema version ``v``, its kind ``k`` (``KINDS``) and its
fields in declared order. Arrays travel as ``{"dtype", "shape", "data"}`` with raw little-endian
bytes, never as msgpack lists, so float64 stays float64 and float32 LiDAR ranges stay float32:
``decode(kind, encode(m))`` is bit-exact, which the lockstep run needs to reproduce the
in-process run (docs/design.md section 3).

Decoding treats the bytes as untrusted: msgpack limits sized per topic from ``Limits`` and the
declaration (``unpack_limits``), then strict checks driven by the specs (no coercion: bool is not
an int, "1" is not a number, an int is accepted as a float; no NaN/Inf where not declared, no
missing or extra fields), then the message's cross-field check. Every failure is a
``DecodeError(topic, reason)`` with ``reason`` one of type, size, msgpack, version, kind, missing,
extra, nonfinite, range, value, array, agent, invalid.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import msgpack
import numpy as np

from dfcoa_net.net import schema as S
from dfcoa_net.net import validate as V
from dfcoa_net.net.validate import SCHEMA_VERSION, DecodeError, UnpackLimits
from dfcoa_net.state import MESSAGE_TYPES

__all__ = ["DEFAULT_LIMITS", "KINDS", "SCHEMA_VERSION", "TYPES", "DecodeError", "Limits",
           "decode", "encode", "unpack_limits"]

TYPES: dict[str, type] = {cls.__wire__.kind: cls for cls in MESSAGE_TYPES}
KINDS = tuple(TYPES)  # clock, vl_state, vl_plan, sensors, cmd, status, truth, event


@dataclass(frozen=True)
class Limits:
    """What a receiver accepts; the specs' named bounds, and the msgpack limits of every topic
    (``unpack_limits``)."""

    max_agents: int = 256  # FormationConfig.n_agents allows up to 256
    max_beams: int = 4096
    max_waypoints: int = 65_536  # an unshortened grid path across a large map
    max_neighbours: int = 256
    max_particles: int = 10_000_000
    max_abs_m: float = 1e6  # positions and errors: far outside any map, far inside overflow
    max_abs_rate: float = 1e3  # speeds (m/s, rad/s, wheel rad/s)

    @classmethod
    def of(cls, scenario) -> Limits:
        """The limits of a run of ``scenario`` (a ``dfcoa_net.config.Scenario``)."""
        return cls(max_agents=scenario.formation.n_agents, max_beams=scenario.lidar.num_beams)


DEFAULT_LIMITS = Limits()


def _bound(b, L: Limits):
    return getattr(L, b) if isinstance(b, str) else b


# --------------------------------------------------------------------------- encoding
Encoder = Callable[[object, object], object]  # (field value, message) -> msgpack value


def _encoder(spec: S.Spec) -> Encoder:
    match spec:
        case S.Int():
            return lambda x, _m: int(x)
        case S.Float():
            return lambda x, _m: float(x)
        case S.Bool():
            return lambda x, _m: bool(x)
        case S.Text():  # the unpack limit counts bytes: cut there, not inside a character
            return lambda x, _m: str(x).encode()[: spec.max_len].decode(errors="ignore")
        case S.Word() | S.OneOf():
            return lambda x, _m: str(x)
        case S.Rows():
            cols = [_encoder(c) for c in spec.columns]
            return lambda x, m: [[f(v, m) for f, v in zip(cols, row, strict=True)] for row in x]
        case S.Array():
            return functools.partial(_encode_array, spec, _points(spec))
    raise TypeError(f"no encoding for {spec!r}")


def _points(spec: S.Array) -> bool:
    """A list of points: a variable first dim, then exact ones (reshaped when encoding)."""
    return len(spec.shape) > 1 and not isinstance(spec.shape[0], int) and all(
        isinstance(d, int) for d in spec.shape[1:])


def _encode_array(spec: S.Array, points: bool, x, msg) -> dict:
    if x is None and spec.none is not None:
        shape = [d if isinstance(d, int) else np.shape(getattr(msg, d.field))[d.axis]
                 for d in spec.shape]
        x = np.full(shape, spec.none)
    elif points:
        x = np.asarray(x, dtype=spec.dtype).reshape(-1, *spec.shape[1:])
    return V.pack_array(x, spec.dtype)


_ENCODERS = {cls: (cls.__wire__.kind, tuple((name, _encoder(spec))
                                             for name, spec in cls.__wire__.fields))
             for cls in MESSAGE_TYPES}


def encode(msg) -> bytes:
    """The payload of any message object (a ``dfcoa_net.state`` dataclass with a kind)."""
    kind, encoders = _ENCODERS[type(msg)]
    out = {"v": SCHEMA_VERSION, "k": kind}
    for name, enc in encoders:
        out[name] = enc(getattr(msg, name), msg)
    # use_single_float=False: Python floats go out as float64, exactly
    return msgpack.packb(out, use_bin_type=True, use_single_float=False)


# --------------------------------------------------------------------------- decoding
Decoder = Callable[[object, dict], object]  # (wire value, the fields decoded so far) -> value


def _decoder(kind: str, name: str, spec: S.Spec, L: Limits) -> Decoder:
    """Checks and converts one field's wire value; named bounds resolved for ``L``."""
    match spec:
        case S.Int():
            lo, hi = _bound(spec.lo, L), _bound(spec.hi, L)

            def dec(x, _got):
                if type(x) is not int:  # type(): a bool is not an int here
                    raise DecodeError(kind, "type", f"{name}: {type(x).__name__}, not an int")
                V.check_scalar(kind, name, x, lo, hi)
                return x
        case S.Float():
            mag = math.inf if spec.mag is None else _bound(spec.mag, L)
            lo, hi = max(_bound(spec.lo, L), -mag), min(_bound(spec.hi, L), mag)

            def dec(x, _got):
                if type(x) is not float:
                    if type(x) is not int:
                        raise DecodeError(kind, "type", f"{name}: {type(x).__name__}, not a number")
                    x = float(x)
                if not math.isfinite(x):
                    raise DecodeError(kind, "nonfinite", name)
                V.check_scalar(kind, name, x, lo, hi)
                return x
        case S.Bool():
            def dec(x, _got):
                if type(x) is not bool:
                    raise DecodeError(kind, "type", f"{name}: {type(x).__name__}, not a bool")
                return x
        case S.Word():
            word = re.compile(spec.pattern)

            def dec(x, _got):
                if type(x) is not str or not word.fullmatch(x):
                    raise DecodeError(kind, "type", f"{name}: not a word ({spec.pattern})")
                return x
        case S.Text():
            def dec(x, _got):
                if type(x) is not str or len(x.encode()) > spec.max_len:
                    raise DecodeError(kind, "type", f"{name}: not a str of <= {spec.max_len} "
                                                    "bytes")
                return x
        case S.OneOf():
            def dec(x, _got):
                if type(x) is not str or x not in spec.choices:
                    raise DecodeError(kind, "value", f"{name}: {x!r:.30} not in {spec.choices}")
                return x
        case S.Rows():
            return _rows(kind, name, spec, L)
        case S.Array():
            return _array(kind, name, spec, L)
        case _:
            raise TypeError(f"no decoding for {spec!r}")
    return dec


def _rows(kind: str, name: str, spec: S.Rows, L: Limits) -> Decoder:
    cols = [_decoder(kind, f"{name}[]", c, L) for c in spec.columns]
    width, max_len = len(cols), _bound(spec.max_len, L)

    def dec(x, got) -> list[tuple]:
        if type(x) is not tuple:  # msgpack lists arrive as tuples (use_list=False)
            raise DecodeError(kind, "type", f"{name}: {type(x).__name__}, not a list")
        if len(x) > max_len:
            raise DecodeError(kind, "range", f"{name}: {len(x)} rows > {max_len}")
        if not all(type(row) is tuple and len(row) == width for row in x):
            raise DecodeError(kind, "type", f"{name}: rows must be lists of {width}")
        return [tuple(f(v, got) for f, v in zip(cols, row, strict=True)) for row in x]
    return dec


def _array(kind: str, name: str, spec: S.Array, L: Limits) -> Decoder:
    # exact ints and (lo, hi) ranges; a Ref is resolved per message, from the field it names
    shape = tuple(d if isinstance(d, int | S.Ref) else
                  (0, getattr(L, d)) if isinstance(d, str) else
                  (_bound(d[0], L), _bound(d[1], L)) for d in spec.shape)
    refs = any(isinstance(d, S.Ref) for d in shape)
    match spec.values:  # check(a) raises a DecodeError
        case S.Finite(bound=b, power=p):
            check = functools.partial(V.check_values, kind, name, bound=_bound(b, L) ** p)
        case S.Poses(bound=b):
            check = functools.partial(V.check_poses, kind, name, bound_m=_bound(b, L))
        case S.Ranges():
            check = functools.partial(V.check_ranges, kind, name)
        case S.NanOr(lo=lo, hi=hi):
            check = functools.partial(V.check_nan_or, kind, name, lo=lo, hi=hi)
        case _:
            check = None

    def dec(x, got) -> np.ndarray:
        want = tuple(got[d.field].shape[d.axis] if isinstance(d, S.Ref) else d
                     for d in shape) if refs else shape
        a = V.unpack_array(kind, name, x, spec.dtype, want)
        if check is not None:
            check(a)
        return a
    return dec


@functools.lru_cache(maxsize=256)  # per (kind, limits): compiled once, looked up per message
def _compiled(kind: str, L: Limits) -> tuple[UnpackLimits, dict, tuple[tuple[str, Decoder]]]:
    fields = TYPES[kind].__wire__.fields
    keys = dict.fromkeys(("v", "k", *(name for name, _ in fields)))
    return (unpack_limits(kind, L), keys,
            tuple((name, _decoder(kind, name, spec, L)) for name, spec in fields))


def _decode(kind: str, data, L: Limits, agent_id: int | None):
    lim, keys, decoders = _compiled(kind, L)
    obj = V.unpack(kind, data, lim)
    V.check_keys(kind, obj, keys)
    got: dict = {}
    for name, dec in decoders:
        got[name] = dec(obj[name], got)
    if agent_id is not None and got.get("agent_id", agent_id) != agent_id:
        # e.g. a frame for agent 2 on agent 1's key
        raise DecodeError(kind, "agent", f"agent_id {got['agent_id']} on the key of {agent_id}")
    cls = TYPES[kind]
    msg = cls(**got)
    if cls.__wire__.check is not None:
        cls.__wire__.check(msg)
    return msg


def decode(kind: str, payload: bytes, limits: Limits = DEFAULT_LIMITS, *,
           agent_id: int | None = None):
    """Decode a ``kind`` payload (``KINDS``) received from the network into its dataclass;
    raises ``DecodeError`` and nothing else. ``agent_id``: for per-agent keys, the id the key
    names (the payload must agree)."""
    if not isinstance(kind, str) or kind not in TYPES:
        raise DecodeError(str(kind)[:20], "kind", "unknown topic")
    try:
        return _decode(kind, payload, limits, agent_id)
    except DecodeError:
        raise
    except S.Invalid as exc:  # a declared cross-field check
        raise DecodeError(kind, exc.reason, exc.detail) from None
    except Exception as exc:  # noqa: BLE001 - a check that failed unexpectedly still only drops
        raise DecodeError(kind, "invalid", f"{type(exc).__name__}: {exc}"[:200]) from None


# --------------------------------------------------------------------------- msgpack limits
def _max_dim(d, fields: dict, L: Limits) -> int:
    if isinstance(d, S.Ref):
        return _max_dim(fields[d.field].shape[d.axis], fields, L)
    if isinstance(d, tuple):
        return _bound(d[1], L)
    return _bound(d, L)


def _row_bytes(spec: S.Rows) -> int:
    """The largest packed row: a list header, then per column an int or float (9 bytes), a
    bool (1) or a fixstr (1 + length)."""
    sizes = {S.Int: 9, S.Float: 9, S.Bool: 1, S.Word: 33}
    return 1 + sum(sizes.get(type(c)) or 1 + max(map(len, c.choices)) for c in spec.columns)


@functools.lru_cache(maxsize=256)  # per (kind, limits): computed once, looked up per message
def unpack_limits(kind: str, limits: Limits = DEFAULT_LIMITS) -> UnpackLimits:
    """msgpack limits for ``kind``, from its declaration: the largest bin of its arrays, its
    field count, its longest list (a shape, or ``Rows``), its longest string and a total just
    above the largest valid message (64 bytes a field, plus its bins and rows)."""
    L, fields = limits, dict(TYPES[kind].__wire__.fields)
    arrays = [s for s in fields.values() if isinstance(s, S.Array)]
    rows = [s for s in fields.values() if isinstance(s, S.Rows)]
    bins = [np.dtype(s.dtype).itemsize * math.prod(_max_dim(d, fields, L) for d in s.shape)
            for s in arrays]
    n_fields = 2 + len(fields)
    n_list = max([2, *(len(s.shape) for s in arrays),
                  *(max(_bound(s.max_len, L), len(s.columns)) for s in rows)])
    overhead = 64 * n_fields + sum(_bound(s.max_len, L) * _row_bytes(s) for s in rows)
    max_str = max([32, *(s.max_len for s in fields.values() if isinstance(s, S.Text))])
    return UnpackLimits(max_buffer_size=sum(bins) + overhead + 256 + 4 * max_str,
                        max_bin_len=max(bins, default=0), max_str_len=max_str,
                        max_array_len=n_list, max_map_len=max(n_fields, 3))
