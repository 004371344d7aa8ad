"""Benchmark: the fleet scaled out over several hosts (docs/design.md section 1, "Scale-out").

Each host is a network namespace of a ``NetnsLab`` on one bridge, with its own Zenoh router
(``dfcoa-net router``) on its veth link: router 1 listens for the other routers over mutual TLS
and every other router dials it (the fleet's CA and certificates, ``FleetSecrets``). Each host
then runs ``dfcoa-net up --connect tcp/127.0.0.1:7447 --only ...`` for its share, exactly what
README "Several hosts" tells a user: host 1 the world, the leader, the recorder and the first
agents, the others the rest of the agents, evenly. Every process is a client of its own host's
router, secured (credentials per process, the fleet's access control).

What is measured comes from the system, not from the processes' reports of themselves:
- start-up (the benchmark's launch of the routers to the recorder's receipt of clock 0) and
  the run's speed (clock 0 to the last clock), from the publish times in host 1's run.mcap;
- memory (RSS, USS, PSS) and CPU time of every process of every host, sampled with psutil
  from the outside every ``sample_s`` (``ProcStats``);
- the TCP connections between the namespaces (only routers may link hosts);
- latency percentiles, deadline misses and collisions from host 1's metrics.json; in
  lockstep, how it differs from ``simulate``'s (nothing but ``mode`` when all is well).

The baseline side by side is ``simulate`` of the same scenario in this process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from dfcoa_net.config import Mode, NetworkConfig, Scenario
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.ops.netns import NetnsLab, tcp_links
from dfcoa_net.ops.procs import ProcStats, log_tail, stop_process

CLIENT_PORT = 7447  # each host's router, for the processes of that host (its loopback)
LINK_PORT = 7448  # router 1's TLS listener for the other hosts' routers
STARTUP_BOUND_S = 300.0  # launch to clock 0: a first run compiles the kernels (12.5 s here)
UNSETTLED = ("zygote", "other", "gone")  # names a process may have before it names itself


@dataclass
class Watched:
    """One process seen from outside: its name, its kernel figures, and (Unix time, CPU
    seconds) of each sample: the CPU spent while the mission ran is the difference across the
    run's window, start-up (imports, kernels, plan) left out."""

    name: str
    stats: ProcStats = field(default_factory=lambda: ProcStats(full_every=10))
    cpu: list[tuple[float, float]] = field(default_factory=list)

    def run_cpu_s(self, t0: float, t1: float) -> tuple[float, float]:
        """CPU seconds between the first and the last sample inside [t0, t1] (the run), and
        the wall time between them: start-up and shut-down are left out."""
        inside = [h for h in self.cpu if t0 <= h[0] <= t1]
        if len(inside) < 2:
            return 0.0, 0.0
        return inside[-1][1] - inside[0][1], inside[-1][0] - inside[0][0]


@dataclass
class HostProcs:
    """The processes of one host, found from its ``up`` and its router (their pids)."""

    index: int
    up: subprocess.Popen
    router: subprocess.Popen
    procs: dict[int, Watched] = field(default_factory=dict)

    def sample(self) -> None:
        found = [(self.router.pid, "router"), (self.up.pid, "supervisor")]
        try:
            kids = psutil.Process(self.up.pid).children(recursive=True)
        except psutil.Error:
            kids = []
        for ps in kids:
            known = self.procs.get(ps.pid)
            # a child just forked still carries the fork server's name until it names itself
            # (a first sample there labelled an agent "zygote" once in CI): asked again then
            if known is None or known.name in UNSETTLED:
                found.append((ps.pid, _name(ps)))
        for pid, name in found:
            self.procs.setdefault(pid, Watched(name)).name = name
        for pid, w in self.procs.items():
            if w.stats.sample(pid):
                w.cpu.append((time.time(), w.stats.cpu_s))


def _name(ps: psutil.Process) -> str:
    """A forked process's name is set by the fork server (dfcoa-agent17); the fork server and
    a fresh interpreter are told by their command lines."""
    try:
        comm = ps.name()
        if comm.startswith("dfcoa-"):  # the fork server's short role names, as up's
            role = comm.removeprefix("dfcoa-")
            return {"record": "recorder", "view": "viewer"}.get(role, role)
        cmd = " ".join(ps.cmdline())
    except psutil.Error:
        return "gone"
    if "zygote" in cmd:
        return "zygote"
    words = cmd.split()
    return next((w for w in ("world", "leader", "record", "agent", "router") if w in words),
                "other")


