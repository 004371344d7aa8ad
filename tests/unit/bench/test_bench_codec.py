"""``dfcoa-net bench codec``: every message a tick carries, decoded as the fleet decodes it, in
a table with the bare-unpack baseline beside it; a wrong scenario is a one-line error."""

from __future__ import annotations

from typer.testing import CliRunner

from dfcoa_net.bench.codec import BIG_FLEET, hot_path_messages, run_codec_bench
from dfcoa_net.cli import app
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.net import messages

runner = CliRunner()


def test_the_messages_are_a_tick_s_with_the_scenario_s_shapes():
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    msgs = dict(hot_path_messages(sc))
    kinds = {type(m).__wire__.kind for m in msgs.values()}
    assert kinds == {"clock", "vl_state", "sensors", "cmd", "status", "truth"}
    assert len(msgs[f"sensors ({sc.lidar.num_beams} beams)"].ranges_m) == sc.lidar.num_beams
    assert len(msgs[f"truth ({sc.formation.n_agents} robots)"].poses) == sc.formation.n_agents
    assert len(msgs[f"truth ({BIG_FLEET} robots)"].poses) == BIG_FLEET


def test_rows_time_the_payloads_the_fleet_sends():
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    rows = run_codec_bench(sc, calls=10, repeats=1)
    sent = hot_path_messages(sc)
    assert [r["message"] for r in rows] == [label for label, _ in sent]
    for r, (_label, msg) in zip(rows, sent, strict=True):
        assert r["bytes"] == len(messages.encode(msg))
        assert r["decode_us"] > 0 and r["unpack_us"] > 0


def test_the_command_prints_a_row_per_message_and_refuses_a_wrong_scenario(tmp_path):
    res = runner.invoke(app, ["bench", "codec", "--calls", "10", "--repeats", "1"])
    assert res.exit_code == 0, res.output
    names = [ln.split("│")[1].strip() for ln in res.output.splitlines() if ln.startswith("│")]
    assert names[0] == "clock" and "truth (64 robots)" in names and len(names) == 7
    res = runner.invoke(app, ["bench", "codec", str(tmp_path / "nope.toml")])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error: "), res.output
