"""The deployment kit of deploy/, run for real: two hosts, each its own network namespace.

A veth pair joins the two namespaces (10.231.7.1 and .2). Host A runs its router and world,
leader and recorder. Host B runs its router and agents 1-4, and router B dials router A over
mutual TLS. Every process is started from its systemd unit (deploy/systemd/*.service): the
test parses the ExecStartPre= and ExecStart= lines, with %i and the variables of
deploy/fleet.env, so a wrong unit fails here. The test overrides DFCOA_SCENARIO (a short
scenario file) and, on host B, DFCOA_ROUTER_NAME (b, as deploy/README.md says).

Each host's files live under a directory of its own (/etc/dfcoa, /var/lib/dfcoa and /run/dfcoa
of that host). The router configs are deploy/router-a.json5 and router-b.json5, with host A's
address filled in. Each process sees the secrets as its unit shows them: TemporaryFileSystem=,
BindReadOnlyPaths= and InaccessiblePaths= are applied to a copy. The units' Environment= lines
(cache locations) are not applied: the processes use this checkout's numba cache, which the
reference run below warms.

The figures must be those of `dfcoa-net simulate` on the same scenario, bit for bit. The only
traffic between the hosts must be router B's TLS link to router A's TLS port.

Every process is stopped by its own pid. The namespaces and the veth pair are removed, even when
the test fails. Each wait has a timeout.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import json5
import pytest
import yaml
from netutil import metric_differences, require_netns, run_cli

from dfcoa_net.loader import load_scenario, resolve_scenario
from dfcoa_net.ops.netns import tcp_links
from dfcoa_net.ops.procs import stop_process
from dfcoa_net.rundir.files import scenario_toml

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
UNITS = DEPLOY / "systemd"
ADDR = {"a": "10.231.7.1", "b": "10.231.7.2"}
# where the kit installs its files on a host; the test puts each host's under a root of its own
KIT_PATHS = ("/etc/dfcoa", "/var/lib/dfcoa", "/var/cache/dfcoa", "/run/dfcoa")
BIN = "/opt/dfcoa-net/bin/"
WAIT_S = 150  # the bound of one wait for a process (the whole test takes well under a minute)


# ---------------------------------------------------------------- the kit's files, parsed
def fleet_env(path: Path = DEPLOY / "fleet.env") -> dict[str, str]:
    """The env file's KEY=VALUE lines. Plain values only, so systemd and compose read them
    alike."""
    env = {}
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        key, sep, value = line.partition("=")
        assert sep and re.fullmatch(r"[A-Z][A-Z0-9_]*", key), raw
        assert re.fullmatch(r"[^\s'\"#$\\]*", value), f"{raw!r}: a plain value, no quotes"
        env[key] = value
    return env


def specifiers(text: str, instance: str | None) -> str:
    def one(m: re.Match) -> str:
        if m.group(1) == "%":
            return "%"
        assert m.group(1) == "i" and instance is not None, f"%{m.group(1)} in {text!r}"
        return instance
    return re.sub(r"%(.)", one, text)


def unit(name: str, instance: str | None = None) -> list[tuple[str, str, str]]:
    """(section, key, value) of every assignment of a unit, in order, with %i filled in."""
    items, section, cont = [], "", ""
    for raw in (UNITS / name).read_text().splitlines():
        line = raw.strip()
        if not cont and (not line or line[0] in "#;"):
            continue
        if line.endswith("\\"):
            cont += line[:-1] + " "
            continue
        line, cont = cont + line, ""
        if line.startswith("["):
            section = line.strip("[]")
            continue
        key, sep, value = line.partition("=")
        assert sep, f"{name}: {raw!r}"
        items.append((section, key.strip(), specifiers(value.strip(), instance)))
    return items


def values(items, key: str, section: str = "Service") -> list[str]:
    return [v for s, k, v in items if s == section and k == key]


def expand(word: str, env: dict[str, str]) -> str:
    """${VAR} as systemd expands it inside one word (the kit uses no bare $VAR)."""
    assert not re.search(r"\$(?!\{)", word), f"{word!r}: the kit writes ${{VAR}}"

    def one(m: re.Match) -> str:
        assert m.group(1) in env, f"${{{m.group(1)}}}: not in fleet.env"
        return env[m.group(1)]
    return re.sub(r"\$\{(\w+)\}", one, word)


def command_words(line: str, env: dict[str, str]) -> list[str]:
    assert line[:1] not in "@-:+!|", f"{line!r}: no special prefixes in the kit"
    return [expand(w, env) for w in shlex.split(line)]


# ---------------------------------------------------------------- a host
class Host:
    """One host: a network namespace and its own root for the kit's paths."""

    def __init__(self, name: str, netns: str, root: Path, env: dict[str, str], secrets: Path,
                 scenario: Path, procs: list[subprocess.Popen]):
        self.name, self.netns, self.root, self.env, self.procs = name, netns, root, env, procs
        self.secrets = env["DFCOA_SECRETS"]
        # the kit's install (deploy/README.md): the secrets and the scenario copied here
        shutil.copytree(secrets, self.kit(self.secrets))
        dest = Path(self.kit(env["DFCOA_SCENARIO"]))
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(scenario, dest)
        (root / "log").mkdir()

    def kit(self, path: str, view: Path | None = None) -> str:
        """``path`` on this host (the secrets as a process's unit shows them: ``view``)."""
        if view is not None and (path == self.secrets or path.startswith(self.secrets + "/")):
            return str(view) + path[len(self.secrets):]
        if any(path == p or path.startswith(p + "/") for p in KIT_PATHS):
            return str(self.root) + path
        assert not any(p in path for p in KIT_PATHS), f"{path!r}: a kit path inside a word"
        return path

    def secrets_view(self, items, label: str) -> Path:
        """The secrets directory as the unit shows it to its process."""
        src, view = Path(self.kit(self.secrets)), self.root / "views" / label
        if any(v.split(":")[0] == self.secrets for v in values(items, "TemporaryFileSystem")):
            view.mkdir(parents=True)
            for spec in " ".join(values(items, "BindReadOnlyPaths")).split():
                source, _, dest = spec.lstrip("-").partition(":")
                assert source.startswith(self.secrets + "/") and dest in ("", source), spec
                rel = source[len(self.secrets) + 1:]
                (view / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src / rel, view / rel)
        else:
            shutil.copytree(src, view)
        for spec in " ".join(values(items, "InaccessiblePaths")).split():
            path = spec.lstrip("-")
            if path.startswith(self.secrets + "/"):
                (view / path[len(self.secrets) + 1:]).unlink(missing_ok=True)
        return view

    def argv(self, line: str, view: Path) -> list[str]:
        words = command_words(line, self.env)
        assert words[0].startswith(BIN), f"{words[0]}: the kit installs to {BIN}"
        prog = Path(sys.executable).parent / words[0][len(BIN):]
        head = [str(prog)] if prog.exists() else (
            [sys.executable, "-m", "dfcoa_net.cli"] if prog.name == "dfcoa-net" else None)
        assert head, f"{prog}: not in this checkout's environment"
        return ["ip", "netns", "exec", self.netns, *head,
                *(self.kit(w, view) for w in words[1:])]

    def prepare(self, name: str, instance: str | None = None):
        """What systemd does before ExecStart=: the unit's directories, the secrets as it shows
        them; the router's config from deploy/. Returns the ExecStartPre= and ExecStart= argv."""
        items = unit(name, instance)
        label = name.replace("@.service", f"@{instance}.service")
        view = self.secrets_view(items, label)
        for key, base in (("RuntimeDirectory", "/run"), ("StateDirectory", "/var/lib"),
                          ("CacheDirectory", "/var/cache")):
            for d in " ".join(values(items, key)).split():
                Path(self.kit(f"{base}/{d}")).mkdir(parents=True, exist_ok=True)
        if name == "dfcoa-router.service":
            conf = f"router-{self.env['DFCOA_ROUTER_NAME']}.json5"
            text = (DEPLOY / conf).read_text().replace("HOST_A_ADDRESS", ADDR["a"])
            text = re.sub(r'"(/[^"]*)"', lambda m: f'"{self.kit(m.group(1), view)}"', text)
            Path(self.kit(f"/etc/dfcoa/{conf}")).write_text(text)
        main = values(items, "ExecStart")
        assert len(main) == 1, f"{name}: one ExecStart="
        return label, [self.argv(v, view) for v in values(items, "ExecStartPre")], \
            self.argv(main[0], view)

    def popen(self, label: str, argv: list[str]) -> subprocess.Popen:
        with (self.root / "log" / f"{label}.log").open("a") as log:  # the journal's stand-in
            p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env={**os.environ, "COLUMNS": "200"})
        self.procs.append(p)
        return p

    def log(self, label: str) -> str:
        path = self.root / "log" / f"{label}.log"
        return f"--- host {self.name}: {label}\n" + (
            "\n".join(path.read_text(errors="replace").splitlines()[-25:])
            if path.exists() else "(no log)")