def host_shares(n_agents: int, n_hosts: int) -> list[str]:
    """``--only`` of each host: host 1 the world, leader, recorder and its share of agents;
    the agents split evenly (the first hosts take one more where it does not divide)."""
    base, extra = divmod(n_agents, n_hosts)
    shares, first = [], 1
    for i in range(n_hosts):
        k = base + (1 if i < extra else 0)
        agents = [f"agents:{first}-{first + k - 1}"] if k else []
        shares.append(",".join([*(["world", "leader", "recorder"] if i == 0 else []), *agents]))
        first += k
    return shares


def run_scale_bench(scenario: Scenario, grid: OccupancyGrid, n_hosts: int, sim_s: float,
                    mode: Mode, speed: float = 1.0, sample_s: float = 1.0,
                    progress=None) -> dict:
    """One fleet over ``n_hosts`` namespace hosts; the figures of the module docstring."""
    from dfcoa_net.net.secrets import FleetSecrets
    from dfcoa_net.rundir.files import scenario_toml
    from dfcoa_net.rundir.outputs import simulate_to_dir

    say = progress or (lambda _m: None)
    sc = scenario.with_overrides(duration_s=sim_s, settle_s=0.0)
    n = sc.formation.n_agents
    if n < n_hosts:
        raise ValueError(f"--hosts {n_hosts}: more hosts than agents ({n}); every host "
                         "runs one agent at least")
    fleet = f"scale{os.getpid() % 100000}"
    with tempfile.TemporaryDirectory(prefix="dfcoa-scale-") as tmp_s:
        tmp = Path(tmp_s)
        say(f"baseline: simulate, {n} agents, {sim_s:g} s of sim in this process")
        t0 = time.perf_counter()
        simulate_to_dir(sc, grid, tmp / "simulate", plots=False, quiet=True)
        sim_wall = time.perf_counter() - t0
        ref = json.loads((tmp / "simulate" / "metrics.json").read_text())
        scen = tmp / "scenario.toml"
        scen.write_text(scenario_toml(sc))
        with NetnsLab(n_hosts) as lab:
            secrets = FleetSecrets.create(tmp / "secrets", fleet, n, {
                f"h{i + 1}": [lab.address(i)] for i in range(n_hosts)})
            net = NetworkConfig()
            lease = net.lockstep_lease_s if mode == Mode.lockstep else net.lease_s
            hosts: list[HostProcs] = []
            routers: list[subprocess.Popen] = []
            say(f"{n_hosts} hosts ({', '.join(lab.address(i) for i in range(n_hosts))}): "
                f"a router each, then up --only {' | '.join(host_shares(n, n_hosts))}")
            launched = time.time()
            try:
                routers += [_popen(lab, i, tmp, "router", [
                    "router", "--secrets", str(secrets.root), "--name", f"h{i + 1}",
                    "--lease-s", f"{lease:g}", "--listen", f"tcp/127.0.0.1:{CLIENT_PORT}",
                    *(["--listen", f"tls/{lab.address(0)}:{LINK_PORT}"] if i == 0 else
                      ["--connect", f"tls/{lab.address(0)}:{LINK_PORT}"])])
                    for i in range(n_hosts)]
                for i, only in enumerate(host_shares(n, n_hosts)):
                    up = _popen(lab, i, tmp, "up", [
                        "up", str(scen), "--secrets", str(secrets.root), "--fleet", fleet,
                        "--connect", f"tcp/127.0.0.1:{CLIENT_PORT}", "--only", only,
                        "--mode", mode.value, "--speed", f"{speed:g}",
                        "--out", str(tmp / f"host{i + 1}" / "run"), "--force"])
                    hosts.append(HostProcs(i, up, routers[i]))
                links = _watch(hosts, lab, sc, mode, speed, sample_s, say, tmp)
            finally:
                for h in hosts:
                    stop_process(h.up, 30.0)
                for r in routers:
                    stop_process(r, 20.0)
        rcs = [h.up.returncode for h in hosts]
        run_dir = tmp / "host1" / "run"
        if not (run_dir / "metrics.json").exists():
            raise RuntimeError(f"host 1 wrote no metrics.json (exit codes {rcs})\n"
                               + log_tail(tmp / "host1.up.log"))
        metrics = json.loads((run_dir / "metrics.json").read_text())
        span = _clock_span(run_dir / "run.mcap")
    ticks = metrics["ticks"]
    first_ns, last_ns = span
    run_wall = (last_ns - first_ns) / 1e9 * ticks / max(ticks - 1, 1)
    procs = []
    for h in hosts:
        for w in h.procs.values():
            if len(w.cpu) < 2:
                continue  # alive under a second: the fork server's go-between, not the fleet
            cpu_run, window = w.run_cpu_s(first_ns / 1e9, last_ns / 1e9)
            st = w.stats
            procs.append({"host": h.index + 1, "name": w.name, "rss_mb": st.max_rss_kb / 1024,
                          "uss_mb": st.max_uss_kb / 1024, "pss_mb": st.max_pss_kb / 1024,
                          "cpu_s": st.cpu_s, "run_cpu_s": cpu_run, "run_window_s": window,
                          "run_ticks": window / run_wall * ticks if run_wall > 0 else 0.0})
    return {"agents": n, "hosts": n_hosts, "mode": mode.value, "speed": speed,
            "dt_s": sc.dt_s, "ticks": ticks, "startup_s": first_ns / 1e9 - launched,
            "run_wall_s": run_wall, "simulate_wall_s": sim_wall, "sim_ticks": ref["ticks"],
            "exit_codes": rcs, "verdict": metrics.get("verdict", {}).get("codes"),
            "latency_ms": metrics["latency_ms"], "deadline_misses": metrics["deadline_misses"],
            "collisions": metrics["collisions"],
            "min_inter_vehicle_m": metrics["min_inter_vehicle_m"],
            "fce_rms_m": metrics["fce_rms_m"], "ticks_missing": metrics.get("ticks_missing"),
            "differences": [list(d) for d in _differences(metrics, ref)]
            if mode == Mode.lockstep else None,
            "procs": procs, "links": sorted(links)}


