"""``resources.csv``: every process of the fleet sampled every few seconds (design 12).

With psutil, per process: RSS and USS (the memory only it holds: what a leak grows), CPU %
since the last sample, threads and open file descriptors; the supervisor itself is sampled
too. A row is appended and flushed per process and sample, so a soak cut short keeps them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import psutil

from dfcoa_net.rundir.files import AppendCsv

FIELDS = ("t_s", "wall_s", "name", "pid", "rss_mb", "uss_mb", "cpu_pct", "threads", "fds")


class ResourceLog:
    def __init__(self, path: Path, every_s: float, t0_s: float):
        self.every_s, self.t0_s = every_s, t0_s
        self._csv = AppendCsv(path, FIELDS)
        self._ps: dict[int, psutil.Process] = {}
        self._next = 0.0
        self.last: dict[str, float] = {}  # name -> RSS (MB) at the newest sample

    def poll(self, procs: list[tuple[str, int]]) -> None:
        """Sample ``(name, pid)`` of every live process (and this one) when one is due."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.every_s
        wall = time.time()
        for name, pid in [*procs, ("supervisor", os.getpid())]:
            ps = self._ps.get(pid)
            try:
                first = ps is None
                if first:
                    ps = self._ps[pid] = psutil.Process(pid)
                with ps.oneshot():
                    mem = ps.memory_full_info()
                    # the first call only starts the CPU measurement: no figure yet
                    cpu = ps.cpu_percent(None)
                    row = (round(wall - self.t0_s, 2), round(wall, 3), name, pid,
                           round(mem.rss / 1e6, 2), round(mem.uss / 1e6, 2),
                           "" if first else round(cpu, 1), ps.num_threads(), ps.num_fds())
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                self._ps.pop(pid, None)
                continue
            self._csv.row(dict(zip(FIELDS, row, strict=True)), flush=False)
            self.last[name] = row[4]
        self._csv.flush()
        live = {pid for _n, pid in procs} | {os.getpid()}
        for pid in [p for p in self._ps if p not in live]:
            del self._ps[pid]

    def close(self) -> None:
        self._csv.close()
