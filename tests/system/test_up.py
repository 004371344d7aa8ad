"""``dfcoa-net up``: the whole fleet as separate OS processes over a real Zenoh router.

The lockstep run must reproduce the in-process reference run: every figure of metrics.json
equal to 1e-9 (only the mode differs). That is the proof that the network layer changes
nothing. Every process is started and stopped by the supervisor by its own pid; each subprocess
wait here has a timeout.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader
from netutil import (
    RouterProc,
    ctrl_c_when,
    free_port,
    metric_differences,
    run_cli,
    slow_scenario1,
    ticking,
    wait_for,
)

from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.metrics.latency import decode, new_histogram
from dfcoa_net.net import messages
from dfcoa_net.rundir.files import load_recording, scenario_toml
from dfcoa_net.rundir.mcap_log import read_messages
from dfcoa_net.viz import check

TIMEOUT_S = 900



def _secured_router(run_dir, fleet: str, n_agents: int) -> dict:
    """What the run's router enforced, from the configuration it ran with (RUN_DIR/zenoh):
    every identity of the fleet a subject, deny by default, credentials checked; and the
    run's private secrets are gone once it ended."""
    cfg = json.loads((run_dir / "zenoh" / "router.json").read_text())
    acl = cfg["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    users = {u for s in acl["subjects"] for u in s.get("usernames") or []}
    assert users >= {"world", "leader", "recorder", "supervisor",
                     *(f"agent-{i}" for i in range(1, n_agents + 1))}
    assert all(f"dfcoa/{fleet}/" in k or k.startswith("dfcoa-routers")
               for r in acl["rules"] for k in r["key_exprs"])
    usrpwd = cfg["transport"]["auth"]["usrpwd"]
    assert usrpwd["dictionary_file"] and usrpwd["password"] in (None, "(secret)")
    assert not os.path.exists(usrpwd["dictionary_file"])  # removed with the run
    assert "Security" not in (run_dir / "report.md").read_text()  # only --insecure says so
    return cfg


@pytest.mark.slow
@pytest.mark.parametrize("scenario,links", [("scenario1", "usrpwd"), ("scenario2", "tls")])
def test_lockstep_up_equals_simulate(scenario, links, tmp_path):
    """Secured by default (credentials per process, the router's ACL), and over mutual TLS:
    the figures are the in-process run's, bit for bit."""
    up = run_cli("up", "--agents", "4", "--scenario", scenario, "--out", str(tmp_path / "up"),
                 "--fleet", f"eq-{scenario}", *(["--tls"] if links == "tls" else []),
                 cwd=tmp_path)
    assert up.returncode == 0, up.stdout[-3000:] + up.stderr[-3000:]
    cfg = _secured_router(tmp_path / "up", f"eq-{scenario}", 4)
    assert cfg["listen"]["endpoints"][0].startswith("tls/" if links == "tls" else "tcp/")
    if links == "tls":
        assert cfg["transport"]["link"]["tls"]["enable_mtls"] is True
    sim = run_cli("simulate", scenario, "--out", str(tmp_path / "sim"), "--no-plots", cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr[-2000:]
    a = json.loads((tmp_path / "up" / "metrics.json").read_text())
    b = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert a["mode"] == "lockstep" and b["mode"] == "simulate"
    assert list(metric_differences(a, b)) == [(".mode", "lockstep", "simulate")]
    assert a["goal_reached"] and a["collisions"] == 0 and a["ticks"] > 800
    # the world timed every answer: sensors(k) published -> cmd(k) received, no misses
    rec = load_recording(tmp_path / "up" / "arrays.npz")
    assert np.isfinite(rec.latency_ms).all() and (rec.latency_ms > 0).all()
    assert a["deadline_misses"] == 0 and a["agent_compute_ms"]["p50"] > 0
    assert b["latency_ms"] is None and b["agent_compute_ms"] is None
    # metrics.json's latency is the world's own HdrHistograms of the control loop, as they
    # are in run.mcap: every interval added up gives exactly its percentiles
    total, n = new_histogram(), 0
    for _topic, kind, _t, payload in read_messages(tmp_path / "up" / "run.mcap"):
        if kind == "hdr":
            m = messages.decode("hdr", payload)
            if m.metric == "control_loop":
                total.add(decode(m.histogram))
                n += m.count
    assert n >= 4 * a["ticks"] - 8  # every agent's answer to every tick (the last may miss)
    assert a["latency_ms"]["p99"] == pytest.approx(total.get_value_at_percentile(99) / 1000)
    assert a["latency_ms"]["max"] == pytest.approx(total.get_max_value() / 1000)
    # every process ran as its own OS process, each with its log, forked from the fork server
    logs = sorted(p.stem for p in (tmp_path / "up" / "logs").glob("*.log"))
    assert logs == ["agent1", "agent2", "agent3", "agent4", "leader", "recorder", "router",
                    "world", "zygote"]
    # (the decentralisation invariant is asked of the router: test_decentralisation.py)
    assert (tmp_path / "up" / "plots" / "trajectories.png").exists()
    # the recording in Foxglove's schemas: every message decodes with the schema in the file,
    # the map, every robot, its scan and estimate, at simulated time (replays at real pace)
    channels = {c["topic"]: c for c in check.channels(tmp_path / "up" / "run.mcap")}
    assert all(c["decoded"] == c["messages"] for c in channels.values())
    assert channels["/map"]["schema"] == "foxglove.Grid" and channels["/map"]["messages"] == 1
    for i in range(1, 5):
        assert channels[f"/ugv{i}/scan"]["schema"] == "foxglove.LaserScan"
        assert channels[f"/ugv{i}/scan"]["messages"] == a["ticks"]
        assert channels[f"/ugv{i}/estimate"]["messages"] == a["ticks"]
    assert channels["/metrics"]["messages"] == channels["/fleet"]["messages"] == a["ticks"]
    with open(tmp_path / "up" / "run.mcap", "rb") as fh:
        stats = make_reader(fh).get_summary().statistics
    assert stats.message_end_time == pytest.approx((a["ticks"] - 1) * 0.1e9, abs=0.15e9)
    drawn = check.snapshot(tmp_path / "up" / "run.mcap", 30.0, tmp_path / "snap.png")
    assert drawn["robots"] == drawn["scans"] == drawn["slots"] == 4 and drawn["scan_points"]
    # the report rebuilds metrics.json from the MCAP recording alone: a directory holding
    # nothing else gets back its scenario and its figures
    alone = tmp_path / "alone"
    alone.mkdir()
    (tmp_path / "up" / "run.mcap").rename(alone / "run.mcap")
    rep = run_cli("report", str(alone), cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr[-2000:]
    again = json.loads((alone / "metrics.json").read_text())
    assert again == a


@pytest.mark.slow
def test_two_hosts_two_linked_routers_over_mutual_tls(tmp_path):
    """Host 1: router A + world, leader, recorder. Host 2: router B + 4 agents. The routers
    link over mutual TLS with certificates from the fleet's CA (dfcoa-net secrets init), each
    checking the other's certificate and every client's credentials."""
    import psutil

    secrets = tmp_path / "secrets"
    made = run_cli("secrets", "init", str(secrets), "--agents", "4", "--fleet", "twohosts",
                   "--router", "a=127.0.0.1,localhost", "--router", "b=127.0.0.1,localhost",
                   cwd=tmp_path)
    assert made.returncode == 0, made.stderr
    a_tls = free_port()
    a = RouterProc(free_port(), ["--listen", f"tls/127.0.0.1:{a_tls}"], secrets=secrets,
                   name="a", fleet="twohosts")
    b = RouterProc(free_port(), ["--connect", f"tls/127.0.0.1:{a_tls}"], secrets=secrets,
                   name="b", fleet="twohosts")
    try:
        common = ["--agents", "4", "--scenario", "scenario1", "--fleet", "twohosts",
                  "--secrets", str(secrets)]
        host1 = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "up", *common, "--connect", a.endpoint,
             "--only", "world,leader,recorder", "--out", str(tmp_path / "host1")],
            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        host2 = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "up", *common, "--connect", b.endpoint,
             "--only", "agents:1-4", "--out", str(tmp_path / "host2")],
            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            # the link between the routers: router B's only connection to router A is to its
            # TLS port (asked of the operating system)
            def to_a() -> set[int]:
                return {c.raddr.port for c in psutil.Process(b.proc.pid).net_connections("tcp")
                        if c.raddr and c.raddr.port in (a.port, a_tls)}

            wait_for(lambda: bool(to_a()), 30.0)
            linked = to_a()
            out1, err1 = host1.communicate(timeout=TIMEOUT_S)
            out2, err2 = host2.communicate(timeout=TIMEOUT_S)
        finally:
            for p in (host1, host2):
                if p.poll() is None:
                    p.kill()
                    p.wait(timeout=30)
        assert host1.returncode == 0, out1[-3000:] + err1[-2000:]
        assert host2.returncode == 0, out2[-3000:] + err2[-2000:]
    finally:
        b.stop()
        a.stop()
    assert linked == {a_tls}
    assert sorted(p.stem for p in (tmp_path / "host2" / "logs").glob("*.log")) == [
        "agent1", "agent2", "agent3", "agent4", "zygote"]
    sim = run_cli("simulate", "scenario1", "--out", str(tmp_path / "sim"), "--no-plots",
                  cwd=tmp_path)
    assert sim.returncode == 0
    got = json.loads((tmp_path / "host1" / "metrics.json").read_text())
    ref = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert list(metric_differences(got, ref)) == [(".mode", "lockstep", "simulate")]


@pytest.mark.slow
def test_ctrl_c_stops_the_fleet_and_keeps_a_readable_recording(tmp_path):
    # a leader at 0.03 m/s cannot finish before the SIGINT, which comes 3 s after tick 0
    slow = slow_scenario1(tmp_path)
    run = tmp_path / "up"
    proc = subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", "up", "--agents", "4",
                             "--scenario", str(slow), "--out", str(run), "--fleet", "ctrlc"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert wait_for(lambda: ticking(run), 120.0)
    except BaseException:
        proc.kill()
        proc.wait(timeout=30)
        raise
    out, err = ctrl_c_when(proc, run / "run.mcap", 3.0)  # some ticks
    assert proc.returncode == 130, out[-3000:] + err[-2000:]
    pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", out)]
    assert len(pids) == 8  # router, recorder, leader, 4 agents, world
    for pid in pids:  # every process of the fleet is gone
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    m = json.loads((run / "metrics.json").read_text())
    assert 0 < m["ticks"] < 12000 and m["collisions"] == 0 and not m["goal_reached"]
    assert m["interrupted"] and "interrupted" in m["verdict"]["codes"]
    assert "interrupted before the end" in (run / "report.md").read_text()
    rep = run_cli("report", str(run), cwd=tmp_path)  # the MCAP alone still rebuilds it
    assert rep.returncode == 0, rep.stderr[-2000:]
    assert json.loads((run / "metrics.json").read_text())["interrupted"]


@pytest.mark.slow
def test_realtime_mode_keeps_pace_and_times_every_tick(tmp_path):
    # 4x real time on a 40 s stretch of scenario 2: the world paces itself, applies the newest
    # commands, and counts an answer that misses its period
    scen = tmp_path / "short.toml"
    sc, _ = load_scenario(resolve_scenario("scenario2"))
    scen.write_text(scenario_toml(sc.with_overrides(duration_s=40.0)))
    up = run_cli("up", "--agents", "4", "--scenario", str(scen), "--mode", "realtime",
              "--speed", "4", "--out", str(tmp_path / "rt"), "--fleet", "rt", cwd=tmp_path)
    m = json.loads((tmp_path / "rt" / "metrics.json").read_text())
    # 40 s do not reach the goal: the one failure of the verdict, and so exit 1
    assert up.returncode == 1 and m["verdict"]["codes"] == ["duration"], up.stdout[-3000:]
    assert m["mode"] == "realtime" and m["ticks"] == 400 and m["collisions"] == 0
    # the accounting, whatever the machine's load (how many miss is the benchmark's to say):
    # every tick, each of the 4 live agents is either timed (an answer within its period) or
    # counted as a miss, never both, never neither
    rec = load_recording(tmp_path / "rt" / "arrays.npz")
    timed = np.isfinite(rec.latency_ms).sum(axis=1)
    assert (timed + rec.deadline_misses == 4).all()
    assert m["deadline_misses"] == int(rec.deadline_misses.sum())
    assert (rec.latency_ms[np.isfinite(rec.latency_ms)] > 0).all()
    # a miss holds the agent's newest command: the UGV keeps moving instead of stopping dead
    missed = np.flatnonzero(rec.deadline_misses > 0)
    assert all(np.abs(rec.twists[k]).sum() > 0 for k in missed if k > 0)
    # every tick of the clock was published and recorded, in order, once
    ticks = [messages.decode("clock", p).tick
             for _topic, kind, _t, p in read_messages(tmp_path / "rt" / "run.mcap")
             if kind == "clock"]
    assert ticks == list(range(400))


@pytest.mark.slow
def test_a_slow_realtime_run_keeps_every_agent_in_the_loop(tmp_path):
    """0.1x: a tick every second, twice the wall time of the 0.5 s timeouts. The agents count
    as present every tick (the world waits for them), none sends a stop between two ticks, and
    every tick is commanded (before, each agent sent a stop between any two ticks; at 0.05x the
    world also counted all four absent after tick 0)."""
    scen = tmp_path / "short.toml"
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    scen.write_text(scenario_toml(sc.with_overrides(duration_s=0.8)))
    up = run_cli("up", "--agents", "4", "--scenario", str(scen), "--mode", "realtime",
                 "--speed", "0.1", "--out", str(tmp_path / "slow"), "--fleet", "slow",
                 cwd=tmp_path, timeout_s=TIMEOUT_S)
    m = json.loads((tmp_path / "slow" / "metrics.json").read_text())
    assert m["ticks"] == 8 and m["verdict"]["codes"] == ["duration"], up.stdout[-3000:]
    rec = load_recording(tmp_path / "slow" / "arrays.npz")
    assert rec.alive.all()
    assert np.abs(rec.twists[1:]).sum(axis=(1, 2)).min() > 0  # commanded on every tick
    for i in range(1, 5):
        assert "stop sent" not in (tmp_path / "slow" / "logs" / f"agent{i}.log").read_text()


@pytest.mark.slow
def test_lockstep_up_with_an_adapting_formation_equals_simulate(tmp_path):
    """The shape the leader announces (scale, column) reaches every agent process and the
    recorder exactly as in the one-process run: a door 1.3 m wide files the fleet through."""
    from dfcoa_net.config import MapConfig, Scenario

    sc = Scenario(name="door", start=(4.0, 10.0), goal=(36.0, 10.0), duration_s=200.0,
                  goal_wait_s=60.0,
                  formation={"adapt": True}, leader={"plan_inflation_m": 0.45},
                  map=MapConfig(width_m=40.0, height_m=20.0, rects=[
                      (18.0, 0.0, 22.0, 9.35), (18.0, 10.65, 22.0, 20.0)]))
    path = tmp_path / "door.toml"
    path.write_text(scenario_toml(sc))
    up = run_cli("up", str(path), "--out", str(tmp_path / "up"), "--fleet",
                 "door", cwd=tmp_path)
    assert up.returncode == 0, up.stdout[-3000:] + up.stderr[-3000:]
    sim = run_cli("simulate", str(path), "--out", str(tmp_path / "sim"), "--no-plots",
                  cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr[-2000:]
    a = json.loads((tmp_path / "up" / "metrics.json").read_text())
    b = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert list(metric_differences(a, b)) == [(".mode", "lockstep", "simulate")]
    shape = load_recording(tmp_path / "up" / "arrays.npz").vl_shape
    assert shape[:, 1].max() == pytest.approx(1.0)  # the fleet did file into a column


@pytest.mark.slow
def test_the_python_api_runs_the_networked_fleet_as_up_does(tmp_path):
    """``dfcoa_net.up`` from Python: the lockstep fleet of processes, secured by default,
    gives the figures ``dfcoa_net.simulate`` gives."""
    import dfcoa_net as dn

    sc = dn.load_scenario("scenario1", duration_s=20.0)
    lines: list[str] = []
    net = dn.up(sc, out=tmp_path / "up", fleet="api", echo=lines.append)
    ref = dn.simulate(sc)
    assert net.rc == 1 and net.run_dir == tmp_path / "up"  # 20 s: the time cap, as simulate
    assert list(metric_differences(net.metrics, ref.metrics)) == [(".mode", "lockstep", "simulate")]
    assert any("world (pid" in line for line in lines)
    assert (tmp_path / "up" / "zenoh" / "router.json").exists()  # secured: its ACL written


@pytest.mark.slow
def test_a_host_started_from_another_scenario_refuses_to_join(tmp_path):
    """Two hosts on one router: the world's from scenario 1, the agents' from a copy with
    another goal. The agents refuse before they declare themselves (their log says why, their
    up says it failed); the world's host never starts ticking."""
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    other = tmp_path / "other.toml"
    other.write_text(scenario_toml(sc.with_overrides(goal=(30.0, 14.0))))
    router = RouterProc(free_port())
    common = ["--agents", "4", "--fleet", "mismatch", "--insecure", "--connect", router.endpoint]
    host1 = subprocess.Popen(
        [sys.executable, "-m", "dfcoa_net.cli", "up", "scenario1", *common, "--only",
         "world,leader,recorder", "--out", str(tmp_path / "host1")],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        host2 = run_cli("up", str(other), *common, "--only", "agents:1-4", "--out",
                        str(tmp_path / "host2"), cwd=tmp_path, timeout_s=TIMEOUT_S)
    finally:
        host1.kill()
        host1.communicate(timeout=60)
        router.stop()
    out = host2.stdout + host2.stderr
    assert host2.returncode != 0 and "Traceback" not in out, out[-3000:]
    # the first agent to hear the world ends its host's run: the others may be stopped before
    # they hear it (CI once stopped agent1 with an empty log)
    logs = [p.read_text() for p in sorted((tmp_path / "host2" / "logs").glob("agent*.log"))]
    refused = [log for log in logs if "is not the mission the world runs" in log]
    assert refused and all("same scenario file" in log for log in refused), logs
    # up shows the failing agent's log (its console may wrap the line)
    assert "is not the mission the world runs" in " ".join(out.split())
    assert not ticking(tmp_path / "host1")
