"""Wire codec (dfcoa_net.net.messages, docs/design.md section 2): bit-exact round trips of every
message, and strict rejection of hostile bytes, always as ``DecodeError`` and nothing else."""

from __future__ import annotations

import dataclasses
import math
import types

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from wire_examples import EXAMPLES, LIM

from dfcoa_net import state
from dfcoa_net.net import messages as M
from dfcoa_net.net import schema
from dfcoa_net.state import (
    EVENT_PHASES,
    MODES,
    AgentStatus,
    Clock,
    Command,
    Event,
    Plan,
    SensorFrame,
    TruthFrame,
    VLState,
)

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

fin = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
nonneg = st.floats(0, 1e6, allow_nan=False, allow_infinity=False)
angle = st.floats(-math.pi, math.pi)
ticks = st.integers(0, 2**63 - 1)


def f8(shape):
    return hnp.arrays(np.float64, shape, elements=fin)


def poses(n=None):
    shape = (3,) if n is None else (n, 3)
    return f8(shape).map(lambda p: np.concatenate([p[..., :2], np.clip(p[..., 2:], -3, 3)], -1))


ranges = hnp.arrays(np.float32, st.integers(1, 512), elements=st.one_of(
    st.floats(0, 1e4, width=32), st.just(np.inf), st.just(np.nan)))

vl_states = st.builds(VLState, ticks, nonneg, poses(), f8(2), st.booleans(), st.floats(0, 1))
plans = st.builds(Plan, f8(st.tuples(st.integers(0, 200), st.just(2))),
                  st.integers(0, 2**40), nonneg, nonneg)
sensors = st.builds(SensorFrame, st.integers(1, 8), ticks, nonneg, angle, angle, ranges,
                    poses(), f8(2))
cmds = st.builds(Command, st.integers(1, 8), ticks, ticks, fin, fin, nonneg)


@st.composite
def statuses(draw):
    a = draw(f8((3, 3)))
    cov = 0.5 * (a + a.T)  # exactly symmetric
    np.fill_diagonal(cov, np.abs(np.diag(cov)))
    return AgentStatus(draw(st.integers(1, 8)), draw(ticks), draw(poses()), cov, draw(fin),
                       draw(fin), draw(st.sampled_from(MODES)), draw(st.integers(0, 10**6)),
                       draw(f8(st.tuples(st.integers(0, 16), st.just(2)))), draw(angle),
                       draw(nonneg))


@st.composite
def truths(draw):
    n = draw(st.integers(1, 8))
    idx = draw(st.lists(st.integers(0, n - 1), unique=True, max_size=n))
    coll = [(i, draw(st.sampled_from(["map", "robot"]))) for i in sorted(idx)]
    lat = draw(hnp.arrays(np.float64, n, elements=st.one_of(
        st.just(float("nan")), st.floats(0, 1e6, allow_nan=False))))
    return TruthFrame(draw(ticks), draw(nonneg), draw(poses(n)), draw(f8((n, 2))),
                      draw(hnp.arrays(np.bool_, n)), coll, lat, draw(st.integers(0, n)))


clocks = st.builds(Clock, ticks, nonneg)
words = st.text("abcXYZ019_-", min_size=1, max_size=32)
events = st.builds(Event, words, words, words, st.sampled_from(EVENT_PHASES), ticks, nonneg,
                   nonneg, st.text(max_size=50))  # <= 200 UTF-8 bytes: never cut
any_message = st.one_of(clocks, vl_states, plans, sensors, cmds, statuses(), truths(), events)


def kind_of(msg) -> str:
    return type(msg).__wire__.kind


def same(a, b) -> bool:
    """Bit-exact equality of two messages (NaN payloads included; dtypes must match)."""
    assert type(a) is type(b)
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            if not (x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()):
                return False
        elif type(x) is not type(y) or x != y:
            return False
    return True


def example(kind: str):
    """One valid message of each kind (fixed values)."""
    return EXAMPLES[kind]


def raw(kind: str) -> dict:
    """The valid example as the decoded msgpack map, ready to tamper with."""
    return msgpack.unpackb(M.encode(example(kind)), raw=False)


def pack(obj) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def rejects(kind: str, data, reason: str | tuple | None = None, **kw) -> M.DecodeError:
    """Decoding fails with DecodeError; ``reason``: the expected one (or any of a tuple, where
    the tight msgpack limits may catch a fault before the schema does)."""
    with pytest.raises(M.DecodeError) as info:
        M.decode(kind, data, LIM, **kw)
    assert info.value.topic == kind
    if reason is not None:
        assert info.value.reason in ((reason,) if isinstance(reason, str) else reason), info.value
    return info.value


