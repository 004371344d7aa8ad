"""Bad input of every kind found so far ends in one clear line naming the file, field and reason
(exit 2), never a traceback, and nothing is left on disk (the ``dfcoa-net`` command as a user
runs it; no fleet starts)."""

from __future__ import annotations

import os
import subprocess

import pytest
from netutil import run_cli

SMALL = 'name = "s"\nstart = [2, 2]\ngoal = [8, 8]\n'


def _scenario(tmp_path, text: str, name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return p


def _clear_error(res: subprocess.CompletedProcess, *needles: str) -> str:
    out = res.stdout + res.stderr
    assert res.returncode == 2, out[-2000:]
    assert "Traceback" not in out, out[-3000:]
    assert "error:" in out
    for n in needles:
        assert n in out, (n, out[-2000:])
    return out


ROLE_COMMANDS = [
    ["validate"], ["simulate"], ["up"],
    ["world", "--insecure", "--connect", "tcp/127.0.0.1:1"],
    ["leader", "--insecure", "--connect", "tcp/127.0.0.1:1"],
    ["agent", "--insecure", "--id", "1", "--connect", "tcp/127.0.0.1:1"],
    ["record", "--insecure", "--connect", "tcp/127.0.0.1:1", "--out", "rec"],
]


def _as_scenario_arg(cmd: list[str], path) -> list[str]:
    return [cmd[0], str(path), *cmd[1:]] if cmd[0] in ("validate", "simulate") else [
        *cmd, "--scenario", str(path)]


@pytest.mark.parametrize("cmd", ROLE_COMMANDS, ids=lambda c: c[0])
@pytest.mark.parametrize("size", ["100 km", "3 km at 0.1 mm"])
def test_a_huge_map_is_refused_by_every_process(tmp_path, cmd, size):
    w, res = ("100000", "0.1") if size == "100 km" else ("3000", "0.0001")
    p = _scenario(tmp_path, SMALL + f"[map]\nwidth_m = {w}\nheight_m = {w}\nresolution_m = {res}\n")
    out = _clear_error(run_cli(*_as_scenario_arg(cmd, p), cwd=tmp_path, timeout_s=120),
                       "map", "max_cells")
    assert str(p) in out
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.toml"]


def test_not_utf8_toml(tmp_path):
    p = _scenario(tmp_path, b'name = "\xff\xfe"\n')
    _clear_error(run_cli("simulate", str(p), cwd=tmp_path), str(p), "UTF-8")


@pytest.mark.parametrize("image", [b"", b"P5\n10 10\n255\n\x00\x00", b"not an image at all"],
                         ids=["empty", "truncated", "not-pgm"])
def test_broken_map_images(tmp_path, image):
    (tmp_path / "m.pgm").write_bytes(image)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                                     "free_thresh: 0.196\noccupied_thresh: 0.65\nnegate: 0\n")
    p = _scenario(tmp_path, SMALL + '[map]\nsource = "ros"\npath = "m.yaml"\n')
    _clear_error(run_cli("validate", str(p), cwd=tmp_path), "m.pgm")


@pytest.mark.parametrize("spec", ["kill:agent2@1.2.3s", "kill:agent2@.s",
                                  "delay:agent1=1..ms@1s+2s"])
def test_malformed_fault_times(tmp_path, spec):
    _clear_error(run_cli("up", "--fault", spec, "--out", str(tmp_path / "run"), cwd=tmp_path),
                 "--fault", spec)
    assert not (tmp_path / "run").exists()


def test_fault_errors_read_as_sentences(tmp_path):
    out = _clear_error(run_cli("up", "--fault", "freeze:agent1@3s", "--out",
                               str(tmp_path / "run"), cwd=tmp_path), "needs duration_s")
    assert "Value error" not in out and "(top level)" not in out


@pytest.mark.parametrize("value", ["disturb:agent1=1e308@0s-5s", "delay:agent1=1e12ms@1s+2s"])
def test_absurd_fault_magnitudes(tmp_path, value):
    _clear_error(run_cli("up", "--fault", value, "--out", str(tmp_path / "run"), cwd=tmp_path))
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("field, value", [("duration_s", "1e300"), ("dt_s", "1e-12"),
                                          ("settle_s", "-1")])
def test_absurd_times(tmp_path, field, value):
    p = _scenario(tmp_path, SMALL.replace('name = "s"\n', f'name = "s"\n{field} = {value}\n'))
    _clear_error(run_cli("simulate", str(p), "--out", str(tmp_path / "run"), cwd=tmp_path),
                 field)
    assert not (tmp_path / "run").exists()