def run_pre(steps: list[tuple[Host, str, list[list[str]]]]) -> None:
    """Every host's ExecStartPre= at once (each host's steps in order), each bounded."""
    for i in range(max(len(pre) for _h, _l, pre in steps)):
        running = [(h, label, h.popen(f"{label}.pre", pre[i])) for h, label, pre in steps
                   if i < len(pre)]
        for h, label, p in running:
            assert p.wait(timeout=WAIT_S) == 0, h.log(f"{label}.pre")


# ---------------------------------------------------------------- the two hosts
def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, f"ip {' '.join(args)}: {done.stderr.strip()}"


@pytest.fixture
def netns():
    """Two network namespaces on a veth pair; the processes started in them. Teardown stops
    every process by its pid, then removes the namespaces and the veth pair."""
    require_netns()
    tag = str(os.getpid())
    names = {h: f"dfcoa-{h}-{tag}" for h in "ab"}
    veth = {h: f"df{h}{tag}" for h in "ab"}
    procs: list[subprocess.Popen] = []
    try:
        for h in "ab":
            _ip("netns", "add", names[h])
        _ip("link", "add", veth["a"], "type", "veth", "peer", "name", veth["b"])
        for h in "ab":
            _ip("link", "set", veth[h], "netns", names[h])
            _ip("-n", names[h], "addr", "add", f"{ADDR[h]}/24", "dev", veth[h])
            _ip("-n", names[h], "link", "set", "lo", "up")
            _ip("-n", names[h], "link", "set", veth[h], "up")
        yield names, procs
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                stop_process(p, 20.0)  # SIGINT to its pid, SIGKILL after 20 s
        for h in "ab":
            subprocess.run(["ip", "netns", "delete", names[h]], capture_output=True, timeout=30)
        # still in this namespace only if it was never moved; gone with its namespace otherwise
        subprocess.run(["ip", "link", "delete", veth["a"]], capture_output=True, timeout=30)


