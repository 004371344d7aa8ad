"""The fleet's own failure modes (docs/design.md sections 8-9): nothing lost under load, no hang
on a full disk, no orphan when the supervisor dies, no green verdict for a broken mission.

Every test runs the real processes; every process it starts is stopped by its own pid; every
wait is bounded; timings are printed for the record, never asserted as rates.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from netutil import RouterProc, free_port, run_cli, slow_scenario1, ticking, wait_for

from dfcoa_net.config import NetworkConfig
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.net import keys
from dfcoa_net.net.session import FleetSession
from dfcoa_net.rundir.files import load_recording, scenario_toml

# wall-clock figures exist only where there is a network; everything else must be equal
WALL_CLOCK = {"latency_ms", "agent_compute_ms", "mode"}


def _popen(*args: str, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "dfcoa_net.cli", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.kill()
    out, _ = proc.communicate(timeout=60)
    return out or ""


def _pids(text: str) -> dict[str, int]:
    """The processes ``up`` says it started: name -> pid."""
    flat = " ".join(text.split())
    return {m[1]: int(m[2]) for m in re.finditer(r"(\w[\w-]*) \(pid (\d+)\)", flat)}


def _read_until(proc: subprocess.Popen, pattern: str, timeout_s: float = 180) -> str:
    """The output up to the first line where ``pattern`` (a regex) matches, lines joined: the
    console wraps long lines anywhere, even between a name and its pid."""
    seen, end = "", time.monotonic() + timeout_s
    while not re.search(pattern, " ".join(seen.split())) and time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        seen += line
    return seen


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for every purpose but its parent's bookkeeping
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _policy_scenario(tmp_path, **over):
    sc, _ = load_scenario(resolve_scenario("scenario1"))
    sc = sc.with_overrides(**{"supervisor.restart": "on-failure",
                              "supervisor.restart_backoff_s": 0.5, **over})
    path = tmp_path / "policy.toml"
    path.write_text(scenario_toml(sc))
    return path


# --------------------------------------------------------------------------- under load
@pytest.mark.slow
def test_lockstep_under_cpu_load_equals_simulate_every_time(tmp_path):
    """A busy loop on every core; each lockstep run still equals simulate, and the recorder
    holds every tick the world ran (finding 1). DFCOA_LOAD_RUNS sets the count (CI: 3)."""
    runs = int(os.environ.get("DFCOA_LOAD_RUNS", "3"))
    sim = run_cli("simulate", "scenario1", "--out", str(tmp_path / "sim"), "--no-plots",
                  cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr[-2000:]
    ref = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
               for _ in range(os.cpu_count() or 2)]
    try:
        for i in range(runs):
            out = tmp_path / f"up{i}"
            t0 = time.monotonic()
            up = run_cli("up", "--out", str(out), "--fleet", f"load{i}", cwd=tmp_path)
            assert up.returncode == 0, up.stdout[-3000:]
            got = json.loads((out / "metrics.json").read_text())
            diff = {k for k in set(got) | set(ref) if k not in WALL_CLOCK
                    and got.get(k) != ref.get(k)}
            assert diff == set(), (i, {k: (got.get(k), ref.get(k)) for k in diff})
            rec = load_recording(out / "arrays.npz")
            assert rec.end["last_tick"] + 1 == rec.ticks == got["ticks"]
            assert rec.missing_ticks == [] and rec.end["truth_digest"] == rec.truth_digest
            print(f"run {i}: {time.monotonic() - t0:.1f} s under load, {rec.ticks} ticks")
    finally:
        for b in burners:
            b.kill()
            b.wait(timeout=30)


# --------------------------------------------------------------------------- disk
@pytest.fixture
def tmpfs(tmp_path):
    """A small filesystem of the test's own (CI runs as root)."""
    mounted = []

    def mount(size: str):
        d = tmp_path / f"fs{len(mounted)}"
        d.mkdir()
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
                       check=True, timeout=30)
        mounted.append(d)
        return d

    if os.geteuid() != 0:
        # CI runs as root: there, a missing privilege is a failure, never a quiet skip
        if os.environ.get("CI"):
            pytest.fail("mounting a tmpfs needs root, and CI runs as root")
        pytest.skip("mounting a tmpfs needs root (a developer's non-root machine)")
    try:
        yield mount
    finally:
        for d in mounted:
            subprocess.run(["umount", "-l", str(d)], check=False, timeout=30)


