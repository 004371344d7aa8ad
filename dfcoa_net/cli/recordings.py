"""``dfcoa-net mcap``: a recording read back as Foxglove reads it (``dfcoa_net.viz.check``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dfcoa_net.cli.app import app, console, fail


@app.command()
def mcap(
    path: Annotated[Path, typer.Argument(help="A run directory, or its run.mcap.")],
    snapshot: Annotated[Path | None, typer.Option(
        help="Draw the scene Foxglove shows into this PNG (map, plan, robots, scans, slots).")
    ] = None,
    at: Annotated[float, typer.Option(min=0, help="The snapshot's simulated time (s).")] = 30.0,
) -> None:
    """List the recording's channels with their schemas, and how many of their messages decode
    with only the schema the file carries (Foxglove's protobuf schemas, JSON)."""
    from rich.table import Table

    from dfcoa_net.viz import check

    file = path / "run.mcap" if path.is_dir() else path
    if not file.is_file():
        raise fail(f"{path}: no run.mcap there")
    try:
        rows = check.channels(file)
    except Exception as exc:  # noqa: BLE001 - not an MCAP file, or cut short in its header
        raise fail(f"{file}: not a readable MCAP file ({exc})") from exc
    table = Table(title=f"{file}: {len(rows)} channels")
    for col, justify in (("topic", "left"), ("schema", "left"), ("encoding", "left"),
                         ("messages", "right"), ("decoded", "right")):
        table.add_column(col, justify=justify, overflow="fold")
    for r in rows:
        table.add_row(r["topic"], r["schema"], r["encoding"], str(r["messages"]),
                      str(r["decoded"]))
    console.print(table)
    bad = [r["topic"] for r in rows if r["decoded"] != r["messages"]]
    if bad:
        console.print(f"error: messages that do not decode on {', '.join(bad)}", markup=False)
    if snapshot is not None:
        try:
            drawn = check.snapshot(file, at, snapshot)
        except ValueError as exc:
            raise fail(str(exc)) from exc
        console.print(f"{snapshot}: {drawn['robots']} robots, {drawn['scans']} scans "
                      f"({drawn['scan_points']} points), {drawn['slots']} slots at t = {at:g} s",
                      highlight=False)
    raise typer.Exit(1 if bad else 0)
