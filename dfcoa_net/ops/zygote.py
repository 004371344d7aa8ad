"""The fork server: every process of a fleet forked from one pre-warmed Python (docs/design.md
section 1, "Lean processes").

Each UGV stays its own OS process with its own session, localisation and control; what they
share is the code. The zygote is started once per ``up``: it imports every role's modules,
numpy, scipy, numba and zenoh, loads every numba kernel from the cache (``warm_kernels``),
freezes the garbage collector's view of all of it (``gc.freeze``: a child's collections do not
write to those pages), and only then serves. No Zenoh session exists in it, and it runs no
thread of its own, so forking it is safe. A child's pages stay the zygote's until the child
writes to them (copy on write), so the interpreter, the libraries and the compiled kernels are
in memory once per host, not once per process (measured by ``bench up``: USS and PSS).

A request is a JSON line (argv, log file, environment); the zygote forks twice: the middle
process forks the child and exits at once, so the child is re-parented to the supervisor (a
child subreaper, ``PR_SET_CHILD_SUBREAPER``), which can then wait for it, signal it and read its
exit code like any child of its own (``ForkedProc``, the part of ``subprocess.Popen`` the
supervisor uses). The child arms its parent-death signal against the supervisor once it has
been re-parented (``dfcoa_net.cli.die_with_parent``). The zygote itself dies with the
supervisor and ignores Ctrl-C (the supervisor stops the fleet).
"""

from __future__ import annotations

import ctypes
import gc
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

_PR_SET_CHILD_SUBREAPER = 36
_PR_SET_NAME = 15
FORKED_ENV = "DFCOA_FORKED"  # set in a zygote's child: its parent becomes the supervisor


class ZygoteError(RuntimeError):
    """The fork server could not start or answer."""


class ForkedProc:
    """A child forked by the zygote and re-parented to this process: ``pid``, ``poll``,
    ``wait``, ``send_signal``, ``kill``, ``terminate`` and ``returncode`` as ``Popen`` has
    them."""

    def __init__(self, pid: int):
        self.pid, self.returncode = pid, None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # not (or no longer) ours: gone without a status
                self.returncode = -1
            else:
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout)
            time.sleep(0.01)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)


class Zygote:
    """The supervisor's side: start the fork server, ask it for children, close it."""

    def __init__(self, log: Path, env: dict[str, str], ready_timeout_s: float = 600.0):
        if not sys.platform.startswith("linux"):
            raise ZygoteError("the fork server needs Linux (a child subreaper)")
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
            raise ZygoteError(f"PR_SET_CHILD_SUBREAPER: {os.strerror(ctypes.get_errno())}")
        mine, theirs = socket.socketpair()
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "w") as fh:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "dfcoa_net.ops.zygote", str(theirs.fileno())],
                pass_fds=[theirs.fileno()], stdout=fh, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, env=env)
        theirs.close()
        self.sock, self.log = mine, log
        self.sock.settimeout(ready_timeout_s)
        self._file = self.sock.makefile("rwb")
        try:
            line = self._file.readline()
        except OSError as exc:
            line = b""
            reason = str(exc)
        else:
            reason = "it exited"
        word, _, took = line.strip().partition(b" ")
        if word != b"ready":
            self.close()
            raise ZygoteError(f"the fork server did not start ({reason}): see {log}")
        self.preload_s = float(took or 0.0)  # its imports and kernels (a first run compiles)
        self.sock.settimeout(30.0)

    def spawn(self, argv: list[str], log: Path, env: dict[str, str]) -> ForkedProc:
        """Fork ``dfcoa-net ARGV`` with its output appended to ``log``."""
        req = {"argv": list(argv), "log": str(log), "env": env}
        try:
            self._file.write(json.dumps(req).encode() + b"\n")
            self._file.flush()
            reply = json.loads(self._file.readline() or b"{}")
        except (OSError, ValueError) as exc:
            raise ZygoteError(f"the fork server did not answer ({exc}): see {self.log}") from exc
        if "pid" not in reply:
            raise ZygoteError(f"the fork server refused: {reply.get('error', 'no answer')}")
        return ForkedProc(int(reply["pid"]))

    def close(self) -> None:
        """End of requests: the zygote exits (and is killed if it does not, by its pid)."""
        for closing in (self._file.close, self.sock.close):
            try:
                closing()
            except OSError:
                pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


# ---------------------------------------------------------------------- the server side
def _preload() -> None:
    """Everything a fleet's processes import, and every kernel loaded from numba's cache."""
    import dfcoa_net.cli  # noqa: F401 - every command
    import dfcoa_net.net.session  # noqa: F401 - zenoh, the library only: no session yet
    from dfcoa_net.agents import process as _agent  # noqa: F401
    from dfcoa_net.fleet import warm_kernels
    from dfcoa_net.leader import process as _leader  # noqa: F401
    from dfcoa_net.recorder import process as _recorder  # noqa: F401
    from dfcoa_net.router import process as _router  # noqa: F401
    from dfcoa_net.viewer import process as _viewer  # noqa: F401 - up --view forks it too
    from dfcoa_net.world import process as _world  # noqa: F401

    warm_kernels()


def _become(req: dict, server_fd: int) -> None:
    """In the forked child: its own output, environment and signals, then ``dfcoa-net``."""
    rc = 1
    try:
        os.close(server_fd)
        out = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(out)
        os.close(null)
        os.environ.clear()
        os.environ.update(req["env"])
        os.environ[FORKED_ENV] = "1"
        _name(req["argv"])
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        sys.argv = ["dfcoa-net", *req["argv"]]
        from dfcoa_net.cli import main

        try:
            main()
            rc = 0
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 - the child must never return into the server loop
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)


def _name(argv: list[str]) -> None:
    """The child's name in ps and top (its command line stays the zygote's): dfcoa-agent3."""
    words = [a for a in argv if not a.startswith("-")]
    role = next((w for w in words if w in ("agent", "world", "leader", "record", "router",
                                           "view")), "child")
    ident = argv[argv.index("--id") + 1] if "--id" in argv else ""
    try:
        ctypes.CDLL(None).prctl(_PR_SET_NAME, f"dfcoa-{role}{ident}"[:15].encode(), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _spawn(req: dict, server_fd: int) -> int:
    """Fork twice (see the module docstring); the child's pid, once it is the supervisor's."""
    r, w = os.pipe()
    middle = os.fork()
    if middle == 0:
        try:
            os.close(r)
            child = os.fork()
            if child == 0:
                os.close(w)
                _become(req, server_fd)
            os.write(w, str(child).encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        data = fh.read()
    os.waitpid(middle, 0)  # once it is gone the child is re-parented to the supervisor
    return int(data)


def serve(fd: int) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    from dfcoa_net.cli import die_with_parent

    die_with_parent()
    t0 = time.monotonic()
    _preload()
    gc.collect()
    gc.freeze()  # the children's collections leave the preloaded objects' pages alone
    conn = socket.socket(fileno=fd)
    f = conn.makefile("rwb")
    f.write(f"ready {time.monotonic() - t0:.2f}\n".encode())
    f.flush()
    for line in f:
        try:
            reply = {"pid": _spawn(json.loads(line), fd)}
        except Exception as exc:  # noqa: BLE001 - a bad request is answered, not fatal
            reply = {"error": str(exc)}
        f.write(json.dumps(reply).encode() + b"\n")
        f.flush()
    return 0


if __name__ == "__main__":
    sys.exit(serve(int(sys.argv[1])))
