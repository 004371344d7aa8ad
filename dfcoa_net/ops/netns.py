"""Hosts on one machine: Linux network namespaces on one switch (docs/design.md section 1,
"Scale-out").

``NetnsLab(n)`` makes ``n`` host namespaces and a switch namespace holding a bridge; each host
has one veth link to the bridge and the address ``SUBNET.(i + 1)/24``. Nothing of it touches the
machine's own namespace: every interface is made inside a namespace of the lab, and deleting
the namespaces (on exit, also after an error) removes them all. It needs root and iproute2's
``ip``; ``NetnsError`` says which is missing in one line.

``tcp_links(pid)`` lists the established TCP connections of the namespace a process lives in
(from ``/proc/PID/net/tcp``): what crossed between the hosts.
"""

from __future__ import annotations

import os
import shutil
import socket
import struct
import subprocess
from pathlib import Path

IP_TIMEOUT_S = 30.0


class NetnsError(RuntimeError):
    """The lab cannot be built here (not root, no ``ip``, an ``ip`` command refused)."""


def missing_privilege() -> str | None:
    """Why network namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "root: network namespaces (ip netns add) stand for the hosts"
    if shutil.which("ip") is None:
        return "the ip command (iproute2) for the network namespaces"
    return None


def _ip(*args: str) -> None:
    try:
        done = subprocess.run(["ip", *args], capture_output=True, text=True,
                              timeout=IP_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetnsError(f"ip {' '.join(args)}: {exc}") from exc
    if done.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {done.stderr.strip()}")


class NetnsLab:
    """``n_hosts`` network namespaces on one bridge; a context manager that removes them."""

    def __init__(self, n_hosts: int, subnet: str = "10.231.9", tag: str | None = None):
        if not 1 <= n_hosts <= 200:
            raise ValueError(f"{n_hosts} hosts: 1 to 200")
        self.n_hosts, self.subnet = n_hosts, subnet
        self.tag = tag or str(os.getpid())
        self.switch = f"dfcoa-sw-{self.tag}"
        self.hosts = [f"dfcoa-h{i + 1}-{self.tag}" for i in range(n_hosts)]
        self._made: list[str] = []

    def address(self, i: int) -> str:
        """Host ``i``'s address (0-based)."""
        return f"{self.subnet}.{i + 1}"

    def argv(self, i: int, argv: list[str]) -> list[str]:
        """``argv`` run inside host ``i``'s namespace."""
        return ["ip", "netns", "exec", self.hosts[i], *argv]

    def __enter__(self) -> NetnsLab:
        why = missing_privilege()
        if why is not None:
            raise NetnsError(f"needs {why}")
        try:
            self._add(self.switch)
            _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.switch, "link", "set", "br0", "up")
            for i, ns in enumerate(self.hosts):
                self._add(ns)
                # made inside the namespaces: the machine's own never holds them
                _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name",
                    f"port{i + 1}", "netns", self.switch)
                _ip("-n", self.switch, "link", "set", f"port{i + 1}", "master", "br0")
                _ip("-n", self.switch, "link", "set", f"port{i + 1}", "up")
                _ip("-n", ns, "addr", "add", f"{self.address(i)}/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", "eth0", "up")
        except BaseException:
            self.close()
            raise
        return self

    def _add(self, ns: str) -> None:
        _ip("netns", "add", ns)
        self._made.append(ns)

    def close(self) -> None:
        """Delete every namespace made (their links go with them); never raises."""
        for ns in reversed(self._made):
            try:
                subprocess.run(["ip", "netns", "delete", ns], capture_output=True,
                               timeout=IP_TIMEOUT_S)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self._made.clear()

    def __exit__(self, *_exc) -> None:
        self.close()


def tcp_links(pid: int) -> set[tuple[str, int, str, int]]:
    """The established TCP connections of the network namespace of ``pid`` (local address and
    port, remote address and port), from /proc/PID/net/tcp; empty once it is gone."""
    def addr(field: str) -> tuple[str, int]:
        ip, port = field.split(":")
        return socket.inet_ntoa(struct.pack("<I", int(ip, 16))), int(port, 16)
    try:
        lines = Path(f"/proc/{pid}/net/tcp").read_text().splitlines()[1:]
    except OSError:
        return set()
    return {(*addr(f[1]), *addr(f[2])) for f in map(str.split, lines) if f[3] == "01"}
