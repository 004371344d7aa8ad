"""Path planning for the virtual leader (paper section 4.1, Eq. 12-13; docs/design.md section 5).

Classic and improved A* on cells (``plan``, ``GridPlanner``), the world-frame wrapper the
leader calls (``plan_world``, ``WorldPlanner``) and the pure-pursuit follower (``PurePursuit``).
"""

from .astar import GridPlanner, PlanResult, path_length, plan, warmup
from .penalty import obstacle_penalty
from .pursuit import PurePursuit
from .world import WorldPlan, WorldPlanner, coarsen, plan_world, snap_to_free

__all__ = [
    "GridPlanner", "PlanResult", "PurePursuit", "WorldPlan", "WorldPlanner", "coarsen",
    "obstacle_penalty", "path_length", "plan", "plan_world", "snap_to_free", "warmup",
]
