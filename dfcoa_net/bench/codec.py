"""Benchmark: the wire codec on the messages of every tick (docs/design.md section 2).

Owns ``run_codec_bench`` and ``codec_table``; ``dfcoa-net bench codec`` runs it. Each hot-path
message (the world's sensors and truth, the agent's command and status, the leader's VL state,
the clock) is built with a scenario's shapes (its beam count, its fleet size, and a 64-robot
truth), then ``messages.encode`` and the strict ``messages.decode`` are timed. The baseline side
by side is a bare ``msgpack.unpackb`` of the same payload: the floor under any decoding, with
no check, no array and no object built; the ratio is what the checks, the array views and the
dataclass cost on top of it. Every figure is the median over ``repeats`` timed batches of
``calls`` calls each, after one untimed batch.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import msgpack
import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.net import messages
from dfcoa_net.state import AgentStatus, Clock, Command, SensorFrame, TruthFrame, VLState

BIG_FLEET = 64  # a truth frame of this many robots too: the world's largest message at scale


def hot_path_messages(scenario: Scenario, big_fleet: int = BIG_FLEET) -> list[tuple[str, object]]:
    """(label, message) for each kind a tick carries, with ``scenario``'s shapes; seeded
    values inside every declared bound."""
    rng = np.random.default_rng(0)
    n, beams = scenario.formation.n_agents, scenario.lidar.num_beams
    pose = np.array([12.5, 7.25, 0.3])
    ranges = rng.uniform(0.2, scenario.lidar.range_max_m, beams).astype(np.float32)
    ranges[::17] = np.inf  # beams without a return, as a scan has

    def truth(k: int) -> TruthFrame:
        poses = np.column_stack([rng.uniform(0, 30, (k, 2)), rng.uniform(-np.pi, np.pi, k)])
        return TruthFrame(10, 1.0, poses, rng.uniform(-1, 1, (k, 2)), np.ones(k, dtype=bool),
                          [], rng.uniform(1, 5, k), 0)

    a = rng.normal(size=(3, 3)) * 0.01
    return [
        ("clock", Clock(10, 1.0, 1.7e9)),
        ("vl_state", VLState(10, 1.0, pose, np.array([0.5, 0.1]), False, 0.25, 0, 1.7e9)),
        (f"sensors ({beams} beams)", SensorFrame(1, 10, 1.0, -np.pi, 2 * np.pi / beams, ranges,
                                                 pose, np.array([4.1, 4.3]))),
        ("cmd", Command(1, 10, 10, 0.5, 0.1, 0.0012)),
        ("status (3 neighbours)", AgentStatus(1, 10, pose, a @ a.T, 0.1, -0.2, "formation",
                                              500, rng.uniform(0, 30, (3, 2)), 0.3, 0.0012)),
        (f"truth ({n} robots)", truth(n)),
        *([(f"truth ({big_fleet} robots)", truth(big_fleet))] if big_fleet != n else []),
    ]


def _median_us(fn: Callable[[], object], calls: int, repeats: int) -> float:
    for _ in range(calls):  # untimed: caches, the codec's compiled decoders
        fn()
    batches = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        batches.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(batches)


def run_codec_bench(scenario: Scenario, calls: int = 2000, repeats: int = 7) -> list[dict]:
    """One row per hot-path message: payload bytes, encode, decode and bare-unpack times."""
    # a receiver of a 64-robot fleet's truth accepts 64 robots
    limits = replace(messages.Limits.of(scenario), max_agents=max(scenario.formation.n_agents,
                                                                  BIG_FLEET))
    rows = []
    for label, msg in hot_path_messages(scenario):
        kind = type(msg).__wire__.kind
        payload = messages.encode(msg)
        messages.decode(kind, payload, limits)  # a message the codec refuses is a bug here
        enc = _median_us(lambda m=msg: messages.encode(m), calls, repeats)
        dec = _median_us(lambda k=kind, p=payload: messages.decode(k, p, limits), calls, repeats)
        bare = _median_us(lambda p=payload: msgpack.unpackb(p), calls, repeats)
        rows.append({"message": label, "bytes": len(payload), "encode_us": enc,
                     "decode_us": dec, "unpack_us": bare, "ratio": dec / bare})
    return rows


def codec_table(rows: list[dict], calls: int, repeats: int):
    from dfcoa_net.tables import TextTable, align_figures

    cells = [(r["message"], str(r["bytes"]), f"{r['encode_us']:.1f}", f"{r['decode_us']:.1f}",
              f"{r['unpack_us']:.1f}", f"{r['ratio']:.1f}x") for r in rows]
    return TextTable(("message", "bytes", "encode (us)", "decode, checked (us)",
                      "baseline: bare unpack (us)", "decode / unpack"), cells,
                     title=f"wire codec, median of {repeats} x {calls} calls",
                     caption="decode: every check of the declaration, arrays as read-only "
                             "views, the message's dataclass; the baseline only unpacks",
                     align=align_figures(6))