# --------------------------------------------------------------------------- round trips
@FAST
@given(any_message)
def test_round_trip_is_bit_exact(msg):
    back = M.decode(kind_of(msg), M.encode(msg), LIM)
    assert same(msg, back)


@pytest.mark.parametrize("kind", M.KINDS)
def test_examples_round_trip_with_read_only_views(kind):
    """A decoded array is a view of the payload's bytes, not a copy, and cannot be written:
    a message stays what was received."""
    payload = M.encode(example(kind))
    back = M.decode(kind, payload, LIM)
    assert same(example(kind), back)
    arrays = [v for v in vars(back).values() if isinstance(v, np.ndarray)]
    for v in arrays:
        assert not v.flags.writeable and not v.flags.owndata and v.dtype.isnative
        if v.size:
            with pytest.raises(ValueError, match="read-only"):
                v.flat[0] = v.flat[0]


def test_dtypes_lists_and_defaults():
    s = example("sensors")
    back = M.decode("sensors", M.encode(s), LIM, agent_id=2)
    assert back.ranges_m.dtype == np.float32 and back.odom_pose.dtype == np.float64
    plan = M.decode("vl_plan", M.encode(Plan([[0, 0], [1, 1]], 3, 1.4, 0.1)))
    assert plan.expanded == 3 and plan.waypoints.dtype == np.float64
    assert M.decode("clock", M.encode(Clock(5, 0.5))) == Clock(5, 0.5)
    assert M.decode("truth", M.encode(example("truth"))).alive.dtype == np.bool_
    t = M.decode("truth", M.encode(TruthFrame(1, 0.1, np.zeros((2, 3)), np.zeros((2, 2)),
                                              np.ones(2, bool))))
    assert np.isnan(t.latency_ms).all() and t.latency_ms.shape == (2,) and t.collisions == []
    for text, cut in (("x" * 300, "x" * 200), ("é" * 150, "é" * 100), ("x" + "é" * 100,
                                                                       "x" + "é" * 99)):
        e = M.decode("event", M.encode(Event("w", "presence", "a1", "up", 1, 0.1, 2.0, text)))
        assert e.text == cut  # cut to 200 UTF-8 bytes when encoding, not rejected


def test_every_message_type_has_a_kind_and_round_trips():
    declared = [c for c in vars(state).values() if isinstance(c, type) and "__wire__" in vars(c)]
    assert set(declared) == set(state.MESSAGE_TYPES) == set(M.TYPES.values())
    assert M.KINDS == ("clock", "vl_state", "vl_plan", "sensors", "cmd", "status", "truth",
                       "event", "end", "hdr", "seqs", "scenario")
    for kind, cls in M.TYPES.items():
        msg = example(kind)
        assert type(msg) is cls and cls.__wire__.kind == kind
        assert same(msg, M.decode(kind, M.encode(msg), LIM))
        assert [n for n, _ in cls.__wire__.fields] == list(raw(kind))[2:]  # v, k, then fields


def _specs(spec):
    yield spec
    for sub in (*getattr(spec, "columns", ()), getattr(spec, "values", None)):
        if sub is not None:
            yield from _specs(sub)


def test_named_bounds_are_limits():
    limits = {f.name for f in dataclasses.fields(M.Limits)}
    for cls in state.MESSAGE_TYPES:
        for _, spec in cls.__wire__.fields:
            for s in _specs(spec):
                named = [getattr(s, a, None) for a in ("lo", "hi", "mag", "max_len", "bound")]
                named += list(getattr(s, "shape", ()))
                named += [b for d in getattr(s, "shape", ()) if isinstance(d, tuple) for b in d]
                assert {b for b in named if isinstance(b, str)} <= limits, (cls, s)


def test_declarations_are_checked():
    with pytest.raises(TypeError, match="undeclared"):
        @schema.message("x")
        @dataclasses.dataclass(frozen=True)
        class Bad:
            a: int = schema.wire(schema.Int())
            b: int = 0
    with pytest.raises(TypeError, match="Ref"):
        @schema.message("y")
        @dataclasses.dataclass(frozen=True)
        class Later:
            a: np.ndarray = schema.wire(schema.Array("<f8", (schema.Ref("b"),)))
            b: np.ndarray = schema.wire(schema.Array("<f8", (3,)))


