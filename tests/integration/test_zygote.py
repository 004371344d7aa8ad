"""The fork server: children forked from one pre-warmed Python are this process's own (it can
wait for them, signal them, read their exit codes), write their own logs, and share the
server's pages (their unique memory is a fraction of their resident memory)."""

from __future__ import annotations

import os
import signal
import socket

import psutil
import pytest
from netutil import free_port, wait_for

from dfcoa_net.ops.zygote import Zygote


@pytest.fixture
def zygote(tmp_path):
    z = Zygote(tmp_path / "zygote.log", {**os.environ, "DFCOA_PARENT_PID": str(os.getpid())})
    yield z
    z.close()
    assert z.proc.poll() is not None  # the server is gone with its socket


def test_children_are_ours_with_their_exit_codes_and_logs(zygote, tmp_path):
    ok = zygote.spawn(["--version"], tmp_path / "ok.log", dict(os.environ))
    bad = zygote.spawn(["simulate", "no-such-scenario"], tmp_path / "bad.log", dict(os.environ))
    assert ok.wait(timeout=60) == 0 and bad.wait(timeout=60) == 2
    assert (tmp_path / "ok.log").read_text().startswith("dfcoa-net ")
    assert "no-such-scenario" in (tmp_path / "bad.log").read_text()


def test_a_child_shares_the_servers_pages_and_stops_on_a_signal(zygote, tmp_path):
    # a router: a real Zenoh session opened in the forked child, until Ctrl-C
    port = free_port()
    child = zygote.spawn(["router", "--listen", f"tcp/127.0.0.1:{port}", "--insecure"],
                         tmp_path / "router.log", dict(os.environ))
    assert wait_for(lambda: _listening(port), 60.0), (tmp_path / "router.log").read_text()
    ps = psutil.Process(child.pid)
    assert ps.ppid() == os.getpid()  # re-parented: the supervisor's own child
    assert ps.name() == "dfcoa-router"
    mem = ps.memory_full_info()
    assert mem.uss < 0.5 * mem.rss  # most of it is the server's pages, shared
    child.send_signal(signal.SIGINT)
    assert child.wait(timeout=30) == 0
    assert child.poll() == 0  # reaped once, the code stays


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0
