"""The ``dfcoa-net`` command line: thin typer commands that delegate to the library.

One module per group of commands (``runs``: in this process; ``ops``: a networked fleet;
``roles``: the processes of a fleet; ``bench``: benchmarks); ``app`` holds what they share.
"""

from __future__ import annotations

import sys

from dfcoa_net.cli import bench, ops, roles, runs  # noqa: F401 - registers the commands
from dfcoa_net.cli.app import app, err_console


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)


__all__ = ["app", "main"]
