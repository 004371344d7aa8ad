"""What ``up`` shows while its fleet starts and runs (docs/design.md section 1, "Orchestration"):
the start-up (processes ready out of those started here), then a progress bar over simulated
time with the live formation error and control-loop latency.

Called by the supervisor on every turn of its wait and run phases (``run_fleet``'s
``on_poll``). The figures are the fleet's own, heard on the supervisor's session: the agents'
status (each agent's error to its slot, from its own estimate: the live FCE is the norm of their
mean, Eq. 6 on estimates, not the recorder's ground-truth figure) and the world's control-loop
histograms (``telemetry/*/hdr``, p99 read off by the sender). A host that runs part of the fleet
(``--only``) hears the status of its own agents only. On a terminal it is a rich progress
bar; elsewhere one plain line every ``every_s``.
"""

from __future__ import annotations

import math
import threading
import time

from rich.console import Console
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn

from dfcoa_net.net import keys


class UpProgress:
    """``on_poll`` of ``up``: use as a context manager around ``run_fleet``."""

    def __init__(self, n_ticks: int, dt_s: float, console: Console, every_s: float = 10.0):
        self.n_ticks, self.dt_s, self.console, self.every_s = n_ticks, dt_s, console, every_s
        self.lock = threading.Lock()
        self.errors: dict[int, tuple[float, float]] = {}  # agent id -> (e_x, e_y), newest
        self.p99_ms: float | None = None
        self._subscribed = False
        self._share: int | None = None  # how many agents this host runs (--only), None: all
        self._next_line = time.monotonic() + every_s
        self.bar = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                            TextColumn("{task.fields[info]}"), console=console,
                            transient=True) if console.is_terminal else None
        self.task = None

    def __enter__(self) -> UpProgress:
        if self.bar is not None:
            self.bar.start()
            self.task = self.bar.add_task("configuring (a first run compiles the kernels)",
                                          total=None, info="")
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.stop()

    def _on_status(self, _key: str, msg) -> None:
        with self.lock:
            self.errors[msg.agent_id] = (msg.e_x, msg.e_y)

    def _on_hdr(self, _key: str, msg) -> None:
        if msg.metric == "control_loop":
            self.p99_ms = msg.p99_ms

    def fce_m(self) -> float | None:
        """|mean over agents of their slot errors|: the formation's centroid error as the
        agents' estimates see it."""
        with self.lock:
            errs = list(self.errors.values())
        if not errs:
            return None
        return math.hypot(sum(e[0] for e in errs) / len(errs), sum(e[1] for e in errs) / len(errs))

    def info(self, tick: int) -> str:
        fce, p99 = self.fce_m(), self.p99_ms
        return (f"t {tick * self.dt_s:6.1f} / {self.n_ticks * self.dt_s:.0f} s"
                + ("" if fce is None else f" | FCE {fce:.2f} m (" + (
                    "agents' estimates" if self._share is None else
                    f"estimates of this host's {self._share} agents") + ")")
                + ("" if p99 is None else f" | loop p99 {p99:.1f} ms"))

    def __call__(self, sup) -> None:
        if not self._subscribed and sup.shell is not None:
            fleet = sup.shell.fleet
            # a host with part of the fleet (--only) hears only its own agents: every status
            # of 64 agents cost each of four hosts' supervisors 4.5 ms of CPU a tick
            # (bench scale, 64 agents on 4 hosts), 1/16 of a core each for a progress line
            self._share = None if sup.req.only is None else len(sup.req.selection.agent_ids)
            for key in ([keys.all_status(fleet)] if self._share is None else
                        [keys.status(fleet, i) for i in sup.req.selection.agent_ids]):
                sup.shell.subscribe("status", key, self._on_status)
            sup.shell.subscribe("hdr", keys.all_telemetry(sup.shell.fleet, "hdr"), self._on_hdr)
            self._subscribed = True
        tick = sup.watch.newest_tick()
        started = sup.waited_for()
        if tick < 0:
            from dfcoa_net.ops.supervisor import token_of

            ready = sum(sup.watch.has(*token_of(n)) for n in started)
            text, info = f"starting: {ready}/{len(started)} processes ready", ""
        else:
            text, info = "running", self.info(tick)
        if self.bar is not None:
            self.bar.update(self.task, description=text, info=info,
                            total=None if tick < 0 else self.n_ticks,
                            completed=max(tick + 1, 0))
        elif time.monotonic() >= self._next_line:
            self._next_line = time.monotonic() + self.every_s
            self.console.print(f"{text}{' | ' + info if info else ''}", highlight=False,
                               markup=False)
