"""``dfcoa-net record``: collects what the fleet publishes and writes the run directory.

Open, subscribe to every topic of the fleet, decode strictly by key (bad messages are dropped
and counted), write every valid message as received into ``run.mcap`` (flushed as it goes) and
keep per tick, in the ``Collector``, the world's truth, VL(k), each agent's command and status.
When the world declares the mission done (or on SIGINT/SIGTERM) it assembles the same
``Recording`` the in-process engine builds and writes ``arrays.npz``, ``metrics.json``,
``report.md`` and ``plots/`` (docs/design.md section 9); ``dfcoa-net report`` can rebuild
everything from ``run.mcap`` alone.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from dfcoa_net.config import Mode, NetworkConfig, Scenario
from dfcoa_net.fleet import fleet_setup
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.net import keys, messages
from dfcoa_net.net.scaffold import ProcessShell
from dfcoa_net.net.validate import DecodeError
from dfcoa_net.recording import Recording
from dfcoa_net.rundir.collector import Collector, kind_of
from dfcoa_net.rundir.files import save_recording
from dfcoa_net.rundir.mcap_log import McapLog
from dfcoa_net.rundir.outputs import write_outputs


def run_recorder(scenario: Scenario, grid: OccupancyGrid, net: NetworkConfig, run_dir: Path,
                 mode: Mode = Mode.lockstep, plots: bool = True) -> int:
    setup = fleet_setup(scenario, grid)
    col = Collector(setup.n_agents)
    run_dir.mkdir(parents=True, exist_ok=True)
    log = McapLog(run_dir / "run.mcap")
    log.metadata("dfcoa.run", {"mode": mode.value, "scenario": scenario.name,
                               "agents": setup.n_agents, "seed": scenario.seed})
    log_lock = threading.Lock()
    with ProcessShell("recorder", 0, net, messages.Limits.of(scenario)) as sh:

        def on_any(key: str, payload: bytes) -> None:
            kind = kind_of(key, sh.fleet)
            if kind is None:
                return
            try:
                msg = messages.decode(kind, payload, sh.limits)
            except DecodeError as exc:
                sh.drops.note(exc)
                return
            with log_lock:  # every valid message of every topic, as received
                log.write(key, kind, payload, time.time_ns())
            if kind in Collector.KINDS and not col.add(kind, msg):
                sh.drop(kind, "stale", "repeated tick")

        try:
            sh.subscribe_raw(keys.everything(sh.fleet), on_any)
            sh.leave_with_world()  # the world finished (or died): the mission is over
            sh.ready()
            while sh.running(0.2):
                pass
        finally:
            sh.fs.close()  # no message may arrive while the file closes
            with log_lock:
                log.metadata("dfcoa.recorder", {"invalid_messages": sh.drops.total})
                log.close()
    rec = col.recording(Recording.empty(scenario, setup.offsets, setup.plan, mode.value))
    if rec.ticks == 0:
        sh.log.error("nothing was recorded")
        return 4
    save_recording(rec, run_dir / "arrays.npz")
    write_outputs(rec, grid, scenario, run_dir, plots=plots, invalid_messages=sh.drops.total)
    return 0