def test_limits_of_a_scenario():
    sc = types.SimpleNamespace(formation=types.SimpleNamespace(n_agents=5),
                               lidar=types.SimpleNamespace(num_beams=360))
    assert M.Limits.of(sc) == M.Limits(max_agents=5, max_beams=360)


# --------------------------------------------------------------------------- hostile bytes
@FAST
@given(st.binary(max_size=300), st.sampled_from(M.KINDS))
def test_random_bytes_are_rejected(data, kind):
    rejects(kind, data)


@pytest.mark.parametrize("kind", M.KINDS)
def test_every_truncation_is_rejected(kind):
    data = M.encode(example(kind))
    for n in range(len(data)):
        rejects(kind, data[:n])


@FAST
@given(any_message, st.data())
def test_mutations_only_ever_raise_decode_error(msg, data):
    """Flipped, inserted or deleted bytes decode to a message of the right type or raise
    DecodeError; nothing else escapes."""
    kind = kind_of(msg)
    buf = bytearray(M.encode(msg))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(buf) - 1))
        op = data.draw(st.sampled_from(["flip", "insert", "delete"]))
        if op == "flip":
            buf[i] ^= data.draw(st.integers(1, 255))
        elif op == "insert":
            buf.insert(i, data.draw(st.integers(0, 255)))
        elif len(buf) > 1:
            del buf[i]
    try:
        out = M.decode(kind, bytes(buf), LIM)
    except M.DecodeError:
        return
    assert isinstance(out, type(msg))


leaves = st.one_of(st.none(), st.booleans(), st.integers(-2**63, 2**64 - 1), st.floats(),
                   st.text(max_size=8), st.binary(max_size=16))
trees = st.recursive(leaves, lambda c: st.one_of(
    st.lists(c, max_size=4), st.dictionaries(st.sampled_from(
        ["v", "k", "tick", "dtype", "shape", "data", "pose", "x"]), c, max_size=4)),
    max_leaves=20)


@FAST
@given(st.sampled_from(M.KINDS), st.dictionaries(st.text(max_size=20), trees, max_size=12))
def test_random_maps_with_valid_header_are_rejected(kind, fields):
    rejects(kind, pack({**fields, "v": 1, "k": kind}))


@pytest.mark.parametrize("header", [
    b"\xc6\x7f\xff\xff\xff",  # bin32 of 2 GiB
    b"\xdd\xff\xff\xff\xff",  # array32 of 4 G elements
    b"\xdf\xff\xff\xff\xff",  # map32 of 4 G pairs
    b"\xdb\x7f\xff\xff\xff",  # str32 of 2 GiB
])
def test_huge_length_headers_are_rejected(header):
    rejects("sensors", header, "msgpack")
    # ... also where the ranges' bytes should be: a valid prefix, then the lying header
    good = M.encode(example("sensors"))
    data = raw("sensors")["ranges_m"]["data"]
    at = good.index(data) - 2  # bin8 header: 0xc4, length
    rejects("sensors", good[:at] + header + data, "msgpack")


def test_limits_are_sized_per_topic():
    assert M.unpack_limits("cmd", LIM).max_bin_len == 0
    assert M.unpack_limits("sensors", LIM).max_bin_len == 4 * LIM.max_beams
    big = M.encode(SensorFrame(1, 0, 0.0, 0.0, 0.01, np.ones(513, np.float32), np.zeros(3),
                               np.zeros(2)))
    rejects("sensors", big, "msgpack")  # 513 beams > max_beams: the bin limit stops it
    rejects("cmd", b"\x00" * 10_000, "size")
    for kind in M.KINDS:  # the biggest valid messages still fit
        lim = M.unpack_limits(kind, LIM)
        assert lim.max_map_len >= len(raw(kind)) and lim.max_buffer_size > 100


def test_non_bytes_payloads_are_rejected():
    rejects("cmd", None, "type")
    rejects("cmd", "text", "type")
    rejects("cmd", pack([1, 2]), "type")
    assert M.decode("cmd", bytearray(M.encode(example("cmd"))), LIM) == example("cmd")


# --------------------------------------------------------------------------- schema
@pytest.mark.parametrize("v", [0, 2, True, 1.0, "1", None])
def test_unknown_version(v):
    d = raw("cmd")
    d["v"] = v
    rejects("cmd", pack(d), "version")
    del d["v"]
    rejects("cmd", pack(d), "version")


