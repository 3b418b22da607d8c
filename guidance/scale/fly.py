"""The guidance stack on a scrolling window over a site: ``SiteGuidance`` (a ``SitePilot``
made from a SiteMap alone) and a linear-model flight across a site (``fly_site``), sans-I/O.

    guide = SiteGuidance(smap, SiteFlightConfig())
    guide.set_goal(goal_ned, pos_ned, now)   the first window around pos_ned
    out = guide.tick(x_est, now)             a GuidanceOutput, as GuidanceStack.tick
    guide.merge_scan(points)                 a scan into the site map; the next tick's window

How the stack uses the window is the pilot's (guidance/scale/pilot.py; docs/decisions.md,
"Scale: the stack on a window" and "Scale: the daemon flies a site"): the window and its
route's local goal are built together (inline here, off the tick in the daemon), the window
centred ahead of the vehicle, local goals moved on with the plan kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from guidance.errors import InvalidInputError
from guidance.flight_metrics import SolveStats
from guidance.model import N_STATE, POS
from guidance.planner.plan import PlannerConfig
from guidance.scale.hierarchy import FarConfig
from guidance.scale.pilot import PilotConfig, SitePilot, first_window, window_planner
from guidance.scale.site_map import SiteMap
from guidance.scale.window import LocalWindow
from guidance.stack import GuidanceStack, StackSettings
from guidance.validate import as_array


@dataclass(frozen=True)
class SiteFlightConfig:
    """stack: the stack's settings (its vehicle radius is the window's and the route's);
    pilot: the window, its lookahead and rescroll, the route; max_time s."""

    stack: StackSettings = field(default_factory=lambda: StackSettings(
        vehicle_radius=0.25, planner=window_planner(PlannerConfig(), floor_m=1.0)))
    pilot: PilotConfig = field(default_factory=lambda: PilotConfig(far=FarConfig()))
    max_time: float = 120.0


class SiteGuidance:
    """A ``SitePilot`` on a fresh GuidanceStack, built inline (see the module docstring)."""

    def __init__(self, smap: SiteMap, config: SiteFlightConfig | None = None):
        if not isinstance(smap, SiteMap):
            raise InvalidInputError(f"smap: expected a SiteMap, got {type(smap).__name__}")
        self.smap, self.config = smap, config or SiteFlightConfig()
        self.pilot: SitePilot | None = None

    def set_goal(self, goal_ned, pos_ned, now: float) -> None:
        """Fly to goal_ned (3,) NED m from pos_ned (3,)."""
        goal = as_array("goal_ned", goal_ned, (3,))
        pos = as_array("pos_ned", pos_ned, (3,))
        if self.pilot is None:
            c = self.config
            window = first_window(self.smap, c.pilot, c.stack.vehicle_radius, pos)
            self.pilot = SitePilot(self.smap, GuidanceStack(window.omap, c.stack), c.pilot,
                                   window=window)
            self.pilot.stack.hold(pos, now)
        self.pilot.set_goal(goal, now)

    @property
    def stack(self) -> GuidanceStack:
        return self.pilot.stack

    @property
    def window(self) -> LocalWindow:
        return self.pilot.window

    @property
    def scrolls(self) -> int:
        return self.pilot.counts["views"]

    @property
    def routes(self) -> int:
        return self.pilot.counts["routes"]

    def tick(self, x_est, now: float):
        return self.pilot.tick(as_array("x_est", x_est, (N_STATE,)), now)

    def merge_scan(self, points) -> None:
        """A scan (K, 3) NED m into the site map; the next tick builds a window with it."""
        self.pilot.merge_scan(np.asarray(points, float).reshape(-1, 3))


@dataclass(frozen=True)
class SiteRun:
    """time_s (K+1,), pos_ned (K+1, 3); time_to_goal s (None: not arrived); scrolls, routes:
    windows built and routes searched; tick_stats; statuses: ticks per StackStatus value."""

    time_s: np.ndarray
    pos_ned: np.ndarray
    time_to_goal: float | None
    scrolls: int
    routes: int
    tick_stats: SolveStats | None  # None without a timer
    statuses: dict[str, int]


def fly_site(smap: SiteMap, start_ned, goal_ned, config: SiteFlightConfig | None = None,
             *, timer=None, progress=None) -> SiteRun:
    """Fly the discrete linear model (as scenarios/lwall.py) from start to goal across the
    site; ``timer`` times the ticks (None: not timed); ``progress(str)`` every 5 s of flight."""
    config = config or SiteFlightConfig()
    start = as_array("start_ned", start_ned, (3,))
    goal = as_array("goal_ned", goal_ned, (3,))
    guide = SiteGuidance(smap, config)
    s = config.stack
    x = np.zeros(N_STATE)
    x[POS] = start
    guide.set_goal(goal, start, 0.0)
    model = guide.stack.model
    pos, ticks, statuses, arrived = [start.copy()], [], {}, None
    for k in range(int(round(config.max_time / s.dt))):
        t0 = timer() if timer else 0.0
        out = guide.tick(x, k * s.dt)
        if out.plan_failure is not None and out.trigger.value != "none" and progress:
            progress(f"  site: t = {k * s.dt:.1f} s: {out.plan_failure.message}")
        if timer:
            ticks.append(timer() - t0)
        statuses[out.status.value] = statuses.get(out.status.value, 0) + 1
        x = model.Ad @ x + model.Bd @ out.u + model.w_bar
        pos.append(x[POS].copy())
        err = float(np.linalg.norm(x[POS] - goal))
        if progress is not None and (k + 1) % int(round(5.0 / s.dt)) == 0:
            progress(f"  site: t = {(k + 1) * s.dt:5.1f} s, {err:6.2f} m to goal, "
                     f"{guide.scrolls} windows, {out.status.value}")
        if err <= s.goal_tolerance:
            arrived = (k + 1) * s.dt
            break
    p = np.array(pos)
    return SiteRun(time_s=s.dt * np.arange(len(p)), pos_ned=p, time_to_goal=arrived,
                   scrolls=guide.scrolls, routes=guide.routes,
                   tick_stats=SolveStats.of(np.array(ticks)) if ticks else None,
                   statuses=statuses)