def _popen(lab: NetnsLab, i: int, tmp: Path, label: str, args: list[str]) -> subprocess.Popen:
    with (tmp / f"host{i + 1}.{label}.log").open("w") as log:
        return subprocess.Popen(lab.argv(i, [sys.executable, "-m", "dfcoa_net.cli", *args]),
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env={**os.environ, "COLUMNS": "200"})


def _watch(hosts: list[HostProcs], lab: NetnsLab, sc: Scenario, mode: Mode, speed: float,
           sample_s: float, say, tmp: Path) -> set[tuple[int, int, int]]:
    """Until every host's up has ended: sample the processes, note the links between hosts
    (host, other host, the other's port), fail early when a router or host 1 dies."""
    run_bound = sc.duration_s / speed * 3 + 120 if mode == Mode.realtime else \
        sc.n_ticks * sc.formation.n_agents * 0.05 + 120  # 50 ms per agent-tick: very slow
    end = time.monotonic() + STARTUP_BOUND_S + run_bound
    others = {lab.address(i): i + 1 for i in range(lab.n_hosts)}
    links: set[tuple[int, int, int]] = set()
    next_sample, next_say = 0.0, time.monotonic() + 10.0
    while any(h.up.poll() is None for h in hosts):
        now = time.monotonic()
        if now > end:
            raise RuntimeError(f"the run did not end within {end - now + run_bound:.0f} s\n"
                               + log_tail(tmp / "host1.up.log"))
        dead = [h.index + 1 for h in hosts if h.router.poll() is not None]
        if dead:
            raise RuntimeError(f"the router of host {dead[0]} died\n"
                               + log_tail(tmp / f"host{dead[0]}.router.log"))
        for h in hosts:
            links |= {(h.index + 1, others[c[2]], c[3]) for c in tcp_links(h.router.pid)
                      if c[2] in others}
        if now >= next_sample:
            for h in hosts:
                h.sample()
            next_sample = now + sample_s
        if now >= next_say:
            say(log_tail(tmp / "host1.up.log", 1))
            next_say = now + 10.0
        time.sleep(0.2)
    for h in hosts:
        h.sample()  # the survivors' last figures (the routers)
    return links


def _clock_span(mcap: Path) -> tuple[int, int]:
    from dfcoa_net.rundir.mcap_log import received_span

    span = received_span(mcap, "clock") if mcap.exists() else None
    if span is None:
        raise RuntimeError(f"{mcap}: no clock was recorded")
    return span


def _differences(got: dict, ref: dict) -> list[tuple]:
    from dfcoa_net.metrics.compare import metric_differences

    return [d for d in metric_differences(got, ref) if d[0] != ".mode"]


