"""The supervisor's fault executor (docs/design.md section 8): the shell around ``FaultTimeline``.

Owns the link proxies of the faulted processes and the fault actions on the processes: kill is
SIGKILL, freeze is SIGSTOP then SIGCONT, restart is SIGKILL and, after the gap, the same
command again with ``--resume`` (an agent resumes from its checkpoint, a leader takes over from
the last VL state). delay, partition and reset act on the target's ``LinkProxy``: every byte of
that process's Zenoh traffic passes it. Faults are timed in simulated time, read from the world's
clock as the supervisor's session sees it; every start and end is published as an ``Event``
through that session (the recorder puts it in ``run.mcap``) and printed.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable

from dfcoa_net.config import FaultConfig
from dfcoa_net.net import messages
from dfcoa_net.net.proxy import LinkProxy
from dfcoa_net.ops.faults import FaultAction, FaultTimeline, format_fault
from dfcoa_net.state import Event


def endpoint_port(endpoint: str) -> tuple[str, int]:
    """("127.0.0.1", 7447) from "tcp/127.0.0.1:7447" (or tls/: the proxy forwards the bytes
    of a TLS link as they are)."""
    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if proto not in ("tcp", "tls") or not host or not port.isdigit():
        raise ValueError(f"{endpoint!r}: link faults need a tcp/ or tls/HOST:PORT router "
                         "endpoint")
    return host, int(port)


class FaultRunner:
    """Runs one fleet's fault schedule. ``group`` is the supervisor's ``ProcessGroup``;
    ``start_again(name)`` starts a restarted process (the supervisor knows its arguments);
    ``clock_tick()`` is the newest world tick seen (-1: none yet) and ``publish(event)`` sends
    an ``Event`` to the fleet, both through the supervisor's session."""

    def __init__(self, faults: list[FaultConfig], router_endpoint: str, dt_s: float, group,
                 start_again, echo=print, seed: int = 0, revive: bool = False):
        self.faults = list(faults)
        self._revive = revive  # a kill is a crash the restart policy brings back (a soak)
        self.done = 0  # fault actions executed
        self._timeline = FaultTimeline(self.faults)
        self._group = group
        self._start_again = start_again
        self._echo = echo
        self._dt_s = dt_s
        self._router = router_endpoint
        self.proxies: dict[str, LinkProxy] = {}
        self._frozen: set[str] = set()
        self._seed = seed
        self._clock_tick: Callable[[], int] = lambda: -1
        self._publish: Callable[[bytes], None] | None = None

    def attach(self, clock_tick: Callable[[], int], publish: Callable[[bytes], None]) -> None:
        """Time faults by ``clock_tick`` and announce them with ``publish``."""
        self._clock_tick, self._publish = clock_tick, publish

    # ------------------------------------------------------------------ set-up
    def endpoint_for(self, name: str) -> str:
        """The endpoint process ``name`` connects to: its proxy's when a link fault targets it
        (started here, on first use), else the router's."""
        if name not in FaultTimeline.link_targets(self.faults):
            return self._router
        if name not in self.proxies:
            host, port = endpoint_port(self._router)
            proxy = LinkProxy(host, port, seed=self._seed + len(self.proxies))
            proxy.start()
            self.proxies[name] = proxy
        # the proxy listens on loopback (which the fleet's certificates name) with the
        # router's scheme
        return self._router.partition("/")[0] + "/" + self.proxies[name].endpoint.partition(
            "/")[2]

    @property
    def sim_time_s(self) -> float | None:
        tick = self._clock_tick()
        return None if tick < 0 else tick * self._dt_s

    # ------------------------------------------------------------------ running
    def poll(self) -> None:
        """Execute every action now due (call often: the timing is as good as the polling)."""
        t = self.sim_time_s
        if t is None:
            return
        for action in self._timeline.due(t):
            self._execute(action)

    def _execute(self, a: FaultAction) -> None:
        f, name = a.fault, a.fault.target
        proc = self._group.find(name)
        wall = time.time()
        detail = ""
        here = (name in self.proxies) if f.kind in ("delay", "partition", "reset") else (
            self._group.find("world") is not None if f.kind == "disturb" else proc is not None)
        if not here:  # another host's supervisor started it: that one runs this fault
            return
        if f.kind in ("kill", "restart") and a.phase == "start":
            if proc is not None and proc.popen.poll() is None:
                # its death is the experiment, not a failure; unless the policy revives it
                proc.faulted = not (self._revive and f.kind == "kill")
                proc.popen.kill()
                self._frozen.discard(name)
                detail = f"SIGKILL pid {proc.popen.pid}"
        elif f.kind == "restart":
            new = self._start_again(name)
            detail = f"started again as pid {new.popen.pid}"
        elif f.kind == "freeze" and proc is not None and proc.popen.poll() is None:
            if a.phase == "start":
                proc.popen.send_signal(signal.SIGSTOP)
                self._frozen.add(name)
                detail = f"SIGSTOP pid {proc.popen.pid}"
            else:
                proc.popen.send_signal(signal.SIGCONT)
                self._frozen.discard(name)
                detail = f"SIGCONT pid {proc.popen.pid}"
        elif f.kind in ("delay", "partition", "reset"):
            proxy = self.proxies[name]
            if f.kind == "delay":
                on = a.phase == "start"
                proxy.set_delay(f.delay_ms if on else 0.0, f.jitter_ms if on else 0.0)
                detail = (f"link +{f.delay_ms:g} ms ~ {f.jitter_ms:g} ms" if on
                          else "link delay off")
            elif f.kind == "partition":
                proxy.set_blackhole(a.phase == "start")
                detail = "link black hole" if a.phase == "start" else "link restored (reset)"
            else:
                proxy.reset()
                detail = "link connections reset"
        elif f.kind == "disturb":
            detail = f"the world adds ({f.v_mps:g} m/s, {f.w_radps:g} rad/s)" if (
                a.phase == "start") else "disturbance over"
        tick = max(self._clock_tick(), 0)
        self.done += 1
        self._echo(f"fault t={tick * self._dt_s:.1f}s {a.phase} {format_fault(f)}: {detail}")
        if self._publish is not None:
            self._publish(messages.encode(Event("supervisor", f.kind, name, a.phase, tick,
                                                tick * self._dt_s, wall,
                                                f"{format_fault(f)}: {detail}")))

    def release(self) -> None:
        """Let every frozen process go (so it can be stopped cleanly)."""
        for name in list(self._frozen):
            proc = self._group.find(name)
            if proc is not None and proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGCONT)
        self._frozen.clear()

    def close(self) -> None:
        self.release()
        self._publish = None
        for proxy in self.proxies.values():
            proxy.close()
        self.proxies.clear()