def test_out_is_a_file_or_under_one(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    _clear_error(run_cli("up", "--out", str(f), cwd=tmp_path), "not a directory")
    _clear_error(run_cli("up", "--out", str(f / "run"), cwd=tmp_path), "is a file")
    assert f.read_text() == "x"


@pytest.mark.skipif(os.geteuid() != 0 and not os.environ.get("CI"),
                    reason="mounting a read-only tmpfs needs root (CI runs as root)")
def test_out_on_a_read_only_filesystem(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], check=True,
                   timeout=30)
    try:
        _clear_error(run_cli("up", "--out", str(ro / "run"), cwd=tmp_path), "not writable")
    finally:
        subprocess.run(["umount", str(ro)], check=True, timeout=30)


@pytest.mark.parametrize("opts", [["--fleet", "a/b*"], ["--only", "foo"]])
def test_bad_fleet_or_selection_leaves_no_run_directory(tmp_path, opts):
    _clear_error(run_cli("up", *opts, "--out", str(tmp_path / "run"), cwd=tmp_path))
    assert not (tmp_path / "run").exists()


def test_a_fleet_too_large_for_this_machine(tmp_path):
    out = _clear_error(run_cli("up", "--agents", "256", "--scenario", "open40", "--out",
                               str(tmp_path / "run"), cwd=tmp_path), "GB", "--force")
    assert "memory_per_process_mb" in out and not (tmp_path / "run").exists()


