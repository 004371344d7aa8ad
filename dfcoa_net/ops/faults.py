"""The fault schedule (docs/design.md section 8): the command-line spelling and the timeline, pure.

Spelling of ``dfcoa-net up --fault`` (times in simulated seconds, ``s`` optional)::

    kill:agent2@30s                      SIGKILL, for good
    kill:leader@30s
    restart:agent3@40s+3s                SIGKILL at 40 s, start again (from its checkpoint) at 43 s
    freeze:agent1@20s+5s                 SIGSTOP at 20 s, SIGCONT at 25 s
    delay:agent1=200ms~50ms@10s-60s      +200 ms +- 50 ms on each direction of its link, 10-60 s
    partition:leader@25s+3s              its link a black hole for 3 s, then reset
    reset:agent2@30s                     its link's connections reset once
    disturb:agent1@0s-18s                world: add (0.3 m/s, 0 rad/s) to a1's motion, 0-18 s
    disturb:agent1=0.2,0.5@0s-18s        ... with v = 0.2 m/s, w = 0.5 rad/s

``+D`` is a duration, ``-T`` an end time. Everything is checked by ``FaultConfig``.
``FaultTimeline`` turns the faults into start/end actions ordered by time, which the
supervisor's shell executes; ``disturbances`` turns the disturb faults into the world's
``DisturbanceConfig``s.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from pydantic import ValidationError

from dfcoa_net.config import DisturbanceConfig, FaultConfig, Scenario
from dfcoa_net.loader import format_validation_error

_NUM = r"(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)"  # 30, 30.5, .5: a plain decimal, nothing else
_SPEC = re.compile(
    r"^(?P<kind>[a-z]+):(?P<target>[a-z]+[0-9]*)(?:=(?P<value>[^@]+))?"
    rf"@(?P<at>{_NUM})s?(?:(?P<op>[+-])(?P<end>{_NUM})s?)?$")
_DELAY = re.compile(rf"^(?P<mean>{_NUM})ms(?:~(?P<jitter>{_NUM})ms)?$")


class FaultSpecError(ValueError):
    """A ``--fault`` text that does not parse; the message says what was expected."""


def parse_fault(text: str) -> FaultConfig:
    """``kind:target[=value]@t[+duration|-until]`` -> ``FaultConfig`` (see the module doc)."""
    m = _SPEC.match(text.strip())
    if m is None:
        raise FaultSpecError(f"--fault {text!r}: expected KIND:TARGET[=VALUE]@T[+DURATION|-END], "
                             "e.g. kill:agent2@30s or delay:agent1=200ms~50ms@10s-60s")
    data: dict = {"kind": m["kind"], "target": m["target"], "at_s": float(m["at"])}
    if m["end"] is not None:
        data["duration_s" if m["op"] == "+" else "until_s"] = float(m["end"])
    value = m["value"]
    if value is not None:
        if m["kind"] == "delay":
            d = _DELAY.match(value)
            if d is None:
                raise FaultSpecError(f"--fault {text!r}: delay value must read MEANms[~JITTERms]")
            data["delay_ms"] = float(d["mean"])
            data["jitter_ms"] = float(d["jitter"] or 0.0)
        elif m["kind"] == "disturb":
            parts = value.split(",")
            try:
                data["v_mps"] = float(parts[0])
                if len(parts) > 1:
                    data["w_radps"] = float(parts[1])
            except ValueError as exc:
                raise FaultSpecError(f"--fault {text!r}: disturb value must read V[,W]") from exc
        else:
            raise FaultSpecError(f"--fault {text!r}: a {m['kind']} fault takes no '=' value")
    elif m["kind"] == "delay":
        raise FaultSpecError(f"--fault {text!r}: a delay needs '=MEANms[~JITTERms]'")
    try:
        return FaultConfig.model_validate(data)
    except ValidationError as exc:
        raise FaultSpecError(format_validation_error(f"--fault {text!r}", exc,
                                                     top="the fault")) from exc


def format_fault(f: FaultConfig) -> str:
    """The command-line spelling of ``f`` (``parse_fault(format_fault(f)) == f``)."""
    value = ""
    if f.kind == "delay":
        value = f"={f.delay_ms:g}ms" + (f"~{f.jitter_ms:g}ms" if f.jitter_ms else "")
    elif f.kind == "disturb":
        value = f"={f.v_mps:g},{f.w_radps:g}"
    window = ""
    if f.duration_s is not None:
        window = f"+{f.duration_s:g}s"
    elif f.until_s is not None:
        window = f"-{f.until_s:g}s"
    return f"{f.kind}:{f.target}{value}@{f.at_s:g}s{window}"


def disturbances(faults: list[FaultConfig]) -> list[DisturbanceConfig]:
    """The world's disturbances for the ``disturb`` faults (constant twist over the window)."""
    return [DisturbanceConfig(agent=int(f.target[5:]), t_start_s=f.at_s, t_end_s=f.end_s,
                              v_mps=f.v_mps, w_radps=f.w_radps)
            for f in faults if f.kind == "disturb"]


def with_faults(sc: Scenario, extra: list[FaultConfig]) -> Scenario:
    """``sc`` with ``extra`` faults added to its own, and its disturb faults added (once: a
    run's own scenario file, run again, already holds them) to the world's disturbances."""
    sc = sc.with_overrides(faults=[f.model_dump() for f in (*sc.faults, *extra)])
    return sc.with_overrides(disturbances=[d.model_dump() for d in sc.disturbances] + [
        d.model_dump() for d in disturbances(sc.faults) if d not in sc.disturbances])


@dataclass(frozen=True)
class FaultAction:
    """One thing the supervisor does at simulated time ``t_s``: ``phase`` "start" or "end"
    of fault number ``index`` of the schedule."""

    t_s: float
    phase: str
    index: int
    fault: FaultConfig


class FaultTimeline:
    """Every fault's start and end as actions in time order (a disturb is the world's to do:
    its actions only announce it)."""

    def __init__(self, faults: list[FaultConfig]):
        actions = []
        for i, f in enumerate(faults):
            actions.append(FaultAction(f.at_s, "start", i, f))
            if f.end_s is not None and f.kind not in ("kill", "reset"):
                actions.append(FaultAction(f.end_s, "end", i, f))
        # ends before starts at the same instant, so back-to-back faults on one target compose
        self._actions = sorted(actions, key=lambda a: (a.t_s, a.phase != "end", a.index))
        self._next = 0

    def due(self, t_s: float) -> list[FaultAction]:
        """Actions with time <= ``t_s`` not returned before."""
        out = []
        while self._next < len(self._actions) and self._actions[self._next].t_s <= t_s + 1e-9:
            out.append(self._actions[self._next])
            self._next += 1
        return out

    @staticmethod
    def link_targets(faults: list[FaultConfig]) -> list[str]:
        """Processes whose link needs a proxy (delay, partition, reset), in first-use order."""
        out: list[str] = []
        for f in faults:
            if f.kind in ("delay", "partition", "reset") and f.target not in out:
                out.append(f.target)
        return out
