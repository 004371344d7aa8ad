"""The formation's shape along the plan (docs/design.md section 5, "Formation shape"): the
leader, which has the map and the plan, tells the fleet how to fit the space ahead.

Pure: the free width along the plan is measured once (twice the distance to the nearest
obstacle at every map cell of the path). Each tick, at the VL's place on the path, the
narrowest width over the formation's own length behind and ``adapt_lookahead_m`` ahead of its
front sets the scale across the path the formation can keep,
``(width - bodies - 2 margin) / span``; under ``adapt_column_below`` the formation files into a
column instead. Scale and column change at ``adapt_rate_per_s`` at most, so the agents' slots
move smoothly; the two go into the VL state, and every agent adapts its own slot from them
(``control.formation.adapted_offsets``): no new topic, no agent sees the map of another.
"""

from __future__ import annotations

import numpy as np

from dfcoa_net.config import Scenario
from dfcoa_net.control.formation import slot_offsets
from dfcoa_net.maps import OccupancyGrid
from dfcoa_net.planning import WorldPlan


class FormationShaper:
    def __init__(self, scenario: Scenario, grid: OccupancyGrid, plan: WorldPlan,
                 lateral_scale: float = 1.0, column: float = 0.0):
        fc = scenario.formation
        self.cfg, self.dt_s = fc, scenario.dt_s
        offs = slot_offsets(fc, fc.n_agents)
        self.span_m = float(np.ptp(offs[:, 1]))
        self.bodies_m = 2 * scenario.robot.body_radius_m
        self.behind_m = float(max(-offs[:, 0].min(), 0.0))
        self.ahead_m = float(max(offs[:, 0].max(), 0.0)) + fc.adapt_lookahead_m
        wp = np.asarray(plan.waypoints, dtype=float)
        seg = np.hypot(*np.diff(wp, axis=0).T)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        self.s = np.arange(0.0, arc[-1] + 1e-9, grid.resolution_m)
        self.pts = np.column_stack([np.interp(self.s, arc, wp[:, 0]),
                                    np.interp(self.s, arc, wp[:, 1])])
        self.width = 2.0 * grid.distance_at(self.pts)
        self._k = 0  # the VL's sample on the path
        self.lateral_scale, self.column = float(lateral_scale), float(column)

    def target(self, xy) -> tuple[float, float]:
        """(scale, column) the space at the VL's position ``xy`` asks for."""
        # the nearest sample at or after the last one (the VL moves along the path)
        window = slice(self._k, min(self._k + 200, len(self.pts)))
        d = np.hypot(*(self.pts[window] - np.asarray(xy)[:2]).T)
        self._k += int(np.argmin(d))
        here = self.s[self._k]
        sel = (self.s >= here - self.behind_m) & (self.s <= here + self.ahead_m)
        w = float(self.width[sel].min()) if sel.any() else float(self.width[self._k])
        if self.span_m <= 0:
            return 1.0, 0.0
        scale = (w - self.bodies_m - 2 * self.cfg.adapt_margin_m) / self.span_m
        if scale >= 1.0:
            return 1.0, 0.0
        if scale < self.cfg.adapt_column_below:
            return 1.0, 1.0  # file into a column (which needs no width beyond one body)
        return max(scale, 0.0), 0.0

    def step(self, xy) -> tuple[float, float]:
        """This tick's (scale, column), moved toward the target at the rate limit. Filing into
        a column first narrows nothing (the column is one body wide); leaving it, the scale
        waits until the column has gone."""
        want_k, want_b = self.target(xy)
        step = self.cfg.adapt_rate_per_s * self.dt_s
        self.column += float(np.clip(want_b - self.column, -step, step))
        if self.column > 0 and want_b == 0.0:
            want_k = self.lateral_scale  # hold the scale while filing back out
        self.lateral_scale += float(np.clip(want_k - self.lateral_scale, -step, step))
        return self.lateral_scale, self.column


def shaper_for(scenario: Scenario, grid: OccupancyGrid, plan: WorldPlan,
               last=None) -> FormationShaper | None:
    """The run's shaper (None when ``formation.adapt`` is off); ``last``: a VL state to carry
    on from (a standby taking over)."""
    if not scenario.formation.adapt:
        return None
    if last is None:
        return FormationShaper(scenario, grid, plan)
    return FormationShaper(scenario, grid, plan, last.lateral_scale, last.column)
