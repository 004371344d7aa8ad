"""Fault windows: when a run was under a fault, from its event timeline (docs/design.md 12).

A soak's criteria hold *outside* the faults it injects; this module says where those are. A
fault's window opens at its start event (source ``supervisor``) and closes at its end event
(kill and reset have none: they close at once), later if the target was seen going down in the
meantime: then at its first ``up`` presence event after that (never, if it did not come back),
and then ``recovery_s`` later (the fleet's time to settle). Pure: lists of event dicts in,
``(start, end, label)`` tuples out, on either clock of the events (``t_s``: simulated, the
world's; ``wall_s``: Unix time).
"""

from __future__ import annotations

import math

Window = tuple[float, float, str]


def fault_windows(events: list[dict], recovery_s: float, clock: str = "t_s") -> list[Window]:
    evs = sorted(events, key=lambda e: (float(e[clock]), e["phase"] != "end"))
    out: list[Window] = []
    for i, e in enumerate(evs):
        if e["source"] != "supervisor" or e["phase"] != "start" or e["what"] == "disturb":
            continue
        t0, what, target = float(e[clock]), e["what"], e["target"]
        later = evs[i + 1:]
        end = t0
        if what not in ("kill", "reset"):
            ends = [float(x[clock]) for x in later if x["source"] == "supervisor"
                    and x["phase"] == "end" and x["what"] == what and x["target"] == target]
            end = ends[0] if ends else math.inf
        presence = [x for x in later if x["what"] == "presence" and x["target"] == target]
        downs = [float(x[clock]) for x in presence
                 if x["phase"] == "down" and float(x[clock]) <= end + recovery_s]
        if downs:
            ups = [float(x[clock]) for x in presence
                   if x["phase"] == "up" and float(x[clock]) >= downs[-1]]
            end = max(end, ups[0] if ups else math.inf)
        out.append((t0, end + recovery_s, f"{what}:{target}"))
    return out


def overlaps(t0: float, t1: float, windows: list[Window]) -> bool:
    """Whether the interval [t0, t1] meets any window."""
    return any(a <= t1 and t0 <= b for a, b, _ in windows)
