"""latency.hlog is HdrHistogram's interval log: written here, read by the hdrhistogram package."""

from __future__ import annotations

from hdrh.histogram import HdrHistogram
from hdrh.log import HistogramLogReader

from dfcoa_net.metrics.latency import LatencyBook
from dfcoa_net.rundir.hlog import HlogWriter, read_hlog


def _payload(values_ms):
    book = LatencyBook()
    for v in values_ms:
        book.record_ms("m", v)
    return book.take()[0].payload


def test_intervals_read_back_with_hdrhistograms_own_reader(tmp_path):
    base = 1_800_000_000.0
    w = HlogWriter(tmp_path / "latency.hlog", base)
    w.write("control_loop.world", base + 0, base + 10, 50.0, _payload([5.0] * 99 + [50.0]))
    w.write("vl_receipt.agent2", base + 10, base + 20, 3.0, _payload([1.0, 2.0, 3.0]))
    w.close()
    reader = HistogramLogReader(str(tmp_path / "latency.hlog"), HdrHistogram(1, 60_000_000, 3))
    first = reader.get_next_interval_histogram()
    second = reader.get_next_interval_histogram()
    assert reader.get_next_interval_histogram() is None
    reader.close()
    assert first.get_tag() == "control_loop.world" and first.get_total_count() == 100
    assert abs(first.get_start_time_stamp() / 1000.0 - base) < 1e-3
    assert abs(first.get_value_at_percentile(99.5) / 1000.0 - 50.0) < 0.1
    assert second.get_tag() == "vl_receipt.agent2" and second.get_total_count() == 3
    ivs = read_hlog(tmp_path / "latency.hlog")
    assert [(iv.metric, iv.source) for iv in ivs] == [("control_loop", "world"),
                                                       ("vl_receipt", "agent2")]
    assert abs(ivs[1].end_s - (base + 20)) < 1e-3


def test_a_restarted_writer_appends_on_the_same_base(tmp_path):
    path = tmp_path / "latency.hlog"
    HlogWriter(path, 1000.0).close()
    w = HlogWriter(path, 5000.0)  # a restarted recorder: the file's own base wins
    w.write("tick.world", 1010.0, 1020.0, 1.0, _payload([1.0]))
    w.close()
    assert path.read_text().count("#[BaseTime:") == 1
    (iv,) = read_hlog(path)
    assert abs(iv.start_s - 1010.0) < 1e-3