def test_unknown_or_wrong_kind():
    rejects("cmd", M.encode(example("clock")), "kind")
    rejects("cmd", M.encode(example("status")), "msgpack")  # too many fields for a cmd
    d = raw("cmd")
    d["k"] = "launch"
    rejects("cmd", pack(d), "kind")
    with pytest.raises(M.DecodeError):
        M.decode("launch", M.encode(example("cmd")))


@pytest.mark.parametrize("kind", M.KINDS)
def test_missing_and_extra_fields(kind):
    d = raw(kind)
    for name in d:
        if name not in ("v", "k"):
            rejects(kind, pack({n: x for n, x in d.items() if n != name}), "missing")
    rejects(kind, pack({**{n: x for n, x in d.items() if n != "tick"}, "tock": 1}))
    arrays = [n for n, x in d.items() if isinstance(x, dict)]
    for name in arrays:
        rejects(kind, pack({**d, name: {**d[name], "order": "C"}}), "extra")


@pytest.mark.parametrize("field, value, reason", [
    ("v_mps", "0.4", "type"),  # str for float
    ("v_mps", True, "type"),  # bool is not a number here
    ("v_mps", None, "type"),
    ("tick", 7.0, "type"),  # float for int
    ("tick", True, "type"),  # bool for int
    ("seq", "3", "type"),
    ("agent_id", False, "type"),
    ("tick", -1, "range"),
    ("tick", 2**64 - 1, "range"),
    ("compute_s", -0.1, "range"),
    ("agent_id", 0, "range"),
    ("agent_id", 9, "range"),  # unknown agent: > max_agents
    ("v_mps", 1e9, "range"),
    ("v_mps", math.nan, "nonfinite"),
    ("w_radps", math.inf, "nonfinite"),
    ("compute_s", -math.inf, "nonfinite"),
])
def test_cmd_bad_fields(field, value, reason):
    d = raw("cmd")
    d[field] = value
    rejects("cmd", pack(d), reason)


def test_int_accepted_as_float():
    d = raw("cmd")
    d["v_mps"] = 1
    out = M.decode("cmd", pack(d), LIM)
    assert out.v_mps == 1.0 and type(out.v_mps) is float


@pytest.mark.parametrize("kind, field, value", [
    ("clock", "sim_time_s", math.nan), ("clock", "tick", "7"),
    ("vl_state", "progress", 1.5), ("vl_state", "goal_reached", 1),
    ("vl_state", "stamp_s", math.inf), ("vl_plan", "expanded", -1),
    ("vl_plan", "length_m", math.nan), ("sensors", "angle_min_rad", 7.0),
    ("sensors", "angle_increment_rad", math.nan), ("sensors", "stamp_s", -1.0),
    ("status", "mode", "berserk"), ("status", "mode", b"avoid"), ("status", "n_particles", -1),
    ("status", "n_particles", 10**8), ("status", "e_x", math.inf), ("status", "steer_rad", 9.0),
    ("truth", "collisions", [[5, "map"]]), ("truth", "collisions", [[0, "wall"]]),
    ("truth", "collisions", [[0, "map"], [0, "robot"]]), ("truth", "collisions", [[True, "map"]]),
    ("truth", "collisions", "none"),
])
def test_bad_scalar_fields(kind, field, value):
    d = raw(kind)
    d[field] = value
    rejects(kind, pack(d))


def test_agent_id_must_match_the_key():
    rejects("sensors", M.encode(example("sensors")), "agent", agent_id=3)
    rejects("cmd", M.encode(example("cmd")), "agent", agent_id=1)


# --------------------------------------------------------------------------- arrays
def with_array(kind, name, **change):
    d = raw(kind)
    d[name] = {**d[name], **change}
    return pack(d)


@pytest.mark.parametrize("kind, name", [
    ("vl_state", "pose"), ("vl_state", "twist"), ("vl_plan", "waypoints"),
    ("sensors", "ranges_m"), ("sensors", "odom_pose"), ("sensors", "wheel_speeds_radps"),
    ("status", "pose_est"), ("status", "cov"), ("status", "neighbours"), ("truth", "poses"),
    ("truth", "twists"), ("truth", "alive"),
])
def test_array_mismatches(kind, name):
    a = raw(kind)[name]
    other = "<f8" if a["dtype"] != "<f8" else "<f4"
    rejects(kind, with_array(kind, name, dtype=other), "array")
    rejects(kind, with_array(kind, name, dtype=">" + a["dtype"][1:]), "array")  # big-endian
    early = ("array", "msgpack")  # a longer list or bin than the topic allows stops in msgpack
    rejects(kind, with_array(kind, name, shape=[*a["shape"], 1]), early)  # extra dim
    rejects(kind, with_array(kind, name, shape=[2**40] + a["shape"][1:]), "array")
    rejects(kind, with_array(kind, name, shape=[-1] + a["shape"][1:]), "array")
    rejects(kind, with_array(kind, name, data=a["data"][:-1]), "array")  # short by one byte
    rejects(kind, with_array(kind, name, data=a["data"] + b"\0" * 8), early)
    rejects(kind, with_array(kind, name, data=list(a["data"])), ("type", "msgpack"))  # list
    rejects(kind, with_array(kind, name, shape=[3.0]), "type")
    d = raw(kind)
    d[name] = list(np.frombuffer(a["data"], a["dtype"]).tolist())  # a msgpack list, not bytes
    rejects(kind, pack(d), ("type", "msgpack"))


