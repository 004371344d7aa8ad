"""The scale-out benchmark's pure parts: how the fleet is shared among the hosts, and the CPU
a process spent while the mission ran (its samples inside the run's window)."""

from __future__ import annotations

from dfcoa_net.bench.scale import Watched, host_shares, scale_table
from dfcoa_net.ops.request import Selection


def test_host_one_runs_the_mission_roles_and_the_agents_split_evenly():
    shares = host_shares(64, 4)
    assert shares[0] == "world,leader,recorder,agents:1-16"
    assert shares[1:] == ["agents:17-32", "agents:33-48", "agents:49-64"]
    # what up --only makes of each: every agent exactly once, the roles once
    sels = [Selection.parse(s, 10) for s in host_shares(10, 4)]
    ids = [i for s in sels for i in s.agent_ids]
    assert sorted(ids) == list(range(1, 11)) and [len(s.agent_ids) for s in sels] == [3, 3, 2, 2]
    assert [sorted(s.roles) for s in sels] == [["leader", "recorder", "world"], [], [], []]
    assert host_shares(2, 4)[2:] == ["", ""]  # a host with no share starts nothing


def test_cpu_of_the_run_leaves_start_up_and_shut_down_out():
    w = Watched("world")
    # start-up burns 5 s of CPU before t = 10; the run 0.5 s of CPU per second from 10 to 20
    w.cpu = [(9.0, 5.0), (11.0, 5.5), (15.0, 7.5), (19.0, 9.5), (21.0, 12.0)]
    assert w.run_cpu_s(10.0, 20.0) == (4.0, 8.0)
    assert w.run_cpu_s(11.5, 14.0) == (0.0, 0.0)  # no two samples inside: nothing claimed
    assert Watched("agent1").run_cpu_s(0.0, 99.0) == (0.0, 0.0)


def test_the_table_gives_cpu_per_tick_per_role_and_the_comparison():
    proc = {"rss_mb": 90.0, "uss_mb": 30.0, "pss_mb": 40.0, "cpu_s": 9.0, "run_cpu_s": 2.0,
            "run_window_s": 8.0, "run_ticks": 80.0}
    r = {"agents": 2, "hosts": 2, "mode": "lockstep", "speed": 1.0, "dt_s": 0.1, "ticks": 100,
         "startup_s": 5.0, "run_wall_s": 10.0, "simulate_wall_s": 1.0, "sim_ticks": 100,
         "exit_codes": [1, 0], "verdict": ["duration"], "latency_ms": {"p50": 1.0, "p99": 2.0},
         "deadline_misses": 0, "collisions": 0, "min_inter_vehicle_m": 1.5, "fce_rms_m": 0.05,
         "differences": [[".fce_rms_m", 0.05, 0.06]], "links": [(2, 1, 7448)],
         "procs": [{**proc, "host": 1, "name": "world"},
                   {**proc, "host": 1, "name": "agent1", "run_cpu_s": 4.0},
                   {**proc, "host": 2, "name": "agent2"}]}
    rows = dict(scale_table(r).rows)
    assert rows["world: CPU per tick; USS / PSS"] == "25.00 ms; 30 / 40 MB"
    assert rows["agent (2): CPU per tick mean / max; USS / PSS max"] == \
        "37.50 / 50.00 ms; 30 / 40 MB"
    assert rows["metrics.json against simulate's (lockstep)"] == "1 differ: .fce_rms_m"
    assert rows["links between hosts (host -> host:port)"] == "2 -> 1:7448"
