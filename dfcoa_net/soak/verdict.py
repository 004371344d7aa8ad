"""A soak's verdict, one line per criterion (docs/design.md section 12). Pure.

Every criterion holds outside the fault windows (``metrics.windows``) and after the warm-up;
the limits are ``SoakConfig``'s, which a user may change in the scenario's ``[soak]`` section:

- ``latency_p99``: every clean interval's control-loop p99 within ``p99_factor`` x the first
  clean interval's after the warm-up;
- ``rss_slope``: every process's RSS slope after its warm-up under ``rss_slope_mb_per_h``;
- ``lost_messages``: messages lost on reliable topics outside the fault windows at most
  ``max_lost`` (0);
- ``collisions``: none, over the whole soak;
- ``stability``: every lap's stability over its fault-free ticks at least ``min_stability_pct``
  (lap 0, the lead-in from the start where the formation first assembles, is reported, not
  judged);
- ``faults_recovered``: every fault's window closed (its target came back).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dfcoa_net.config import SoakConfig
from dfcoa_net.metrics.windows import Window, overlaps


@dataclass(frozen=True)
class Criterion:
    name: str
    ok: bool | None  # None: nothing to judge (e.g. no lap closed)
    value: float | int | None
    limit: float | int | None
    text: str

    def as_dict(self) -> dict:
        return {"name": self.name, "ok": self.ok, "value": self.value, "limit": self.limit,
                "text": self.text}


def clean_intervals(series: list[dict], windows: list[Window], start_s: float,
                    warmup_s: float, min_count: int = 10) -> list[dict]:
    """Intervals after the warm-up, outside every fault window, with enough samples."""
    return [iv for iv in series if iv["start_s"] >= start_s + warmup_s
            and iv["count"] >= min_count
            and not overlaps(iv["start_s"], iv["end_s"], windows)]


def latency_criterion(series: list[dict], windows: list[Window], start_s: float,
                      cfg: SoakConfig) -> Criterion:
    clean = clean_intervals(series, windows, start_s, cfg.warmup_s)
    if not clean:
        return Criterion("latency_p99", None, None, cfg.p99_factor,
                         "no clean interval after the warm-up to judge")
    base = clean[0]["p99_ms"]
    worst = max(clean, key=lambda iv: iv["p99_ms"])
    ratio = worst["p99_ms"] / base if base > 0 else math.inf
    over = [iv for iv in clean if iv["p99_ms"] > cfg.p99_factor * base]
    minute = [(iv["start_s"] - start_s) / 60 for iv in over]
    when = (f"; {len(over)} over the limit, from minute {minute[0]:.1f} to {minute[-1]:.1f}"
            if over else "")
    return Criterion("latency_p99", ratio <= cfg.p99_factor, round(ratio, 3), cfg.p99_factor,
                     f"worst clean interval p99 {worst['p99_ms']:.1f} ms (minute "
                     f"{(worst['start_s'] - start_s) / 60:.1f}) = {ratio:.2f}x the first "
                     f"({base:.1f} ms), {len(clean)} clean intervals{when}")


def rss_criterion(slopes: dict[str, float | None], cfg: SoakConfig) -> Criterion:
    measured = {k: v for k, v in slopes.items() if v is not None}
    if not measured:
        return Criterion("rss_slope", None, None, cfg.rss_slope_mb_per_h,
                         "no process ran long enough after its warm-up for a slope")
    name, worst = max(measured.items(), key=lambda kv: kv[1])
    return Criterion("rss_slope", worst < cfg.rss_slope_mb_per_h, round(worst, 3),
                     cfg.rss_slope_mb_per_h,
                     f"largest RSS slope {worst:+.2f} MB/h ({name}), {len(measured)} processes")


def loss_criterion(lost_outside: int, lost_inside: int, cfg: SoakConfig) -> Criterion:
    return Criterion("lost_messages", lost_outside <= cfg.max_lost, lost_outside, cfg.max_lost,
                     f"{lost_outside} lost on reliable topics outside fault windows "
                     f"({lost_inside} inside them)")


def collision_criterion(collisions: int) -> Criterion:
    return Criterion("collisions", collisions == 0, collisions, 0,
                     f"{collisions} collision events")


def stability_criterion(laps: list[dict], cfg: SoakConfig) -> Criterion:
    judged = [lap for lap in laps if lap.get("stability_clean_pct") is not None
              and lap["lap"] >= 1]
    if not judged:
        return Criterion("stability", None, None, cfg.min_stability_pct, "no lap to judge")
    worst = min(judged, key=lambda lap: lap["stability_clean_pct"])
    v = worst["stability_clean_pct"]
    return Criterion("stability", v >= cfg.min_stability_pct, round(v, 3),
                     cfg.min_stability_pct,
                     f"lowest lap stability outside faults {v:.1f} % (lap {int(worst['lap'])}), "
                     f"{len(judged)} laps")


def recovery_criterion(windows: list[Window]) -> Criterion:
    open_ = [label for _a, b, label in windows if not math.isfinite(b)]
    return Criterion("faults_recovered", not open_, len(windows) - len(open_), len(windows),
                     f"{len(windows) - len(open_)} of {len(windows)} faults recovered"
                     + (f"; not recovered: {', '.join(open_)}" if open_ else ""))


def verdict(criteria: list[Criterion]) -> dict:
    """``ok`` only when no criterion failed (one with nothing to judge does not pass a soak
    silently: it is listed, and ``ok`` stays True only if the rest passed)."""
    return {"ok": all(c.ok is not False for c in criteria),
            "failed": [c.name for c in criteria if c.ok is False],
            "unjudged": [c.name for c in criteria if c.ok is None],
            "criteria": [c.as_dict() for c in criteria]}