@pytest.mark.slow
def test_two_hosts_in_network_namespaces_started_from_the_units(netns, tmp_path):
    names, procs = netns
    env = fleet_env()
    n = int(env["DFCOA_AGENTS"])
    sc, _ = load_scenario(resolve_scenario(env["DFCOA_SCENARIO"]))
    short = tmp_path / "short.toml"
    short.write_text(scenario_toml(sc.with_overrides(duration_s=30.0)))
    # the reference (and numba's cache, warm before the fleet starts)
    sim = run_cli("simulate", str(short), "--agents", str(n), "--out", str(tmp_path / "sim"),
                  "--no-plots", cwd=tmp_path, timeout_s=WAIT_S)
    ref = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    # 30 s: the time cap ends the mission before the goal (the verdict says so: exit 1)
    assert sim.returncode == 1 and ref["verdict"]["codes"] == ["duration"], sim.stderr[-2000:]
    made = run_cli("secrets", "init", str(tmp_path / "secrets"), "--agents", str(n), "--fleet",
                   env["DFCOA_FLEET"], "--router", f"a={ADDR['a']}", "--router",
                   f"b={ADDR['b']}", cwd=tmp_path, timeout_s=WAIT_S)
    assert made.returncode == 0, made.stderr[-2000:]

    env = {**env, "DFCOA_SCENARIO": "/etc/dfcoa/scenarios/short.toml"}
    a = Host("a", names["a"], tmp_path / "host-a", {**env, "DFCOA_ROUTER_NAME": "a"},
             tmp_path / "secrets", short, procs)
    b = Host("b", names["b"], tmp_path / "host-b", {**env, "DFCOA_ROUTER_NAME": "b"},
             tmp_path / "secrets", short, procs)
    routers = [(h, *h.prepare("dfcoa-router.service")) for h in (a, b)]
    run_pre([(h, label, pre) for h, label, pre, _main in routers])
    ra, rb = (h.popen(label, main) for h, label, _pre, main in routers)
    # the order of up: recorder, leader, agents, world (each waits for what it needs)
    roles = [(a, "dfcoa-recorder.service", None), (a, "dfcoa-leader.service", None),
             *((b, "dfcoa-agent@.service", str(i)) for i in range(1, n + 1)),
             (a, "dfcoa-world.service", None)]
    started = []
    for h, name, instance in roles:
        label, pre, main = h.prepare(name, instance)
        assert pre == [], f"{label}: only the router has ExecStartPre="
        started.append((h, label, h.popen(label, main)))
    world = started[-1][2]

    def logs() -> str:
        return "\n".join(h.log(label) for h, label, _p in [(a, "dfcoa-router.service", ra),
                                                           (b, "dfcoa-router.service", rb),
                                                           *started])

    # until the world has ended the mission; meanwhile, the links between the two hosts
    links = set()
    end = time.monotonic() + WAIT_S
    while world.poll() is None:
        assert time.monotonic() < end, "the mission did not end\n" + logs()
        failed = [label for _h, label, p in started if p.poll() not in (None, 0)]
        assert not failed and ra.poll() is None and rb.poll() is None, logs()
        links |= {("b",) + c for c in tcp_links(rb.pid) if c[2] == ADDR["a"]}
        links |= {("a",) + c for c in tcp_links(ra.pid) if c[2] == ADDR["b"]}
        time.sleep(0.2)
    for _h, label, p in started:
        assert p.wait(timeout=WAIT_S) == 0, f"{label} exited with {p.returncode}\n" + logs()
    assert ra.poll() is None and rb.poll() is None, logs()  # the routers served to the end
    assert stop_process(rb, 20.0) == 0 and stop_process(ra, 20.0) == 0, logs()

    # the hosts' only link: router B's to router A's TLS port
    tls_port = next(int(e.rsplit(":", 1)[1]) for e in _listen("router-a.json5")
                    if e.startswith("tls/"))
    assert links, "no link between the two hosts was seen\n" + logs()
    assert {c[4] for c in links if c[0] == "b"} == {tls_port}, links
    assert {c[2] for c in links if c[0] == "a"} == {tls_port}, links
    # each agent checkpointed into its unit's runtime directory
    for i in range(1, n + 1):
        assert (b.root / f"run/dfcoa/agent-{i}/checkpoint.json").exists()
    # host A's recording gives the figures of the in-process reference
    run_dir = Path(a.kit(f"{env['DFCOA_RUNS']}/{env['DFCOA_RUN']}"))
    got = json.loads((run_dir / "metrics.json").read_text())
    assert got["mode"] == "lockstep" and got["agents"] == n and got["ticks"] > 250
    assert list(metric_differences(got, ref)) == [(".mode", "lockstep", "simulate")]
    assert "Security" not in (run_dir / "report.md").read_text()  # only --insecure says so


