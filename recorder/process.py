"""``dfcoa-net record``: collects what the fleet publishes and writes the run directory.

Open, subscribe to every topic of the fleet, decode strictly by key (bad messages are dropped
and counted), write every valid message as received into the run's MCAP file and keep per tick,
in the ``Collector``, the world's truth, VL(k), each agent's command and status. Phases
(docs/design.md section 9):

- record, until the world declares the mission done (or SIGINT/SIGTERM);
- drain: after the world's last word (``MissionEnd``) it waits, up to
  ``NetworkConfig.drain_grace_s``, until it holds every tick up to the last one; what is still
  missing then is counted and reported, never silent;
- finish: the session closes first (no message can arrive into a closed file), then the MCAP
  file gets its summary and footer, and ``arrays.npz``, ``metrics.json``, ``report.md`` and
  ``plots/`` are written.

A full disk is a clear, fast stop: a reserve file keeps room for finishing; when free space runs
below it (watched every second) or a write fails, the recorder stops writing, frees the
reserve, finishes the MCAP and the metrics from what it holds, says "disk full at <path>" and
exits with ``EXIT_DISK_FULL`` (the supervisor then stops the mission). Started with ``--resume``
(after a restart) it writes the next segment, ``run.N.mcap``, records the gap as an event, and
builds the run's figures from every segment.

``--soak`` (docs/design.md section 12): nothing is kept per tick. The recording goes into
segments ``run-NNNN.mcap`` (a new one every ``soak.segment_s`` or ``soak.segment_mb``, the
oldest deleted beyond ``soak.keep_segments``), and ``SoakFiles`` appends the latency log, the
message counts, the events and each lap's figures as they come.
"""

from __future__ import annotations

import time
from pathlib import Path

from dfcoa_net.config import Mode, NetworkConfig, Scenario
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages, mission_check
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.net.validate import DecodeError
from dfcoa_net.recorder.sink import FULL, Sink
from dfcoa_net.recorder.soak import SoakFiles
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.collector import Collector, kind_of, mcap_segments, recording_from_mcap
from dfcoa_net.rundir.files import EXIT_DISK_FULL, mission_files, save_recording, write_atomic
from dfcoa_net.rundir.outputs import write_outputs
from dfcoa_net.state import Event
from dfcoa_net.viz.layout import layout_for
from dfcoa_net.viz.scene import FleetScene


def _decode(sh: ProcessShell, key: str, payload: bytes) -> tuple[str, object] | None:
    """(kind, message) of a payload on one of the fleet's keys; None (counted) otherwise."""
    kind = kind_of(key, sh.fleet)
    if kind is None:
        return None
    try:
        return kind, messages.decode(kind, payload, sh.limits)
    except DecodeError as exc:
        sh.drops.note(exc)
        return None


def _record(sh: ProcessShell, sink: Sink, every_second=lambda: None) -> None:
    """Until the mission is over, or the disk is full (checked every second)."""
    next_check = 0.0
    while sh.running(0.2):
        if time.monotonic() >= next_check:
            next_check = time.monotonic() + 1.0
            if sink.low_on_space():
                return
            every_second()