def test_infinite_speed(tmp_path):
    res = run_cli("up", "--mode", "realtime", "--speed", "inf", "--out", str(tmp_path / "run"),
                  cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stdout + res.stderr
    assert "--speed" in res.stdout + res.stderr and not (tmp_path / "run").exists()


def test_link_faults_need_a_tcp_or_tls_router(tmp_path):
    _clear_error(run_cli("up", "--connect", "udp/127.0.0.1:7447", "--insecure", "--fault",
                         "delay:agent1=100ms@1s+2s", "--out", str(tmp_path / "run"),
                         cwd=tmp_path), "tcp/ or tls/HOST:PORT")
    assert not (tmp_path / "run").exists()


# --------------------------------------------------------------------------- security
def test_another_router_needs_the_fleets_secrets_or_insecure(tmp_path):
    out = _clear_error(run_cli("up", "--connect", "tcp/127.0.0.1:7447", "--out",
                               str(tmp_path / "run"), cwd=tmp_path), "--secrets", "--insecure")
    assert "credentials" in out and not (tmp_path / "run").exists()


def test_a_router_reachable_from_other_hosts_needs_credentials(tmp_path):
    _clear_error(run_cli("router", "--listen", "tcp/0.0.0.0:7447", "--insecure", cwd=tmp_path),
                 "tcp/0.0.0.0:7447", "--secrets")
    _clear_error(run_cli("router", "--listen", "tcp/127.0.0.1:7447", cwd=tmp_path),
                 "--secrets", "--insecure")


def test_secrets_of_another_fleet_or_size_are_refused(tmp_path):
    assert run_cli("secrets", "init", str(tmp_path / "s"), "--agents", "2", "--fleet", "f1",
                   cwd=tmp_path).returncode == 0
    for extra, needle in ((["--fleet", "f2"], "fleet 'f1'"), (["--agents", "4"], "2 agents")):
        _clear_error(run_cli("up", "--secrets", str(tmp_path / "s"), "--fleet", "f1", *extra,
                             "--out", str(tmp_path / "run"), cwd=tmp_path), needle)
    _clear_error(run_cli("secrets", "init", str(tmp_path / "s"), "--agents", "2",
                         cwd=tmp_path), "not empty")
    _clear_error(run_cli("up", "--secrets", str(tmp_path / "nothing"), "--out",
                         str(tmp_path / "run"), cwd=tmp_path), "fleet.json")
    _clear_error(run_cli("up", "--secrets", str(tmp_path / "s"), "--insecure", "--out",
                         str(tmp_path / "run"), cwd=tmp_path), "--insecure")
    assert not (tmp_path / "run").exists()


def test_a_bad_zenoh_config_file_names_itself(tmp_path):
    bad = tmp_path / "z.json5"
    bad.write_text("{ transport: { nonsense: 1 } }")
    _clear_error(run_cli("up", "--zenoh-config", str(bad), "--out", str(tmp_path / "run"),
                         cwd=tmp_path), str(bad), "nonsense")
    assert not (tmp_path / "run").exists()


def test_status_needs_credentials(tmp_path):
    _clear_error(run_cli("status", "--connect", "tcp/127.0.0.1:1", cwd=tmp_path), "--secrets")


# --------------------------------------------------------------------------- rough edges
@pytest.mark.parametrize("cmd", [
    ["status", "--insecure", "--connect", "localhost:7447"],
    ["up", "--insecure", "--connect", "localhost:7447"],
    ["router", "--insecure", "--listen", "localhost:7447"],
    ["agent", "--id", "1", "--insecure", "--connect", "localhost:7447"],
])
def test_an_endpoint_without_its_protocol_is_named(tmp_path, cmd):
    _clear_error(run_cli(*cmd, cwd=tmp_path), "'localhost:7447' is not PROTOCOL/ADDRESS",
                 "tcp/127.0.0.1:7447")
    assert list(tmp_path.iterdir()) == []


def test_plan_on_a_map_image_points_to_its_yaml(tmp_path, shared_data):
    depot = shared_data / "maps" / "nav2_depot"
    _clear_error(run_cli("plan", str(depot / "depot.pgm"), "--start", "1,1", "--goal", "5,5",
                         cwd=tmp_path), "a map image", str(depot / "depot.yaml"))


def test_report_and_experiment_name_what_is_missing(tmp_path):
    _clear_error(run_cli("report", str(tmp_path / "nothing"), cwd=tmp_path),
                 "no such run directory")
    (tmp_path / "empty").mkdir()
    _clear_error(run_cli("report", str(tmp_path / "empty"), cwd=tmp_path),
                 "no scenario.toml in it")
    _clear_error(run_cli("experiment", "nosuch", cwd=tmp_path),
                 "not a bundled experiment", "kill-each-agent", "maps")


def test_faults_that_cannot_happen_are_refused_in_one_line(tmp_path):
    out = _clear_error(run_cli("up", "--insecure", "--fault", "kill:agent9@1s", "--out",
                               str(tmp_path / "r"), cwd=tmp_path), "no agent9")
    assert "(top level)" not in out and "Value error" not in out
    _clear_error(run_cli("up", "--insecure", "--fault", "freeze:agent1@5s+0s", "--out",
                         str(tmp_path / "r"), cwd=tmp_path), "duration_s")
    _clear_error(run_cli("up", "--insecure", "--fault", "kill:agent1@500s", "--out",
                         str(tmp_path / "r"), cwd=tmp_path), "after the run's end")
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_up_with_no_router_leaves_no_run_directory(tmp_path):
    """Nobody listens at --connect: up waits the start-up timeout (60 s), says so, and
    removes the run directory it had made, which holds nothing but its scenario."""
    from netutil import free_port

    res = run_cli("up", "--insecure", "--connect", f"tcp/127.0.0.1:{free_port()}", "--out",
                  str(tmp_path / "r"), cwd=tmp_path, timeout_s=300)
    out = res.stdout + res.stderr
    assert res.returncode == 1 and "Traceback" not in out, out[-3000:]
    assert "waiting for the router" in out and "no router at" in out
    assert not (tmp_path / "r").exists()


def test_up_takes_its_scenario_and_overrides_as_simulate_does(tmp_path):
    """``up SCENARIO --shape`` (like simulate): the same refusal, naming the same agents."""
    args = ["scenario1", "--shape", "line", "--agents", "12"]
    sim = _clear_error(run_cli("simulate", *args, "--out", str(tmp_path / "s"), cwd=tmp_path),
                       "agent 12")
    up = _clear_error(run_cli("up", *args, "--insecure", "--out", str(tmp_path / "u"),
                              cwd=tmp_path), "agent 12")
    assert sim.strip().splitlines()[-1] == up.strip().splitlines()[-1]
    _clear_error(run_cli("up", "scenario1", "--scenario", "scenario2", "--insecure",
                         cwd=tmp_path), "two scenarios")


def test_an_error_that_names_a_table_keeps_its_brackets(tmp_path):
    """A message is text, not console markup: "[maps] ros_dir" once printed as " ros_dir"."""
    (tmp_path / "x.toml").write_text('name = "x"\n[maps]\nros_dir = "nowhere"\n')
    _clear_error(run_cli("experiment", str(tmp_path / "x.toml"), "--out", str(tmp_path / "o"),
                         cwd=tmp_path), "[maps] ros_dir", "no map_server YAML")
