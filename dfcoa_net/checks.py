"""What ``dfcoa-net validate`` checks of a scenario beyond its fields (docs/design.md
section 9): everything a run would refuse or fail on, found before any process starts.

Pure: no I/O. ``check_scenario`` plans the leader's path, places the formation's start slots
and measures the narrowest free width along the plan against the formation's width; each
finding is an error (a run would refuse it), a warning (a run may fail or squeeze) or a
note. The findings carry the places, so ``validate --draw`` can show them even when the
planning failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.control.formation import slot_offsets
from dfcoa_net.fleet import blocked_starts, initial_poses
from dfcoa_net.leader.core import PlanningError, VirtualLeader, make_plan
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import WorldPlan


@dataclass(frozen=True)
class Finding:
    level: str  # "error", "warning" or "note"
    what: str  # "plan", "start slots", "passage", "map"
    message: str


@dataclass
class ScenarioCheck:
    scenario: Scenario
    plan: WorldPlan | None
    starts: np.ndarray  # (N, 3) the agents' start poses (on their slots)
    blocked: list[int]  # 0-based agents whose start is inside an obstacle
    formation_width_m: float  # across the VL's heading, bodies included
    narrowest_m: float | None = None  # free width at the narrowest place along the plan
    narrowest_at: tuple[float, float] | None = None
    findings: list[Finding] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not any(f.level == "error" for f in self.findings)


def formation_width_m(scenario: Scenario) -> float:
    """The formation's extent across the VL's heading, bodies included."""
    offs = slot_offsets(scenario.formation, scenario.formation.n_agents)
    return float(np.ptp(offs[:, 1]) + 2 * scenario.robot.body_radius_m)


def narrowest_passage(grid: OccupancyGrid, waypoints: np.ndarray,
                      skip_m: float = 0.0) -> tuple[float, tuple[float, float]]:
    """The smallest free width (twice the distance to the nearest obstacle) along the path,
    sampled every map cell, leaving out what lies within ``skip_m`` of its two ends (the start
    and goal areas), and where."""
    seg = np.diff(waypoints, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    samples = np.arange(0.0, s[-1] + 1e-9, grid.resolution_m)
    pts = np.column_stack([np.interp(samples, s, waypoints[:, 0]),
                           np.interp(samples, s, waypoints[:, 1])])
    far = (np.hypot(*(pts - waypoints[0]).T) > skip_m) & (
        np.hypot(*(pts - waypoints[-1]).T) > skip_m)
    if far.any():
        pts = pts[far]
    width = 2.0 * grid.distance_at(pts)
    i = int(np.argmin(width))
    return float(width[i]), (float(pts[i, 0]), float(pts[i, 1]))


def check_scenario(scenario: Scenario, grid: OccupancyGrid) -> ScenarioCheck:
    findings: list[Finding] = []
    plan: WorldPlan | None = None
    try:
        plan = make_plan(scenario, grid)
    except PlanningError as exc:
        findings.append(Finding("error", "plan", str(exc)))
    offsets = slot_offsets(scenario.formation, scenario.formation.n_agents)
    if plan is not None:
        vl_pose = VirtualLeader(scenario, plan).pose
    else:  # no plan: the heading the scenario gives, else toward the goal
        dx, dy = np.subtract(scenario.goal, scenario.start)
        heading = scenario.start_heading_rad if scenario.start_heading_rad is not None else float(
            np.arctan2(dy, dx))
        vl_pose = np.array([*scenario.start, heading], dtype=float)
    starts = initial_poses(vl_pose, offsets)
    blocked = [int(i) for i in blocked_starts(scenario, grid, starts)]
    if blocked:
        findings.append(Finding("error", "start slots", ", ".join(
            f"agent {i + 1} at ({starts[i, 0]:.2f}, {starts[i, 1]:.2f})" for i in blocked)
            + " would start inside an obstacle or outside the map"))
    width = formation_width_m(scenario)
    check = ScenarioCheck(scenario, plan, starts, blocked, width, findings=findings)
    if plan is not None:
        # the start and goal areas are the start slots' and the settling's business
        w, at = narrowest_passage(grid, plan.waypoints,
                                  skip_m=max(width / 2, scenario.leader.goal_radius_m))
        check.narrowest_m, check.narrowest_at = w, at
        body = 2 * scenario.robot.body_radius_m
        where = f"at ({at[0]:.2f}, {at[1]:.2f})"
        if w < body:
            findings.append(Finding("error", "passage", f"the narrowest free width along the "
                                    f"plan is {w:.2f} m {where}: no robot ({body:.2f} m) fits"))
        elif w < width:
            offs = slot_offsets(scenario.formation, scenario.formation.n_agents)
            squeezed = float(np.ptp(offs[:, 1])) * scenario.formation.squeeze_min_factor + body
            how = ("it must squeeze to pass" if w >= squeezed else
                   f"even squeezed to {squeezed:.2f} m (formation.squeeze_min_factor) it does "
                   "not fit: expect it to break up there")
            findings.append(Finding("warning", "passage", f"the narrowest free width along the "
                                    f"plan is {w:.2f} m {where}; the formation is {width:.2f} m "
                                    f"wide: {how}"))
        else:
            findings.append(Finding("note", "passage", f"the narrowest free width along the "
                                    f"plan is {w:.2f} m {where}; the formation is {width:.2f} m "
                                    "wide"))
    if grid.unknown_cells:
        pct = 100.0 * grid.unknown_cells / grid.blocked.size
        findings.append(Finding("note", "map", f"{grid.unknown_cells} unknown cells "
                                f"({pct:.1f} % of the map) count as blocked"))
    return check