def test_too_little_disk_is_refused_before_the_run(tmp_path, tmpfs):
    fs = tmpfs("2m")
    res = run_cli("up", "--out", str(fs / "run"), cwd=tmp_path, timeout_s=120)
    assert res.returncode == 2 and "MB free at" in res.stderr, res.stderr[-2000:]
    assert list(fs.iterdir()) == []


@pytest.mark.slow
def test_a_disk_that_fills_during_the_run_stops_it_cleanly_within_seconds(tmp_path, tmpfs):
    fs = tmpfs("64m")
    sc, _ = load_scenario(slow_scenario1(tmp_path))
    scen = tmp_path / "slow300.toml"
    scen.write_text(scenario_toml(sc.with_overrides(duration_s=300.0)))
    run = fs / "run"
    up = _popen("up", "--scenario", str(scen), "--out", str(run), "--fleet", "diskfull",
                cwd=tmp_path)
    try:
        assert wait_for(lambda: ticking(run) or up.poll() is not None, 180)
        time.sleep(2.0)
        free = os.statvfs(fs).f_bavail * os.statvfs(fs).f_frsize
        with open(fs / "filler", "wb") as fh:  # leave about 1 MB: below the recorder's reserve
            fh.write(b"\0" * max(free - 1_000_000, 0))
        t_full = time.monotonic()
        out, _ = up.communicate(timeout=300)
        took = time.monotonic() - t_full
    finally:
        text = _stop(up)
    out = (out or "") + text
    print(f"clean exit {took:.1f} s after the disk filled")
    assert up.returncode == 1 and f"disk full at {run}" in " ".join(out.split()), out[-3000:]
    m = json.loads((run / "metrics.json").read_text())
    assert m["ticks"] > 0 and not m["verdict"]["ok"]
    assert (run / "report.md").read_text().startswith("**Verdict: FAIL")
    from mcap.reader import make_reader  # the stock reader, with its summary

    with open(run / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        n = sum(1 for _ in reader.iter_messages())
        assert reader.get_summary() is not None and n > 0
    assert not (run / ".disk-reserve").exists()


# --------------------------------------------------------------------------- orphans
@pytest.mark.slow
def test_sigkill_of_up_leaves_nothing_running(tmp_path):
    run = tmp_path / "run"
    up = _popen("up", "--scenario", str(slow_scenario1(tmp_path)), "--out", str(run),
                "--fleet", "orphans", cwd=tmp_path)
    try:
        pids = _pids(_read_until(up, r"world \(pid \d+\)"))
        assert len(pids) == 8, pids  # router, recorder, leader, 4 agents, world
        assert wait_for(lambda: ticking(run), 180)
        up.kill()  # SIGKILL: the supervisor has no chance to stop anyone
        t0 = time.monotonic()
        assert wait_for(lambda: not any(_alive(p) for p in pids.values()), 30), {
            n: p for n, p in pids.items() if _alive(p)}
        print(f"every process gone {time.monotonic() - t0:.1f} s after SIGKILL of up")
    finally:
        _stop(up)
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.slow
def test_a_process_stops_when_its_supervisor_token_goes(tmp_path):
    """The watchdog, without the parent-death signal: an agent started by hand for a
    supervisor id leaves once that supervisor's token has been gone for supervisor_gone_s."""
    router = RouterProc(free_port())
    agent = None
    try:
        net = NetworkConfig(connect=[router.endpoint], fleet="watchdog")
        boss = FleetSession(net)
        boss.declare_alive("supervisor", "boss-1")
        env = {k: v for k, v in os.environ.items() if k != "DFCOA_PARENT_PID"}
        agent = subprocess.Popen(
            [sys.executable, "-m", "dfcoa_net.cli", "agent", "--id", "1", "--insecure",
             "--connect", router.endpoint, "--fleet", "watchdog", "--supervisor", "boss-1"],
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        seen: set = set()
        with FleetSession(net) as probe:
            probe.watch_alive(lambda r, i, up: seen.add((r, i, up)))
            assert wait_for(lambda: ("agent", "1", True) in seen or agent.poll() is not None,
                            120)
            assert agent.poll() is None
            t0 = time.monotonic()
            assert boss.close()
            agent.wait(timeout=60)
            took = time.monotonic() - t0
        print(f"the agent left {took:.1f} s after its supervisor's token went")
        assert agent.returncode == 0 and took >= NetworkConfig().supervisor_gone_s - 1
    finally:
        if agent is not None:
            _stop(agent)
        router.stop()


# --------------------------------------------------------------------------- restarts
def _run_and_kill(tmp_path, name: str, victim: str, *extra: str, **over):
    """Scenario 1 in realtime at 3x with the on-failure policy; ``victim`` is SIGKILLed by its
    pid (a crash, not a scheduled fault) once the world has ticked for a while."""
    out = tmp_path / name
    up = _popen("up", "--scenario", str(_policy_scenario(tmp_path, **over)), "--mode",
                "realtime", "--speed", "3", "--out", str(out), "--fleet", name, *extra,
                cwd=tmp_path)
    seen = text = ""
    try:
        seen = _read_until(up, r"world \(pid \d+\)")
        pid = _pids(seen)[victim]
        assert wait_for(lambda: ticking(out), 180)
        time.sleep(4.0)
        os.kill(pid, signal.SIGKILL)
        text, _ = up.communicate(timeout=600)
    finally:
        text = seen + (text or "") + _stop(up)
    return up.returncode, " ".join(text.split()), out


@pytest.mark.slow
def test_a_router_that_dies_is_restarted_and_the_clients_reconnect(tmp_path):
    rc, text, out = _run_and_kill(tmp_path, "router-dies", "router")
    assert re.search(r"warning: router \(pid \d+\) exited with -9; restarting it", text), text
    m = json.loads((out / "metrics.json").read_text())
    rec = load_recording(out / "arrays.npz")
    # the mission went on to the goal through the new router; what the outage lost is said
    assert rec.end is not None and rec.end["reason"] == "goal" and m["goal_reached"], text
    assert m["collisions"] == 0
    assert rc == (0 if not rec.missing_ticks else 1), (rc, m["verdict"])


@pytest.mark.slow
def test_a_leader_that_dies_is_restarted_as_a_standby_and_takes_over(tmp_path):
    rc, text, out = _run_and_kill(tmp_path, "leader-dies", "leader")
    assert rc == 0, text[-3000:]
    assert re.search(r"warning: leader \(pid \d+\) exited with -9; restarting it", text)
    m = json.loads((out / "metrics.json").read_text())
    assert m["goal_reached"] and m["collisions"] == 0 and m["verdict"]["ok"]
    assert any(e["phase"] == "takeover" for e in load_recording(out / "arrays.npz").events)


@pytest.mark.slow
def test_a_recorder_that_dies_is_restarted_and_the_gap_is_recorded(tmp_path):
    rc, text, out = _run_and_kill(tmp_path, "recorder-dies", "recorder")
    assert rc == 0, text[-3000:]
    assert (out / "run.mcap").exists() and (out / "run.1.mcap").exists()
    rec = load_recording(out / "arrays.npz")
    gap = [e for e in rec.events if e["source"] == "recorder" and e["what"] == "gap"]
    assert len(gap) == 1 and rec.missing_ticks  # the restart took a moment: ticks were lost
    assert all(k < gap[0]["tick"] for k in rec.missing_ticks)
    first = (out / "report.md").read_text().splitlines()[0]
    assert first.startswith("**Verdict: PASS") and "the recorder restarted" in first


@pytest.mark.slow
def test_a_world_that_dies_ends_the_mission_with_a_clear_verdict(tmp_path):
    rc, text, out = _run_and_kill(tmp_path, "world-dies", "world")
    assert rc == 1 and re.search(r"error: world \(pid \d+\) exited with -9", text), text
    assert "restarting it" not in text  # the world is the mission: never restarted
    first = (out / "report.md").read_text().splitlines()[0]
    assert first.startswith("**Verdict: FAIL") and "without its last word" in first


@pytest.mark.slow
def test_agents_gone_is_not_a_success(tmp_path):
    """Two hosts: the world, leader and recorder on one, the agents on the other; the agents'
    host dies (its supervisor SIGKILLed takes its agents along). The world runs on alone to the
    goal: no false green, and no 5 s wait per tick for tokens without traffic."""
    router = RouterProc(free_port())
    common = ["--fleet", "gone", "--connect", router.endpoint, "--insecure"]
    host1 = _popen("up", *common, "--only", "world,leader,recorder", "--out",
                   str(tmp_path / "host1"), cwd=tmp_path)
    host2 = _popen("up", *common, "--only", "agents:1-4", "--out", str(tmp_path / "host2"),
                   cwd=tmp_path)
    text = ""
    try:
        assert wait_for(lambda: ticking(tmp_path / "host1"), 180)
        time.sleep(1.0)
        host2.kill()
        text, _ = host1.communicate(timeout=600)
    finally:
        _stop(host2)
        text = (text or "") + _stop(host1)
        router.stop()
    m = json.loads((tmp_path / "host1" / "metrics.json").read_text())
    assert host1.returncode == 1 and not m["verdict"]["ok"], text[-2000:]
    assert "agents gone at the end: agent1, agent2, agent3, agent4" in m["verdict"]["failures"]
    assert "formation" in m["verdict"]["codes"] or "duration" in m["verdict"]["codes"]
    # each agent was waited for at most once after it went (a miss), not on every tick
    assert m["deadline_misses"] <= 4 * 2


# --------------------------------------------------------------------------- forgeries
@pytest.mark.slow
def test_forged_truth_frames_make_the_verdict_fail(tmp_path):
    """A hostile session publishes truth frames just ahead of the world's clock (0 collisions,
    everyone at the goal); whichever the recorder keeps, the world's digest exposes it."""
    import numpy as np

    from dfcoa_net.net import messages
    from dfcoa_net.state import TruthFrame

    router = RouterProc(free_port())
    fleet = "forged"
    try:
        up = _popen("up", "--fleet", fleet, "--connect", router.endpoint, "--insecure",
                    "--out",
                    str(tmp_path / "up"), cwd=tmp_path)
        try:
            ticks: list[int] = []
            with FleetSession(NetworkConfig(connect=[router.endpoint], fleet=fleet)) as fs:
                fs.subscribe(keys.clock(fleet), lambda _k, p: ticks.append(
                    messages.decode("clock", p).tick))
                pub = fs.publisher(keys.truth(fleet))
                assert wait_for(lambda: bool(ticks) or up.poll() is not None, 300)
                sent = 0
                while up.poll() is None and sent < 400:
                    k = ticks[-1] + 1
                    poses = np.array([[30.0, 30.0, 0.0]] * 4)  # everyone at the goal, at ease
                    pub.put(messages.encode(TruthFrame(k, k * 0.1, poses, np.zeros((4, 2)),
                                                       np.ones(4, bool), [])))
                    sent += 1
                    time.sleep(0.005)
            out, _ = up.communicate(timeout=600)
        finally:
            _stop(up)
    finally:
        router.stop()
    m = json.loads((tmp_path / "up" / "metrics.json").read_text())
    assert up.returncode == 1 and not m["verdict"]["ok"], out[-2000:]
    assert set(m["verdict"]["codes"]) & {"truth", "collisions", "formation"}, m["verdict"]
