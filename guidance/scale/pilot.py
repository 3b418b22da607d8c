"""``SitePilot``: a GuidanceStack flown across a site, in the shape the daemon drives a stack.

    pilot = SitePilot(smap, stack, PilotConfig(), inline=True)
    pilot.set_goal(goal_ned, now)      the site goal; the stack gets local goals on the route
    pilot.tick(x, now, measured_at)    a GuidanceOutput (GuidanceStack.tick after the handover)
    pilot.hold(pos, now)
    pilot.<anything else>              the stack's (settings, speed limit, plan jobs, ...)
    off the tick (inline=False): request = pilot.take_request(); view = pilot.build(*request);
    pilot.hand(view) (any thread; the next tick adopts it); pilot.merge_scan(points) (the same
    thread as build: the store and the coarse cells are not locked)

Used by the daemon (service/daemon/site_source.py, views off the tick) and by
``fly.SiteGuidance`` (inline, the linear-model flights). How it flies (it replaces the first
design of docs/decisions.md "Scale: the stack on a window", which rebuilt on the tick and
planned each local goal to rest):
    - The window and its target are one ``SiteView``, built together off the tick (``build``:
      the window rebuild, 0.1-0.4 s, and the coarse route, 0.01-0.15 s) and adopted on the
      tick by a reference swap (``stack.replace_map``), as the daemon's composed maps are.
      The route is made with the window it picks the local goal in, so the two agree.
    - The window is centred ``lookahead`` m ahead of the vehicle (toward the current local goal,
      horizontally), and a new one is asked for every ``rescroll`` m flown, when the vehicle
      nears an inner face, when the site map changed a coarse cell, and for a new goal. So the
      local goal (where the route leaves the window, ``goal_margin`` m in) stays about
      half + lookahead - margin ahead: the stack plans to rest there, but the next local goal
      replaces it (``set_goal(..., keep_plan=True)``: the old plan flies until the new one
      comes) long before the plan brakes. Only the real goal is flown to rest.
    - ``site_settings``: the window's stack keeps its corridor ``SITE_ALLOWANCE`` (0.1 m)
      beyond the vehicle radius: the cover pull flies it along the corridor's faces.
    - No route or no flyable local goal: the stack holds where the vehicle is (``no_route``
      says why) and asks again after ``rescroll`` m or a map change.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from guidance.errors import InvalidInputError
from guidance.model import POS
from guidance.obstacle_map import ObstacleMap
from guidance.planner import PlanStatus
from guidance.planner.cover_field import side_distance
from guidance.planner.plan import PlannerConfig
from guidance.scale.hierarchy import FarConfig, local_goal
from guidance.scale.route import CoarseRoute, coarse_route
from guidance.scale.site_map import SiteMap
from guidance.scale.window import LocalWindow
from guidance.stack import GuidanceStack
from guidance.validate import as_array

# m kept clear beyond the vehicle radius by the window's corridor (StackSettings.
# region_allowance, 0.01 m in the cage): process flights came 0.026 m from walls without it
# (docs/decisions.md "Site windows off the interpreter lock")
SITE_ALLOWANCE = 0.1
BACKOFF = 0.3  # m farther from the nearest obstacle point, held for
BACKOFF_S = 1.0  # s, when a plan's start is in collision (_back_off)


@dataclass(frozen=True)
class PilotConfig:
    """half, edge m: the window (LocalWindow); lookahead m the window's centre ahead of the
    vehicle; rescroll m flown between windows; far: the route and local goal."""

    half: tuple[float, float, float] = (6.0, 6.0, 4.0)
    edge: float = 1.5
    lookahead: float = 3.0
    rescroll: float = 2.5
    far: FarConfig = field(default_factory=FarConfig)

    def __post_init__(self) -> None:
        room = min(self.half[0], self.half[1]) - self.edge - 1.0  # 1 m: the centre's snap
        if not 0.0 <= self.lookahead <= room:
            raise InvalidInputError(f"lookahead: expected 0 .. {room:g} m (min(half) - edge - "
                                    f"1 m of snap), got {self.lookahead!r}")
        if not self.rescroll > 0.0:
            raise InvalidInputError(f"rescroll: expected > 0 m, got {self.rescroll!r}")


@dataclass(frozen=True)
class SiteView:
    """One window and its target: omap the window's map; origin (3,) the vehicle position it
    was built for; goal the site goal it was routed to (None: none); route; local_goal (3,)
    or None (no route, or none of it flyable in the window); final: local_goal is the goal;
    map_version: the scans merged when it was built; build_s: seconds it took (None: no timer)."""

    omap: ObstacleMap
    origin: np.ndarray
    goal: np.ndarray | None
    route: CoarseRoute | None
    local_goal: np.ndarray | None
    final: bool
    map_version: int
    build_s: float | None


def site_settings(settings, floor_m: float):
    """A StackSettings for the window: its planner (``window_planner``) and a corridor kept
    ``SITE_ALLOWANCE`` beyond the vehicle radius."""
    return replace(settings, planner=window_planner(settings.planner, floor_m),
                   region_allowance=max(settings.region_allowance, SITE_ALLOWANCE))


def window_planner(planner: PlannerConfig, floor_m: float) -> PlannerConfig:
    """The window's planner: epsilon 4 and a 30k-expansion cap (decisions.md, "Scale: a site
    map": epsilon 2 took seconds on 12 m windows), and a floor ``floor_m`` above the ground:
    the cover cost counts the ground as cover, and plans hugged it ("the daemon flies a site")."""
    big = 1e6  # m: the flight box is open but for its floor
    return replace(planner, epsilon=4.0, max_expansions=30_000, box_min=(-big, -big, -big),
                   box_max=(big, big, -float(floor_m)))


def first_window(smap: SiteMap, config: PilotConfig, vehicle_radius: float, pos) -> LocalWindow:
    """The pilot's window, placed around pos (the stack is built on its map)."""
    window = LocalWindow(smap.store, smap.bounds, half=config.half,
                         vehicle_radius=vehicle_radius, edge=config.edge)
    window.place(as_array("pos", pos, (3,)))
    return window