def _sensors_with(ranges) -> bytes:
    s = example("sensors")
    return M.encode(SensorFrame(s.agent_id, s.tick, s.stamp_s, s.angle_min_rad,
                                s.angle_increment_rad, np.asarray(ranges, np.float32),
                                s.odom_pose, s.wheel_speeds_radps))


def test_lidar_ranges_allow_inf_and_nan_only():
    assert M.decode("sensors", _sensors_with([np.inf, np.nan, 0.0, 5.0]), LIM)
    rejects("sensors", _sensors_with([1.0, -np.inf]), "range")
    rejects("sensors", _sensors_with([1.0, -0.5]), "range")
    rejects("sensors", _sensors_with([]), "array")  # at least one beam


@pytest.mark.parametrize("kind, name, bad", [
    ("vl_state", "pose", [1.0, np.nan, 0.0]), ("vl_state", "twist", [np.inf, 0.0]),
    ("vl_state", "pose", [0.0, 0.0, 7.0]), ("vl_state", "pose", [1e7, 0.0, 0.0]),
    ("sensors", "odom_pose", [0.0, 0.0, -np.inf]), ("sensors", "wheel_speeds_radps", [np.nan, 1]),
    ("vl_plan", "waypoints", [[0.0, np.nan]]), ("status", "neighbours", [[np.inf, 0.0]]),
    ("status", "cov", [[1, 0, 0], [0.5, 1, 0], [0, 0, 1]]),  # not symmetric
    ("status", "cov", [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]),  # negative variance
    ("status", "cov", np.full((3, 3), np.nan)),
    ("truth", "poses", np.full((3, 3), np.nan)), ("truth", "twists", np.full((3, 2), 1e9)),
])
def test_bad_array_values(kind, name, bad):
    dtype = raw(kind)[name]["dtype"]
    a = np.asarray(bad, dtype=dtype)
    rejects(kind, with_array(kind, name, shape=list(a.shape), data=a.tobytes()))


def test_truth_arrays_must_agree_and_bools_be_0_or_1():
    rejects("truth", with_array("truth", "alive", shape=[2], data=b"\x01\x01"), "array")
    rejects("truth", with_array("truth", "alive", data=b"\x01\x02\x00"), "value")
    big = np.zeros((9, 3))  # more robots than max_agents
    # the bin limit (24 bytes x max_agents) stops it before the shape check
    rejects("truth", with_array("truth", "poses", shape=[9, 3], data=big.tobytes()), "msgpack")


def test_status_neighbours_may_be_empty():
    s = example("status")
    empty = AgentStatus(s.agent_id, s.tick, s.pose_est, s.cov, s.e_x, s.e_y, s.mode,
                        s.n_particles, np.zeros((0, 2)), s.steer_rad, s.compute_s)
    assert M.decode("status", M.encode(empty), LIM).neighbours.shape == (0, 2)


def test_decode_error_carries_topic_and_reason():
    e = rejects("cmd", b"\xc1", "msgpack")
    assert "cmd" in str(e) and e.detail


def test_truth_latency_must_be_nan_or_non_negative():
    bad = TruthFrame(1, 0.1, np.zeros((2, 3)), np.zeros((2, 2)), np.ones(2, bool), [],
                     np.array([-1.0, 0.5]), 0)
    with pytest.raises(M.DecodeError, match="latency"):
        M.decode("truth", M.encode(bad))
    worse = TruthFrame(1, 0.1, np.zeros((2, 3)), np.zeros((2, 2)), np.ones(2, bool), [],
                       np.array([0.1, 0.5]), 3)
    with pytest.raises(M.DecodeError, match="deadline_misses"):
        M.decode("truth", M.encode(worse))
