"""The scale-out benchmark's fleet, run for real and small: four hosts, each a network namespace
with its own router, world, leader and recorder on the first and two agents on each
(``dfcoa_net.bench.scale``, docs/design.md section 1, "Scale-out").

Asked of the system, not of the processes: host 1's metrics.json against ``simulate``'s, the
TCP connections between the namespaces (from /proc of each router's namespace), and the memory
and CPU the kernel accounts to every process (psutil, from outside). The namespaces are gone
afterwards, also after a failure.
"""

from __future__ import annotations

import subprocess

import pytest
from netutil import require_netns

from dfcoa_net.bench.scale import CLIENT_PORT, LINK_PORT, run_scale_bench, scale_table
from dfcoa_net.config import Mode
from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.maps import grid_from_config


def _namespaces() -> set[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=30)
    return {line.split()[0] for line in out.stdout.splitlines() if line.strip()}


@pytest.mark.slow
def test_eight_agents_on_four_namespace_hosts_equal_simulate():
    require_netns()
    sc, base = load_scenario(resolve_scenario("open60"))
    sc = sc.with_overrides(**{"formation.n_agents": 8})
    before = _namespaces()
    # 10 s of sim pass in about a second of lockstep: samples every 0.2 s fall inside it
    r = run_scale_bench(sc, grid_from_config(sc.map, base), n_hosts=4, sim_s=10.0,
                        mode=Mode.lockstep, sample_s=0.2)
    assert _namespaces() == before  # the lab removed its namespaces

    # the same figures as the in-process engine, bit for bit (wall-clock ones aside)
    assert r["differences"] == [], r["differences"]
    assert r["ticks"] == 100 and r["collisions"] == 0 and r["verdict"] == ["duration"]
    assert r["exit_codes"] == [1, 0, 0, 0]  # host 1 reports the time cap; the others end well

    # between hosts only the routers talk: 2-4 dial router 1's TLS port, 1 answers them
    assert {(a, b) for a, b, _p in r["links"]} == {(1, 2), (1, 3), (1, 4), (2, 1), (3, 1),
                                                   (4, 1)}
    assert {p for a, _b, p in r["links"] if a != 1} == {LINK_PORT}
    assert not {p for a, _b, p in r["links"] if a == 1} & {LINK_PORT, CLIENT_PORT}

    # every process of every host is accounted for, by the kernel's figures
    names = sorted((p["host"], p["name"]) for p in r["procs"])
    agents = {(h, n) for h, n in names if n.startswith("agent")}
    assert agents == {(1 + (i - 1) // 2, f"agent{i}") for i in range(1, 9)}
    assert {n for h, n in names if h == 1} >= {"world", "leader", "recorder", "router",
                                                "supervisor"}
    for p in r["procs"]:
        assert 0 < p["uss_mb"] <= p["pss_mb"] <= p["rss_mb"], p
    world = next(p for p in r["procs"] if p["name"] == "world")
    assert world["run_cpu_s"] > 0 and 0 < world["run_ticks"] <= 100
    text = scale_table(r).markdown()
    assert "equal (mode aside)" in text and "agent (8)" in text
