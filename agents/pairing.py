"""Pairing an agent's sensor frames with the VL state they are answered with (pure).

Lockstep (docs/design.md section 3): a sensor frame of tick k is answered once VL(k) is held;
the two come from different processes and may arrive in either order. Realtime: a frame is
answered at once with the newest VL state. Ticks only move forward on both streams (the one
freshness rule, ``dfcoa_net.net.gate.Freshness``): a frame no newer than the last one taken, or a
VL state no newer than the newest held, is refused (``add_*`` return None), so a replayed old
message can neither be answered nor disturb the filter. A newer frame replaces an unanswered
older one: answering stale ticks helps no one.

Ticks must also be plausible: a VL state more than ``horizon`` ticks past the newest sensor
frame (before any frame: past tick ``horizon``), or a frame more than ``horizon`` past the newest
frame, is refused without being adopted, so one far-future message cannot lock the genuine ones
out; a run of them that follow each other is a stream that jumped (a link was down, the agent
was frozen) and is followed (``dfcoa_net.net.gate.Horizon``). The sensor stream is the world's,
the agent's clock: it goes on while the VL stops (a leader cut off), and a restarted agent's
first frame is taken whatever its tick (below the mission's last, ``n_ticks``).
"""

from __future__ import annotations

from dfcoa_net.net.gate import Freshness, Horizon
from dfcoa_net.state import SensorFrame, VLState


class Pairing:
    def __init__(self, lockstep: bool, horizon: int = 5, n_ticks: int = 2**62,
                 keep_ticks: int = 64):
        self.lockstep, self.n_ticks = lockstep, n_ticks
        self._fresh = Freshness()
        self._vl_ahead, self._frame_ahead = Horizon(horizon), Horizon(horizon)
        self._newest_frame = -1
        self._vl: dict[int, VLState] = {}  # lockstep: VL states by tick, the last keep_ticks
        self._newest: VLState | None = None
        self._pending: SensorFrame | None = None
        self._keep = keep_ticks

    def add_vl(self, vl: VLState) -> list | None:
        # the leader runs at most one tick ahead of the clock, never past the mission's end
        if vl.tick > self.n_ticks or not self._vl_ahead.allows(vl.tick, self._newest_frame) or (
                not self._fresh.accept("vl", vl.tick)):
            return None
        self._newest = vl
        if self.lockstep:
            self._vl[vl.tick] = vl
            for t in [t for t in self._vl if t < vl.tick - self._keep]:
                del self._vl[t]
        return self._ready()

    def add_sensors(self, frame: SensorFrame) -> list | None:
        newest = None if self._newest_frame < 0 else self._newest_frame
        if frame.tick >= self.n_ticks or not self._frame_ahead.allows(frame.tick, newest) or (
                not self._fresh.accept("sensors", frame.tick)):
            return None
        self._newest_frame = frame.tick
        self._pending = frame
        return self._ready()

    def _ready(self) -> list[tuple[SensorFrame, VLState | None]]:
        f = self._pending
        if f is None:
            return []
        vl = self._vl.get(f.tick) if self.lockstep else self._newest
        if vl is None and self.lockstep:
            return []
        self._pending = None
        return [(f, vl)]
