"""Commands on a running ``up`` by its run directory (its ``fleet.json``): logs, stop."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Annotated

import typer

from dfcoa_net.cli.app import app, console, fail

RunDirArg = Annotated[Path, typer.Argument(help="The run directory of dfcoa-net up.",
                                           show_default=False)]


@app.command()
def logs(run_dir: RunDirArg,
         role: Annotated[str | None, typer.Option(
             help="Only this process's log: world, leader, recorder, router, agent2, ...")] = None,
         follow: Annotated[bool, typer.Option(
             "--follow", "-f", help="Keep printing new lines until the fleet ends or Ctrl-C.")
             ] = False,
         lines: Annotated[int, typer.Option(min=0, help="Lines of each log to start with.")] = 20,
         ) -> None:
    """Print the processes' logs of a run (RUN_DIR/logs), each line with its process's name."""
    from dfcoa_net.ops.status import read_fleet_file, supervisor_alive

    folder = run_dir / "logs"
    if not folder.is_dir():
        raise fail(f"{run_dir}: no logs in it" if run_dir.is_dir() else
                   f"{run_dir}: no such run directory")
    files = sorted(folder.glob("*.log"))
    if role is not None:
        files = [f for f in files if f.stem == role]
        if not files:
            raise fail(f"--role {role}: no such log in {folder} (there are: "
                       f"{', '.join(f.stem for f in sorted(folder.glob('*.log')))})")
    width = max(len(f.stem) for f in files) if files else 0
    offsets = {}
    for f in files:
        text = f.read_text(errors="replace")
        for line in text.splitlines()[-lines:] if lines else []:
            console.print(f"{f.stem:>{width}} | {line}", highlight=False, markup=False)
        offsets[f] = len(text.encode())
    while follow:
        try:
            running = supervisor_alive(read_fleet_file(run_dir))
        except ValueError:
            running = False
        for f in sorted(folder.glob("*.log")):
            if role is not None and f.stem != role:
                continue
            with f.open("rb") as fh:
                fh.seek(offsets.get(f, 0))
                new = fh.read()
            offsets[f] = offsets.get(f, 0) + len(new)
            for line in new.decode(errors="replace").splitlines():
                console.print(f"{f.stem:>{width}} | {line}", highlight=False, markup=False)
        if not running:
            break
        time.sleep(0.5)


@app.command()
def stop(run_dir: RunDirArg,
         timeout_s: Annotated[float, typer.Option(
             min=1, help="Wait this long for the fleet to end.")] = 60.0) -> None:
    """End a running up (as its Ctrl-C does): the fleet stops, and what it recorded is kept."""
    from dfcoa_net.ops.status import read_fleet_file, supervisor_alive

    try:
        info = read_fleet_file(run_dir)
    except ValueError as exc:
        raise fail(str(exc)) from exc
    if not supervisor_alive(info):
        raise fail(f"{run_dir}: its fleet is not running")
    pid = int(info["supervisor_pid"])
    os.kill(pid, signal.SIGINT)
    console.print(f"asked up (pid {pid}) to stop the fleet '{info['fleet']}'", highlight=False)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if not _running(pid):
            console.print("stopped; the run directory keeps what it recorded", highlight=False)
            return
        time.sleep(0.2)
    raise fail(f"up (pid {pid}) still runs after {timeout_s:g} s")


def _running(pid: int) -> bool:
    """Whether ``pid`` still runs (a zombie, exited but not yet reaped by its parent, does
    not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")
