"""A soak's recording in segments: each a whole MCAP file, the oldest let go beyond the cap."""

from __future__ import annotations

import time

from smallworld import small_grid, small_scenario

from dfcoa_net.fleet import fleet_setup
from dfcoa_net.net import keys, messages
from dfcoa_net.recorder.sink import Sink
from dfcoa_net.recorder.soak import SoakFiles, soak_segments
from dfcoa_net.rundir.mcap_log import read_messages, read_metadata
from dfcoa_net.state import Clock


def test_segments_rotate_are_readable_alone_and_the_cap_keeps_the_newest(tmp_path):
    sc = small_scenario().with_overrides(**{"soak.keep_segments": 2, "soak.segment_mb": 1.0,
                                            "soak.segment_s": 600.0})
    setup = fleet_setup(sc, small_grid(sc))
    files = SoakFiles(tmp_path, sc, small_grid(sc), setup.offsets, setup.plan)
    first, drop = files.next_segment()
    assert first.name == "run-0000.mcap" and drop == []
    sink = Sink(tmp_path, first, 0.01)
    sink.describe("dfcoa.run", {"scenario": sc.name})
    tick = 0
    for _segment in range(4):
        for _ in range(20):
            sink.write(keys.clock("f"), "clock", messages.encode(Clock(tick, tick * 0.1, 1.0)))
            tick += 1
        # due when 10 minutes old or 1 MB big
        assert files.segment_due(sink.opened_at - 600.0, 0)
        assert files.segment_due(time.monotonic(), 1_000_000)
        sink.rotate(*files.next_segment())
    sink.close({"invalid_messages": 0})
    files.close()
    names = [p.name for p in soak_segments(tmp_path)]
    assert names == ["run-0003.mcap", "run-0004.mcap"]  # the newest two, the last one open
    ticks = [messages.decode("clock", p).tick
             for _t, _k, _ns, p in read_messages(tmp_path / "run-0003.mcap")]
    assert ticks == list(range(60, 80))  # a whole segment, on its own
    assert read_metadata(tmp_path / "run-0004.mcap")["dfcoa.run"]["scenario"] == sc.name
    assert not files.segment_due(time.monotonic(), 0)  # neither old nor big
