"""The guidance stack of thesis section 6.4: planner -> moving reference -> corridor -> fast MPC.

    GuidanceStack(omap_or_world, StackSettings())   sans-I/O; the clock is a parameter
    stack.set_goal(goal_ned, now); stack.tick(x_est, now) -> GuidanceOutput

Modules: settings (knobs and the MPC's fixed rows), output (typed status and results),
core (the tick).
"""

from guidance.stack.core import GuidanceStack
from guidance.stack.output import (
    GuidanceOutput,
    HoldReason,
    PlanSample,
    PlanTrigger,
    StackStatus,
    TickTiming,
)
from guidance.stack.planning import PlanJob
from guidance.stack.settings import (
    Feedback,
    MpcSettings,
    StackSettings,
    limit_rows,
    tracking_weights,
)

__all__ = [
    "Feedback",
    "GuidanceOutput",
    "GuidanceStack",
    "HoldReason",
    "PlanJob",
    "MpcSettings",
    "PlanTrigger",
    "PlanSample",
    "StackSettings",
    "StackStatus",
    "TickTiming",
    "limit_rows",
    "tracking_weights",
]