def run_recorder(scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig, run_dir: Path,
                 mode: Mode = Mode.lockstep, plots: bool = True, resume: bool = False,
                 soak: bool = False) -> int:
    if soak:
        return _run_soak(scenario, grid, net, run_dir, mode)
    setup = fleet_setup(scenario, grid)
    col = Collector(setup.n_agents, scenario.n_ticks, net.tick_horizon)
    run_dir.mkdir(parents=True, exist_ok=True)
    earlier = mcap_segments(run_dir) if resume else []
    segment = run_dir / (f"run.{len(earlier)}.mcap" if earlier else "run.mcap")
    sink = Sink(run_dir, segment, scenario.supervisor.disk_reserve_mb,
                scene=FleetScene(setup) if scenario.supervisor.record_foxglove else None,
                attachments=None if earlier else mission_files(scenario))
    sink.describe("dfcoa.run", {"mode": mode.value, "scenario": scenario.name,
                                "agents": setup.n_agents, "seed": scenario.seed,
                                "secured": net.secrets is not None})
    with ProcessShell("recorder", 0, net, messages.Limits.of(scenario)) as sh:
        gap = [bool(earlier)]  # a restarted recorder records where its record resumes

        def on_any(key: str, payload: bytes) -> None:
            if (got := _decode(sh, key, payload)) is None:
                return
            kind, msg = got
            if kind not in Collector.KINDS:
                sink.write(key, kind, payload, msg)
                return
            refused = col.add(kind, msg)
            if refused is not None:
                sh.drop(kind, refused, f"tick {getattr(msg, 'tick', '?')}")
                return
            sink.write(key, kind, payload, msg)  # every valid, plausible message, as received
            if kind == "truth" and gap[0]:
                gap[0] = False
                event = Event("recorder", "gap", "recorder", "restart", msg.tick,
                              msg.tick * scenario.dt_s, time.time(), "recorder restarted")
                col.add("event", event)
                sink.write(keys.events(sh.fleet), "event", messages.encode(event), event)

        sh.subscribe_raw(keys.everything(sh.fleet), on_any)
        sh.leave_with_world()  # the world finished (or died): the mission is over
        other_mission = mission_check.watch(sh, setup.digest, scenario.name)
        sh.ready()
        _record(sh, sink)
        if sh.world_ended.is_set() and not sink.full:
            end = time.monotonic() + net.drain_grace_s
            while not col.complete() and time.monotonic() < end and not sink.full:
                time.sleep(0.05)
        sh.flush_telemetry()
        sh.fs.close()  # no message may arrive while the file closes
        sink.close({"invalid_messages": sh.drops.total})
    if other_mission.is_set():
        return mission_check.EXIT_MISMATCH  # nothing of another mission is this run's
    if sink.full:
        sh.log.error("disk full at %s: the recording stopped; the figures cover what was "
                     "recorded", run_dir)
    if earlier:
        rec, invalid = recording_from_mcap(mcap_segments(run_dir), scenario, grid)
    else:
        rec = col.recording(Recording.empty(scenario, setup.offsets, setup.plan, mode.value))
        invalid = sh.drops.total
    if rec.missing_ticks:
        sh.log.warning("%d ticks missing from the record (first %d)", len(rec.missing_ticks),
                       rec.missing_ticks[0])
    if rec.ticks == 0:
        sh.log.error("nothing was recorded")
        return EXIT_DISK_FULL if sink.full else 4
    # the figures first: on a full disk they are what the reserve's room is for
    write_outputs(rec, grid, scenario, run_dir, plots=plots and not sink.full,
                  invalid_messages=invalid, insecure=net.secrets is None)
    if scenario.supervisor.record_foxglove:  # opens run.mcap in Foxglove with a useful view
        write_atomic(run_dir / "foxglove-layout.json", layout_for(setup))
    try:
        save_recording(rec, run_dir / "arrays.npz")
    except OSError as exc:
        if exc.errno not in FULL:
            raise
        sh.log.error("disk full at %s: arrays.npz not written (run.mcap has it all)", run_dir)
    return EXIT_DISK_FULL if sink.full else 0



def _run_soak(scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig, run_dir: Path,
              mode: Mode) -> int:
    setup = fleet_setup(scenario, grid)
    run_dir.mkdir(parents=True, exist_ok=True)
    files = SoakFiles(run_dir, scenario, grid, setup.offsets, setup.plan)
    first, _ = files.next_segment()
    sink = Sink(run_dir, first, scenario.supervisor.disk_reserve_mb)
    sink.describe("dfcoa.run", {"mode": mode.value, "scenario": scenario.name,
                                "agents": setup.n_agents, "seed": scenario.seed, "soak": True,
                                "secured": net.secrets is not None})
    with ProcessShell("recorder", 0, net, messages.Limits.of(scenario)) as sh:

        def on_any(key: str, payload: bytes) -> None:
            if (got := _decode(sh, key, payload)) is not None:
                sink.write(key, got[0], payload)
                files.on(*got)

        sh.subscribe_raw(keys.everything(sh.fleet), on_any)
        sh.leave_with_world()
        other_mission = mission_check.watch(sh, setup.digest, scenario.name)
        sh.ready()

        def rotate() -> None:
            if files.segment_due(sink.opened_at, sink.size_bytes()):
                sink.rotate(*files.next_segment())

        _record(sh, sink, every_second=rotate)
        if sh.world_ended.is_set() and not sink.full:
            time.sleep(min(2.0, net.drain_grace_s))  # the last telemetry and laps arrive
        sh.flush_telemetry()
        sh.fs.close()
        sink.close({"invalid_messages": sh.drops.total})
        files.close()
    if other_mission.is_set():
        return mission_check.EXIT_MISMATCH
    if sink.full:
        sh.log.error("disk full at %s: the recording stopped", run_dir)
        return EXIT_DISK_FULL
    sh.log.info("soak record: %d laps, segments up to %s", files.laps_closed, sink.segment.name)
    return 0