def _listen(conf: str) -> list[str]:
    return json5.loads((DEPLOY / conf).read_text())["listen"]["endpoints"]


# ---------------------------------------------------------------- compose runs the same lines
COMPOSE_UNIT = {"router": "dfcoa-router.service", "world": "dfcoa-world.service",
                "leader": "dfcoa-leader.service", "recorder": "dfcoa-recorder.service"}


def test_compose_runs_the_units_command_lines():
    """Every compose service's command is its unit's ExecStart=, word for word (%i: the
    agent's id); its secrets mounts are what its unit shows it; the router configs listen on
    the endpoint the roles dial."""
    env = fleet_env()
    n = int(env["DFCOA_AGENTS"])
    services = yaml.safe_load((DEPLOY / "compose.yaml").read_text())["services"]
    agents = [f"agent-{i}" for i in range(1, n + 1)]
    assert sorted(services) == sorted([*COMPOSE_UNIT, *agents])
    for name, svc in services.items():
        instance = name.removeprefix("agent-") if name in agents else None
        items = unit(COMPOSE_UNIT.get(name, "dfcoa-agent@.service"), instance)
        assert svc["command"] == values(items, "ExecStart")[0], name
        assert svc.get("profiles") == (None if name == "router" else
                                       ["host-b"] if instance else ["host-a"]), name
        command_words(svc["command"], env)  # every variable is fleet.env's
        mounts = [v.split(":") for v in svc["volumes"]]
        secrets = {dest for _src, dest, *_ in mounts if dest.startswith(env["DFCOA_SECRETS"])}
        binds = set(" ".join(values(items, "BindReadOnlyPaths")).split())
        assert secrets == (binds or {env["DFCOA_SECRETS"]}), name
        assert all(opts == ["ro"] for _s, dest, *opts in mounts if dest in secrets), name
    for conf in ("router-a.json5", "router-b.json5"):
        assert env["DFCOA_ENDPOINT"] in _listen(conf), conf


def test_a_recorder_that_always_resumes_refuses_a_finished_run(tmp_path):
    """dfcoa-recorder.service passes --resume on every start (a restart resumes the run), so a
    mission started again with the same DFCOA_RUN must not add itself to a finished one."""
    run = tmp_path / "mission-1"
    run.mkdir()
    (run / "metrics.json").write_text("{}")
    res = run_cli("record", "--insecure", "--connect", "tcp/127.0.0.1:1", "--out", str(run),
                  "--resume", cwd=tmp_path, timeout_s=120)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and "holds a finished mission" in " ".join(out.split()), out
    assert sorted(p.name for p in run.iterdir()) == ["metrics.json"]
