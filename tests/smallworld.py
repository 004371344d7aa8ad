"""A small open world for the cores' unit tests: a 20 x 10 m map with one block, its scenario."""

from __future__ import annotations

from dfcoa_net.config import Scenario
from dfcoa_net.maps import OccupancyGrid


def small_scenario(**over) -> Scenario:
    base = dict(name="t", start=(3.0, 5.0), goal=(17.0, 5.0), dt_s=0.1, duration_s=60.0,
                map={"width_m": 20.0, "height_m": 10.0, "resolution_m": 0.1,
                     "rects": [[9.0, 0.2, 10.0, 2.0]]})
    base.update(over)
    return Scenario.model_validate(base)


def small_grid(sc):
    m = sc.map
    return OccupancyGrid.from_shapes(m.width_m, m.height_m, m.resolution_m, m.rects,
                                     border_m=m.border_m)