def _per_role(r: dict) -> dict[str, list[dict]]:
    roles: dict[str, list[dict]] = {}
    for p in r["procs"]:
        role = "agent" if p["name"].startswith("agent") else p["name"]
        roles.setdefault(role, []).append(p)
    return roles


def _ms_per_tick(p: dict) -> float:
    """CPU per tick over the samples inside the run (0 where none fell inside: a short run
    with a long sampling period)."""
    return p["run_cpu_s"] / p["run_ticks"] * 1e3 if p["run_ticks"] > 0 else 0.0


def scale_table(r: dict):
    """The run's figures; CPU per tick of each role (what grows with the fleet) and memory."""
    from dfcoa_net.tables import TextTable

    sim_s = r["ticks"] * r["dt_s"]
    lat = r["latency_ms"] or {}
    ticks = max(r["ticks"], 1)
    roles = _per_role(r)
    rows = [
        ("start-up (routers launched -> clock 0 recorded)", f"{r['startup_s']:.1f} s"),
        ("run after start-up", f"{r['run_wall_s']:.2f} s = {sim_s / r['run_wall_s']:.2f}x real "
         f"time, {ticks / r['run_wall_s']:.1f} ticks/s"),
        ("baseline: simulate in one process", f"{r['simulate_wall_s']:.2f} s = "
         f"{r['sim_ticks'] * r['dt_s'] / r['simulate_wall_s']:.2f}x real time"),
        ("loop latency p50 / p90 / p99 / max", " / ".join(
            f"{lat.get(q, float('nan')):.1f}" for q in ("p50", "p90", "p99", "max")) + " ms"),
        ("deadline misses (agent-ticks)", f"{r['deadline_misses']}"),
        ("collisions; nearest two robots", f"{r['collisions']}; "
         f"{r['min_inter_vehicle_m']:.2f} m"),
        ("FCE RMS", f"{r['fce_rms_m']:.4f} m"),
        ("verdict; exit codes per host", f"{', '.join(r['verdict'] or ['ok'])}; "
         f"{' '.join(map(str, r['exit_codes']))}"),
    ]
    if r["differences"] is not None:
        diffs = r["differences"]
        rows.append(("metrics.json against simulate's (lockstep)", "equal (mode aside)"
                     if not diffs else
                     f"{len(diffs)} differ: {', '.join(d[0] for d in diffs[:4])}"))
    rows.append(("links between hosts (host -> host:port)", ", ".join(
        f"{a} -> {b}:{port}" for a, b, port in r["links"]) or "none seen"))
    for role in ("world", "recorder", "leader", "agent", "router", "zygote", "supervisor"):
        ps = roles.get(role, [])
        if not ps:
            continue
        cpu = [_ms_per_tick(p) for p in ps]
        uss = [p["uss_mb"] for p in ps]
        pss = [p["pss_mb"] for p in ps]
        many = len(ps) > 1
        rows.append((f"{role}{f' ({len(ps)})' if many else ''}: CPU per tick"
                     f"{' mean / max' if many else ''}; USS / PSS{' max' if many else ''}",
                     (f"{sum(cpu) / len(cpu):.2f} / {max(cpu):.2f}" if many else f"{cpu[0]:.2f}")
                     + f" ms; {max(uss):.0f} / {max(pss):.0f} MB"))
    cpu_all = sum(_ms_per_tick(p) for p in r["procs"])
    rows.append(("CPU of every process per tick while the mission ran; per agent",
                 f"{cpu_all:.1f} ms; {cpu_all / r['agents']:.2f} ms"))
    rows.append(("PSS of every process of every host",
                 f"{sum(p['pss_mb'] for p in r['procs']):.0f} MB"))
    title = (f"dfcoa-net up on {r['hosts']} namespace hosts, {r['agents']} agents, {r['mode']}"
             + (f" at {r['speed']:g}x ({r['speed'] / r['dt_s']:g} Hz)"
                if r["mode"] == "realtime" else "")
             + f", {r['ticks']} ticks ({sim_s:.0f} s of sim)")
    return TextTable(("figure", "value"), rows, title=title, align="lr")


def save_scale_bench(r: dict, path: Path) -> None:
    """Every figure of the run, processes included, as JSON (``--json FILE``)."""
    from dfcoa_net.rundir.files import write_atomic

    write_atomic(path, json.dumps(r, indent=1) + "\n")
