"""Coarse far away, fine near the vehicle: the route over the site, the primitive plan in the
window toward where the route leaves it.

    far = plan_far(smap, window, start_p, goal_p, FarConfig(), start_v=None, now=None)

Steps
    1. ``coarse_route`` over ``smap``'s coarse cells, start to goal (route.py).
    2. The local goal: the last point of the route, sampled every ``step`` m, before it first
       leaves the window shrunk by ``goal_margin`` (the goal itself when the route never
       does), stepped back along the route until the window's map has clearance there.
    3. ``guidance.planner.plan`` on the window's ``ObstacleMap`` from the vehicle to rest at
       the local goal: the thesis's cover-seeking planner, unchanged.
The stack replans as the window scrolls (docs/decisions.md, "Scale: the stack on a window"), so
resting at the local goal is never flown unless it is the goal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from guidance.planner.plan import PlannerConfig, plan
from guidance.planner.result import PlanResult
from guidance.scale.route import CoarseRoute, RouteConfig, coarse_route
from guidance.scale.site_map import SiteMap
from guidance.scale.window import LocalWindow
from guidance.validate import as_array


@dataclass(frozen=True)
class FarConfig:
    route: RouteConfig = field(default_factory=RouteConfig)
    planner: PlannerConfig = field(default_factory=lambda: PlannerConfig(epsilon=4.0))
    goal_margin: float = 1.0  # m inside the window's faces
    step: float = 0.25  # m, route sampling for the local goal


@dataclass(frozen=True)
class FarPlan:
    """route (coarse, start to goal); local_goal (3,) NED m or None; final: the local goal is
    the goal; fine: the window's PlanResult (None when no route); times in s (None: no clock)."""

    route: CoarseRoute
    local_goal: np.ndarray | None
    final: bool
    fine: PlanResult | None
    route_time: float | None = None
    fine_time: float | None = None

    @property
    def ok(self) -> bool:
        return self.route.ok and self.fine is not None and self.fine.ok


def sample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Points along a polyline (P, 3) at most ``step`` apart, the vertices included."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def local_goal(route: CoarseRoute, window: LocalWindow, margin: float,
               step: float) -> tuple[np.ndarray | None, bool]:
    """(local goal, final) for a route whose first point is in the window (see step 2)."""
    samples = sample_polyline(route.points, step)
    inside = window.contains(samples, margin)
    out = np.flatnonzero(~inside)
    last = len(samples) - 1 if len(out) == 0 else int(out[0]) - 1
    final = len(out) == 0
    while last >= 0:
        if window.omap.clearance(samples[last])[0] > 0.0:
            return samples[last], final and last == len(samples) - 1
        last -= 1
        final = False
    return None, False


def plan_far(smap: SiteMap, window: LocalWindow, start_p, goal_p, config: FarConfig | None = None,
             *, start_v=None, now: Callable[[], float] | None = None) -> FarPlan:
    """Route, local goal and fine plan (see the module docstring); the window must hold
    start_p (``window.follow(start_p)`` first)."""
    config = config or FarConfig()
    start_p = as_array("start_p", start_p, (3,))
    goal_p = as_array("goal_p", goal_p, (3,))
    if window.omap is None or not window.contains(start_p)[0]:
        window.place(start_p)
    t0 = now() if now else None
    route = coarse_route(smap.coarse, start_p, goal_p, config.route,
                         free_rate=smap.free_rate(config.route))
    t1 = now() if now else None
    route_time = None if now is None else t1 - t0
    if not route.ok:
        return FarPlan(route, None, False, None, route_time)
    target, final = local_goal(route, window, config.goal_margin, config.step)
    if target is None:
        return FarPlan(route, None, False, None, route_time)
    fine = plan(window.omap, start_p, target, config.planner, start_v=start_v, now=now)
    fine_time = None if now is None else now() - t1
    return FarPlan(route, target, final, fine, route_time, fine_time)
