"""The guidance stack on a scrolling window: ``SiteGuidance``, and a linear-model flight across
a site (``fly_site``), sans-I/O.

    guide = SiteGuidance(smap, SiteFlightConfig())
    guide.set_goal(goal_ned, pos_ned, now)
    out = guide.tick(x_est, now)          a GuidanceOutput, as GuidanceStack.tick
    guide.merge_scan(points, now)         a scan into the site map and the window

How the stack uses the window (docs/decisions.md, "Scale: the stack on a window")
    - One ``GuidanceStack`` over the window's ``ObstacleMap``: the planner, the corridor and
      the MPC's cover attraction see a 12 x 12 x 8 m map at 0.1 m, as in the cage.
    - Each tick, before the stack's: when the vehicle nears an inner face of the window
      (``LocalWindow.follow``), the window is rebuilt around it, swapped in with
      ``replace_map`` and the target moves on (below). In the daemon the rebuild belongs off
      the tick, as the map updater's compose does (about 0.4 s).
    - The target: the coarse route from the vehicle to the goal, and on it the local goal
      where it leaves the window (hierarchy.local_goal), given to the stack as its goal. The
      stack plans to rest there; the window scrolls, and the local goal moves on, before the
      vehicle gets there, except at the real goal.
    - A scan goes into the site map (store and coarse cells) and, the part in the window,
      into the stack's map through ``update_map`` (its ReplanPolicy judges the plan); the
      route is redone at the next tick when a coarse cell changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from guidance.errors import InvalidInputError
from guidance.flight_metrics import SolveStats
from guidance.model import N_STATE, POS
from guidance.planner.plan import PlannerConfig
from guidance.scale.hierarchy import FarConfig, local_goal
from guidance.scale.route import CoarseRoute, coarse_route
from guidance.scale.site_map import SiteMap
from guidance.scale.window import LocalWindow
from guidance.stack import GuidanceStack, StackSettings
from guidance.validate import as_array


@dataclass(frozen=True)
class SiteFlightConfig:
    """stack: the stack's settings (its vehicle radius is the window's and the route's);
    far: the route and local-goal settings; half, edge: the window (m); max_time s."""

    stack: StackSettings = field(default_factory=lambda: StackSettings(
        vehicle_radius=0.25, planner=PlannerConfig(epsilon=4.0, max_expansions=30_000)))
    far: FarConfig = field(default_factory=FarConfig)
    half: tuple[float, float, float] = (6.0, 6.0, 4.0)
    edge: float = 2.0
    max_time: float = 120.0


class SiteGuidance:
    """A GuidanceStack steered along the coarse route on a scrolling window."""

    def __init__(self, smap: SiteMap, config: SiteFlightConfig | None = None):
        if not isinstance(smap, SiteMap):
            raise InvalidInputError(f"smap: expected a SiteMap, got {type(smap).__name__}")
        self.smap, self.config = smap, config or SiteFlightConfig()
        r = self.config.stack.vehicle_radius
        self.route_config = replace(self.config.far.route, vehicle_radius=r)
        self.window = LocalWindow(smap.store, smap.bounds, half=self.config.half,
                                  vehicle_radius=r, edge=self.config.edge)
        self.stack: GuidanceStack | None = None
        self.goal: np.ndarray | None = None
        self.route: CoarseRoute | None = None
        self.local_goal: np.ndarray | None = None
        self.final = False
        self.scrolls = 0
        self.routes = 0
        self._map_version = smap.version

    def _follow(self, pos: np.ndarray) -> bool:
        if not self.window.follow(pos):
            return False
        if self.stack is None:
            self.stack = GuidanceStack(self.window.omap, self.config.stack)
        else:
            self.stack.replace_map(self.window.omap)
        self.scrolls += 1
        return True

    def _retarget(self, pos: np.ndarray, now: float) -> None:
        far = self.config.far
        self.route = coarse_route(self.smap.coarse, pos, self.goal, self.route_config,
                                  free_rate=self.smap.free_rate(self.route_config))
        self.routes += 1
        self._map_version = self.smap.version
        target = None
        if self.route.ok:
            target, self.final = local_goal(self.route, self.window, far.goal_margin, far.step)
        if target is None:  # no route, or none of it flyable in the window: hold
            self.local_goal, self.final = None, False
            self.stack.hold(pos, now)
            return
        if self.local_goal is None or np.linalg.norm(target - self.local_goal) > 1e-9:
            self.local_goal = target
            self.stack.set_goal(target, now)

    def set_goal(self, goal_ned, pos_ned, now: float) -> None:
        """Fly to goal_ned (3,) NED m from pos_ned (3,)."""
        self.goal = as_array("goal_ned", goal_ned, (3,)).copy()
        pos = as_array("pos_ned", pos_ned, (3,))
        self._follow(pos)
        self.local_goal = None
        self._retarget(pos, now)

    def tick(self, x_est, now: float):
        x = as_array("x_est", x_est, (N_STATE,))
        pos = x[POS]
        moved = self._follow(pos)
        if self.goal is not None and (moved or self.smap.version != self._map_version):
            self._retarget(pos, now)
        return self.stack.tick(x, now)

    def merge_scan(self, points) -> None:
        """A scan (K, 3) NED m into the site map and the window's map."""
        pts = np.asarray(points, float).reshape(-1, 3)
        self.smap.merge_scan(pts)
        if self.stack is not None:
            inside = pts[self.window.contains(pts)]
            if len(inside):
                self.stack.update_map(inside)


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