def _same(a, b) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and
                                         bool(np.array_equal(a, b)))


class SitePilot:
    """The stack on a scrolling window steered by the coarse route (see the module docstring)."""

    def __init__(self, smap: SiteMap, stack: GuidanceStack, config: PilotConfig | None = None,
                 *, inline: bool = True, timer: Callable[[], float] | None = None,
                 on_request: Callable[[], None] | None = None,
                 window: LocalWindow | None = None):
        if not isinstance(smap, SiteMap):
            raise InvalidInputError(f"smap: expected a SiteMap, got {type(smap).__name__}")
        self.smap, self.stack = smap, stack
        self.config = config or PilotConfig()
        r = stack.settings.vehicle_radius
        self.route_config = replace(self.config.far.route, vehicle_radius=r)
        self.window = window or LocalWindow(smap.store, smap.bounds, half=self.config.half,
                                            resolution=stack.omap.resolution,
                                            vehicle_radius=r, edge=self.config.edge)
        self.inline, self._timer, self.on_request = bool(inline), timer, on_request
        self.goal: np.ndarray | None = None
        self.view: SiteView | None = None
        self._inbox: deque = deque()  # views handed over (deque: append/popleft thread-safe)
        self._request: tuple | None = None
        self._outstanding = False  # a request the tick made is not adopted yet
        self.no_route: str | None = None
        self.merges = 0  # scans merged (the views' map_version)
        self.counts = {"views": 0, "routes": 0, "local_goals": 0, "no_route": 0}
        self.build_s: list[float] = []
        self.failures: dict[str, int] = {}
        self._backoff_until: float | None = None
        self.tick_build_s = 0.0
        self.last_failure: str | None = None

    def __getattr__(self, name):  # everything else is the stack's (the daemon's calls)
        if name == "stack":
            raise AttributeError(name)
        return getattr(self.stack, name)

    # ------------------------------------------------------------------ the core's calls
    @property
    def goal_ned(self) -> np.ndarray | None:
        return self.goal

    @property
    def omap(self) -> ObstacleMap:
        """The window's map (the daemon's readers: warm-up, zenoh, the live view)."""
        return self.stack.omap

    def set_goal(self, goal_ned, now: float, yaw_ned: float | None = None) -> None:
        """Fly to the site goal; until a view routed to it arrives the stack holds."""
        self.goal = as_array("goal_ned", goal_ned, (3,)).copy()
        pos = self.stack.hold_ned if self.stack.hold_ned is not None else self.goal
        self.stack.hold(pos, now)

    def hold(self, pos_ned, now: float) -> None:
        self.goal = None
        self.stack.hold(pos_ned, now)

    def is_free(self, p) -> np.ndarray:
        """Per point (K, 3), for a goal the daemon is given: the route can reach it (its coarse
        cell, or one within the route's snap, is free for the vehicle), and the window's map
        agrees where it holds p."""
        p = np.atleast_2d(np.asarray(p, float))
        free, _ = self.smap.free_rate(self.route_config)
        grid = self.smap.coarse.grid
        idx = grid.index(p)
        ok = grid.inside(idx)
        out = np.zeros(len(p), bool)
        for i in np.flatnonzero(ok):
            lo = np.maximum(idx[i] - self.route_config.snap, 0)
            hi = np.minimum(idx[i] + self.route_config.snap + 1, free.shape)
            out[i] = bool(free[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]].any())
        here = self.window_holds(p)
        if here.any():
            out[here] &= self.stack.omap.is_free(p[here])
        return out

    def window_holds(self, p) -> np.ndarray:
        om = self.stack.omap
        p = np.atleast_2d(np.asarray(p, float))
        return np.all((p >= om.bounds_min) & (p <= om.bounds_max), axis=1)

    # ------------------------------------------------------------------ off the tick
    @property
    def pending(self) -> bool:
        """A request waits for ``take_request``."""
        return self._request is not None

    def take_request(self) -> tuple | None:
        """(pos, goal, heading) the last tick asked a view for, or None."""
        req, self._request = self._request, None
        return req

    def build(self, pos, goal, heading) -> SiteView:
        """The window ``lookahead`` m along ``heading`` (2,) from pos, and the route from pos to
        goal with its local goal. Reads the site map; call it on one thread at a time."""
        t0 = self._timer() if self._timer else None
        pos = np.asarray(pos, float)
        c = self.config
        centre = pos.copy()
        centre[:2] += c.lookahead * np.asarray(heading, float)
        omap = self.window.place(centre)
        omap.tree  # noqa: B018  (the KD-tree built here, not on the first tick that asks)
        side_distance(omap)  # and the planner's side distance (memo), not on its first plan
        version, route, target, final = self.merges, None, None, False
        if goal is not None:
            route = coarse_route(self.smap.coarse, pos, goal, self.route_config,
                                 free_rate=self.smap.free_rate(self.route_config))
            if route.ok:
                target, final = local_goal(route, self.window, c.far.goal_margin, c.far.step)
        build_s = None if t0 is None else self._timer() - t0
        return SiteView(omap, pos.copy(), None if goal is None else np.asarray(goal).copy(),
                        route, target, final, version, build_s)

    def hand(self, view: SiteView | None) -> None:
        """A built view, for the next tick (any thread); None: the build failed (the tick
        asks again)."""
        self._inbox.append(view)

    def merge_scan(self, points) -> None:
        """A scan (K, 3) NED m into the site map: the next view sees it (the coarse change,
        if any, asks for one). On the thread that builds."""
        self.smap.merge_scan(points)
        self.merges += 1

    # ------------------------------------------------------------------ the tick
    def _heading(self, pos: np.ndarray) -> np.ndarray:
        aim = None
        if self.view is not None and self.view.local_goal is not None and \
                _same(self.view.goal, self.goal):
            aim = self.view.local_goal
        elif self.goal is not None:
            aim = self.goal
        if aim is None:
            return np.zeros(2)
        d = np.asarray(aim, float)[:2] - pos[:2]
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-6 else np.zeros(2)

    def wants_view(self, pos: np.ndarray) -> bool:
        v = self.view
        if v is None or not _same(v.goal, self.goal) or v.map_version != self.merges:
            return True
        if float(np.linalg.norm(pos[:2] - v.origin[:2])) >= self.config.rescroll:
            return True
        return self.window.near_edge(pos, v.omap)

    def _adopt(self, view: SiteView, now: float) -> None:
        self.view = view
        self.counts["views"] += 1
        if view.build_s is not None:
            self.build_s.append(view.build_s)
        self.stack.replace_map(view.omap)
        if self.goal is None or not _same(view.goal, self.goal):
            return  # routed to an older goal: its map only; the next view routes this one
        self.counts["routes"] += 1
        if view.local_goal is None:
            self.no_route = view.route.message if view.route is not None else "no route"
            self.counts["no_route"] += 1
            self.stack.hold(view.origin, now)
            return
        self.no_route = None
        current = self.stack.goal_ned
        if current is None or not np.array_equal(current, view.local_goal):
            self.counts["local_goals"] += 1
            self.stack.set_goal(view.local_goal, now, keep_plan=current is not None)

    def _back_off(self, pos: np.ndarray, now: float) -> None:
        """The vehicle is nearer an obstacle than the planner's voxel clearance allows (the
        MPC's cover pull, the corridor's own exact distances let it): hold ``BACKOFF`` m
        farther from the nearest point for ``BACKOFF_S``, then plan again from there."""
        d, q = self.stack.omap.nearest(pos)
        away = pos - q[0]
        n = float(np.linalg.norm(away))
        if not np.isfinite(d[0]) or n < 1e-6:
            return
        self.counts["backoffs"] = self.counts.get("backoffs", 0) + 1
        self.stack.hold(pos + BACKOFF * away / n, now)
        self._backoff_until = now + BACKOFF_S

    def tick(self, x_est, now: float, measured_at: float | None = None):
        pos = np.asarray(x_est, float)[POS]
        self.tick_build_s = 0.0  # of this tick's time, the inline view build (inline only)
        while self._inbox:
            view = self._inbox.popleft()
            if view is not None:
                self._adopt(view, now)
            self._outstanding = False
        if not self._outstanding and self.wants_view(pos):
            req = (pos.copy(), None if self.goal is None else self.goal.copy(),
                   self._heading(pos))
            if self.inline:
                view = self.build(*req)
                self.tick_build_s = view.build_s or 0.0
                self._adopt(view, now)
            else:
                self._request, self._outstanding = req, True
                if self.on_request is not None:
                    self.on_request()
        if self._backoff_until is not None and now >= self._backoff_until:
            self._backoff_until = None
            if self.view is not None and self.view.local_goal is not None and \
                    _same(self.view.goal, self.goal):
                self.stack.set_goal(self.view.local_goal, now)
        out = self.stack.tick(x_est, now, measured_at=measured_at)
        failure = out.plan_failure
        if failure is not None and failure.status is PlanStatus.START_IN_COLLISION and \
                self._backoff_until is None:
            self._back_off(pos, now)
        if out.plan_failure is not None and self.view is not None and not self.view.final:
            # a local goal's plan failed (the window planner's expansion cap, a goal the
            # route's cells allow and the voxels not): the stack holds and retries, the next
            # view moves the goal; the daemon must not take it for its own goal refused
            self.counts["local_failures"] = self.counts.get("local_failures", 0) + 1
            self.failures[out.plan_failure.status.value] = \
                self.failures.get(out.plan_failure.status.value, 0) + 1
            self.last_failure = out.plan_failure.message
            out = replace(out, plan_failure=None)
        return out

