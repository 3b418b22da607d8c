"""The GuidanceStack's observers (issue 14): whom it hides from and the MPC's exposure field.

``settings.cover`` says what cover is (StackSettings); the observers are the stack's own:
``GuidanceStack(..., observers=...)`` and ``set_observers(obs, now)`` (replace semantics; a
replan follows: PlanTrigger.OBSERVERS_CHANGED). Their fields are made by the plan job
(planning.py), so off the tick with ``plan_inline=False``: the planner's rate field and the
MPC's blurred one, which the tick takes with the job's result (a job made for other observers
brings no field). Until the first such job the MPC has no exposure term; after a map change it
keeps the field of the last job until ReplanPolicy plans again. Without the planner
(``use_planner=False``) no job runs, so the field is made at once, inside the constructor or
``set_observers``.
"""

from __future__ import annotations

from collections.abc import Sequence

from common.world import Observer
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.stack.planning import PlanJob
from guidance.stack.settings import StackSettings
from guidance.visibility import SmoothRate, smooth_rate
from guidance.visibility.field import observer_voxel


def check_observers(omap: ObstacleMap, observers) -> tuple[Observer, ...]:
    """A tuple of Observers, each inside the map's grid (the sweep starts from its voxel)."""
    if isinstance(observers, Observer) or not isinstance(observers, Sequence):
        raise InvalidInputError(
            f"observers: expected a sequence of Observer, got {type(observers).__name__}")
    obs = tuple(observers)
    for ob in obs:
        if not isinstance(ob, Observer):
            raise InvalidInputError(f"observers: expected Observer instances, got {ob!r}")
        observer_voxel(omap.grid, ob)
    return obs


class Sight:
    """observers (tuple), exposure (the MPC's SmoothRate or None), changed (a replan is due).
    ``replace`` / ``take`` / ``make_inline`` return True when ``exposure`` changed (the
    stack then rebuilds its tactical cost)."""

    def __init__(self, omap: ObstacleMap, settings: StackSettings, observers) -> None:
        if settings.planner.observers:
            raise InvalidInputError(
                "settings.planner.observers: the stack's observers are its own; pass them as "
                "GuidanceStack(..., observers=...) or set_observers, not in the PlannerConfig")
        self.settings = settings
        self.observers = check_observers(omap, observers)
        self.exposure: SmoothRate | None = None
        self.changed = False

    def replace(self, omap: ObstacleMap, observers, has_goal: bool) -> bool:
        old = self.exposure
        self.observers = check_observers(omap, observers)
        self.changed = has_goal
        if not self.observers:
            self.exposure = None
        self.make_inline(omap)
        return self.exposure is not old

    def job_blur(self) -> float | None:
        """The blur a plan job should make the MPC's field with (None: no field wanted)."""
        s = self.settings
        return s.exposure_blur if s.sight_cover and self.observers else None

    def take(self, job: PlanJob) -> bool:
        """The job's field, if it was made for the observers there are now."""
        if job.exposure is None or job.config.observers != self.observers:
            return False
        old, self.exposure = self.exposure, job.exposure
        return self.exposure is not old

    def make_inline(self, omap: ObstacleMap) -> bool:
        s = self.settings
        if s.use_planner or not s.sight_cover or not self.observers:
            return False
        old = self.exposure
        self.exposure = smooth_rate(omap, self.observers, s.planner.detection, s.exposure_blur)
        return self.exposure is not old
