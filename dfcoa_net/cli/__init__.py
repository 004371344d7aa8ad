"""The ``dfcoa-net`` command line: thin typer commands that delegate to the library.

One module per group of commands (``runs``: in this process; ``ops``: a networked fleet;
``roles``: the processes of a fleet; ``fleetctl``: logs and stop of a running one; ``bench``:
benchmarks; ``recordings``: a recording read as Foxglove reads it); ``app`` holds what they share.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time

from dfcoa_net.cli import (  # noqa: F401 - registers the commands
    bench,
    fleetctl,
    ops,
    recordings,
    roles,
    runs,
    secrets,
    soak,
)
from dfcoa_net.cli.app import app, err_console

PARENT_ENV = "DFCOA_PARENT_PID"  # set by the supervisor for every process it starts
_PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """A process the supervisor started gets SIGTERM when the supervisor dies, even by
    SIGKILL (Linux's parent-death signal), and closes cleanly on it; where the parent is
    already gone, it stops at once. Set here, in the child, not in a ``preexec_fn``: the
    supervisor runs Zenoh threads, and forking with threads must not run Python code."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith("linux"):
        return
    if os.environ.get("DFCOA_FORKED"):  # forked by the zygote: arm only once re-parented
        end = time.monotonic() + 5.0  # to the supervisor (the middle process exits at once)
        while str(os.getppid()) != parent and time.monotonic() < end:
            time.sleep(0.002)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return  # no prctl: the watchdog on the supervisor's token still applies
    if str(os.getppid()) != parent:  # it died before the signal was armed
        sys.exit(143)


def main() -> None:
    die_with_parent()
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)


__all__ = ["app", "main"]
