"""Status of a planned ribbon: every planner outcome, in one place.

"No path found" is a status, never an exception. :data:`SOLVED` is the plan format's
``"solved"`` (:data:`ribbonplan.plan.SOLVED`); every other status becomes a ``"failed"``
ribbon in a plan, with the status's description as part of its reason.
"""

from __future__ import annotations

from ribbonplan.plan import SOLVED

__all__ = ["DESCRIPTIONS", "INVALID_START", "MAX_ITERATIONS", "SOLVED", "TIMEOUT"]

#: Not solved: the ribbon's time limit ran out first.
TIMEOUT = "timeout"
#: Not solved: the ribbon's iteration limit ran out first.
MAX_ITERATIONS = "max_iterations"
#: Not solved: the start cross-section or dwell segment is invalid (outside the implant, too
#: close to its wall or an obstacle, or in collision with another ribbon).
INVALID_START = "invalid_start"

#: One line per status.
DESCRIPTIONS: dict[str, str] = {
    SOLVED: "a ribbon from the start pose to the entry region was found",
    TIMEOUT: "the time limit ran out before the tree reached the entry region",
    MAX_ITERATIONS: "the iteration limit ran out before the tree reached the entry region",
    INVALID_START: "the start cross-section or dwell segment is in collision or otherwise invalid",
}
