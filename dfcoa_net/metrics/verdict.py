"""A run's verdict: did the mission complete as planned? (docs/design.md section 9)

Pure, from the recording and its metrics. The run passes only when every check holds; each
failure is one sentence that says which, and the report's first line carries them:

- the run was not interrupted;
- the world's last word (``MissionEnd``) is there and says the goal was reached (not the
  duration cap, not a stop), and the formation itself reached the goal;
- every agent is alive at the end, unless a scheduled ``kill`` fault took it;
- no tick is missing from the record, except a recorder restart's gap, which is noted;
- the recorder's view agrees with the world's own counters: collision events, and the digest of
  the truth frames (a forged or lost frame changes it).
"""

from __future__ import annotations

from dfcoa_net.recording import Recording


def _agents_gone(rec: Recording) -> list[str]:
    if not rec.ticks:
        return []
    killed = {e["target"] for e in rec.events
              if e["source"] == "supervisor" and e["what"] == "kill"}
    return [f"agent{i + 1}" for i in range(rec.n_agents)
            if not rec.alive[-1][i] and f"agent{i + 1}" not in killed]


def _unexplained_missing(rec: Recording) -> tuple[list[int], list[str]]:
    """Missing ticks not covered by a recorder gap (the ticks just before a restarted
    recorder's first one), and a note per gap."""
    gaps = sorted(int(e["tick"]) for e in rec.events
                  if e["source"] == "recorder" and e["what"] == "gap")
    held = set(int(k) for k in rec.ticks_held)
    explained: set[int] = set()
    notes = []
    for g in gaps:
        k = g - 1
        while k >= 0 and k not in held:
            explained.add(k)
            k -= 1
        if g - 1 > k:
            notes.append(f"ticks {k + 1}-{g - 1} not recorded: the recorder restarted")
    return [k for k in rec.missing_ticks if k not in explained], notes


def verdict(rec: Recording, metrics: dict) -> dict:
    """``{"ok": bool, "failures": [sentence, ...], "codes": [code, ...], "notes": [...]}``:
    one short code per failure (interrupted, no_end, duration, stopped, formation, collided,
    stuck, agents_gone, ticks_missing, collisions, truth), e.g. for a caller that ran a deliberately
    short mission and expects only ``duration``."""
    failures: list[tuple[str, str]] = []
    end = rec.end
    if rec.interrupted:
        failures.append(("interrupted", "interrupted before the end"))
    if end is None:
        failures.append(("no_end", "the world ended without its last word (it died, or the "
                                   "recorder never heard it)"))
    elif end["reason"] == "duration":
        failures.append(("duration", f"the world reached its time cap (tick "
                                     f"{end['last_tick']}) before the goal"))
    elif end["reason"] == "stopped":
        failures.append(("stopped", f"the world was stopped at tick {end['last_tick']} before "
                                    "the goal"))
    elif not metrics.get("goal_reached"):
        d = metrics.get("final_centroid_goal_distance_m")
        failures.append(("formation", "the VL reached the goal but the formation did not" + (
            f" (its centroid ends {d:.2f} m from it)" if d is not None else "")))
    if rec.collisions:  # the bar is none: a refused move is a robot that hit something
        kinds = [k for _t, _i, k in rec.collisions]
        failures.append(("collided", f"{len(kinds)} collisions (" + ", ".join(
            f"{kinds.count(k)} {k}" for k in sorted(set(kinds))) + ")"))
    for sp in metrics.get("stuck") or []:
        failures.append(("stuck", f"agent {sp['agent']} made no progress for "
                                  f"{sp['length_s']:.0f} s from {sp['start_s']:.1f} s "
                                  f"({sp['slot_error_m']:.2f} m from its slot)"))
    gone = _agents_gone(rec)
    if gone:
        failures.append(("agents_gone", f"agents gone at the end: {', '.join(gone)}"))
    missing, notes = _unexplained_missing(rec)
    if missing:
        failures.append(("ticks_missing", f"{len(missing)} ticks missing from the record "
                                          f"(first {missing[0]})"))
    if end is not None:
        if end["collisions"] != len(rec.collisions):
            failures.append(("collisions", f"the recorder's view disagrees with the world's: "
                                           f"{len(rec.collisions)} collision events recorded, "
                                           f"{end['collisions']} counted by the world"))
        elif end["truth_digest"] and not rec.missing_ticks and (
                end["truth_digest"] != rec.truth_digest):
            failures.append(("truth", "the recorder's truth frames differ from those the world "
                                      "published"))
    return {"ok": not failures, "failures": [t for _c, t in failures],
            "codes": [c for c, _t in failures], "notes": notes}


def verdict_line(v: dict) -> str:
    """The report's first line."""
    if v["ok"]:
        return "Verdict: PASS" + (f" ({'; '.join(v['notes'])})" if v["notes"] else "")
    return "Verdict: FAIL: " + "; ".join(v["failures"])
