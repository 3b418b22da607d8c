"""Global planning as a job the stack hands out, so that a caller can run it off the tick.

    job = stack.take_plan_job()      after a tick that wanted a plan (None: nothing to do)
    result = job.run()               anywhere: a worker thread, another process (pure, ~0.1 s)
    stack.finish_plan(job, result)   back on the tick's side; a stale job is dropped

With ``plan_inline=True`` (the default, for simulations and scenarios) the stack runs each job
inside the tick that made it, as before. A daemon sets it False: a plan must never delay a
setpoint. A job holds its own references (the map it was made on, the goal, the starts), so the
map may be replaced while it runs; the result is taken only if the goal is still the one the job
was made for.

With observers and sight cover (``exposure_blur`` set) the job also makes the MPC's blurred
rate field (guidance.visibility.smooth_rate: a sweep + ball per observer, tens of ms) on the
job's map, before the plan (which then finds the raw rate field in the map's memo): the
observers' map work stays off the tick. ``job.exposure`` holds it once run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from guidance.obstacle_map import ObstacleMap
from guidance.planner import PlannerConfig, PlanResult, PlanStatus, plan
from guidance.stack.output import PlanTrigger
from guidance.visibility import SmoothRate, smooth_rate


@dataclass(frozen=True)
class PlanJob:
    """One planner call: from ``starts`` (each (pos (3,), vel (3,)) NED; the first that is not
    in collision is used: the vehicle, then where the current plan has it) to ``goal_ned``."""

    omap: ObstacleMap
    starts: tuple[tuple[np.ndarray, np.ndarray], ...]
    goal_ned: np.ndarray
    config: PlannerConfig
    made_at: float  # s, the stack's clock
    trigger: PlanTrigger
    serial: int  # the stack's goal serial the job belongs to
    timer: Callable[[], float] | None = None
    exposure_blur: float | None = None  # m; None: no MPC exposure field wanted
    exposure: SmoothRate | None = field(default=None, init=False, compare=False)

    def run(self) -> PlanResult:
        if self.exposure_blur is not None and self.config.observers:
            smooth = smooth_rate(self.omap, self.config.observers, self.config.detection,
                                 self.exposure_blur)
            object.__setattr__(self, "exposure", smooth)  # the job's one product besides res
        res = None
        for p0, v0 in self.starts:
            res = plan(self.omap, p0, self.goal_ned, self.config, start_v=v0, now=self.timer)
            if res.status is not PlanStatus.START_IN_COLLISION:
                break
        return res
