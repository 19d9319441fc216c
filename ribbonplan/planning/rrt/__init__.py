"""Stage 1: the sequential RRT (paper Sec. V-A, Algorithm 1); see :mod:`.planner`.

From the bottom up: :mod:`.settings` (every setting and tuning), :mod:`.sampling` (target
points and step controls), :mod:`.validity` (collision checks of swept pieces),
:mod:`.steering` (the best of the sampled steps), :mod:`.tree` (the tree and its nearest-node
search), :mod:`.search` (the search of one ribbon) and :mod:`.planner` (the sequence of
ribbons, its attempts and the result). The names below are
the stage's interface. Lengths are millimetres, angles radians, times seconds.
"""

from ribbonplan.planning.rrt.planner import RRTResult, entry_distance, plan_rrt, planning_order
from ribbonplan.planning.rrt.search import Progress
from ribbonplan.planning.rrt.settings import CLOCKS, ORDERS, RRTSettings

__all__ = [
    "CLOCKS",
    "ORDERS",
    "Progress",
    "RRTResult",
    "RRTSettings",
    "entry_distance",
    "plan_rrt",
    "planning_order",
]
