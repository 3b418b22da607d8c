"""Site mode (``[site] enabled``): the daemon's stack on a scrolling window over a site map.

    smap = site_map(cfg, world)                       the world's boxes and ground, or a points file
    core = site_core(cfg, world, smap, inline=True)   a DaemonCore whose stack is a SitePilot
    worker = SiteWorker(core.stack); worker.start()   inline=False: views built on its thread
                                                      (a run_daemon plugin: poll, close)
    worker.submit_scan(points_ned)                    from any thread (the map updater's hook)
    worker.close()

The core is unchanged: ``core.stack`` is a ``guidance.scale.pilot.SitePilot``, which takes the
core's calls (set_goal, tick, hold, plan jobs through to the GuidanceStack inside) and turns the
site goal into local goals on the coarse route. Built off the tick, on ``SiteWorker``'s thread:
each window (0.1-0.35 s) with its route, and every scan's merge into the site map (the store and
the coarse cells are touched by this one thread only); the tick adopts a finished view by a
reference swap, as it takes the map updater's composed maps. The thread runs ``BUILD_NICE``
above the process's nice value: the builds hold no interpreter lock for long (their distance
transforms are guidance/edt.py's nogil kernels), so what they still take from the tick is CPU.
In simulated time (service/sitl_flight.py) ``inline=True`` builds them in the tick instead:
deterministic.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from common.world import World
from guidance.scale.hierarchy import FarConfig
from guidance.scale.pilot import PilotConfig, SitePilot, first_window, site_settings
from guidance.scale.route import RouteConfig
from guidance.scale.site_map import SiteMap
from guidance.scenarios.site import site_points, world_site
from service.daemon.build import configured_observers, stack_settings
from service.daemon.config import ConfigError, DaemonConfig
from service.daemon.core import DaemonCore
from service.worker_thread import WorkerThread


def site_map(cfg: DaemonConfig, world: World) -> SiteMap:
    """The site map: ``site.points`` (a .npy of (N, 3) NED m), else the world's boxes and the
    ground sampled every ``site.spacing_m``; over the world's bounds (0.5 m below the floor)."""
    s = cfg.site
    try:
        site = world_site(world)
    except ValueError as exc:
        raise ConfigError(f"site.enabled: {exc}") from None
    if s.points:
        try:
            points = np.load(Path(s.points), allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"site.points: cannot read {s.points!r} ({exc})") from None
        if points.ndim != 2 or points.shape[1] != 3:
            raise ConfigError(f"site.points: expected an (N, 3) array, got {points.shape}")
    else:
        points = site_points(site, s.spacing_m)
    return SiteMap(points, *site.bounds, coarse_resolution=s.coarse_m)


def pilot_config(cfg: DaemonConfig) -> PilotConfig:
    s = cfg.site
    route = RouteConfig(alt_min=s.alt_min_m, alt_max=s.alt_max_m,
                        v_max=cfg.vehicle.max_speed_m_s)
    return PilotConfig(half=s.window_half_m, edge=s.window_edge_m, lookahead=s.lookahead_m,
                       rescroll=s.rescroll_m, far=FarConfig(route=route))


def site_core(cfg: DaemonConfig, world: World, smap: SiteMap | None = None, *,
              inline: bool = False, start_ned=None, timer=time.perf_counter,
              **core_args) -> DaemonCore:
    """A DaemonCore flying ``world`` as a site (``core.stack`` is the SitePilot); the first
    window is around ``start_ned`` (default: the world's start). ``core_args`` go to
    DaemonCore (plan_inline, predict, ...); its stack's planner is the window's."""
    smap = smap or site_map(cfg, world)
    observers = core_args.pop("observers", configured_observers(cfg, world.observers))
    settings = core_args.pop("settings", None) or stack_settings(cfg, observers)
    settings = site_settings(settings, cfg.site.alt_min_m)
    config = pilot_config(cfg)
    start = world.start if start_ned is None else np.asarray(start_ned, float)
    if start is None:
        start = 0.5 * (smap.bounds_min + smap.bounds_max)
    window = first_window(smap, config, settings.vehicle_radius, start)
    core = DaemonCore(cfg, window.omap, settings=settings, observers=observers, timer=timer,
                      **core_args)
    core.stack = SitePilot(smap, core.stack, config, inline=inline, timer=timer, window=window)
    return core


BUILD_NICE = 5  # the worker's nice value above the process's (the tick's thread keeps its own)


def lower_priority(by: int) -> None:
    """Raise the calling thread's nice value by ``by`` (Linux: a thread's own; at most 19): a
    build then yields the CPU to the tick's thread on a busy machine. Elsewhere, nothing."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + by))
    except (AttributeError, OSError):  # no per-thread priorities here: the builds run as before
        pass


class SiteWorker(WorkerThread):
    """The pilot's views and the scans' merges on one thread (see the module docstring)."""

    def __init__(self, pilot: SitePilot, pending_scans: int = 8):
        self.pilot = pilot
        self._scans: deque = deque(maxlen=pending_scans)  # newest kept: bounded memory
        super().__init__("site-map")
        self.merged = self.views = 0
        self.errors: list[str] = []
        self._said = self._views_said = 0
        self.last_build_s = 0.0
        pilot.on_request = self.wake

    def wake(self) -> None:
        with self._cond:
            self._cond.notify()

    def submit_scan(self, points_ned) -> None:
        """A scan (K, 3) NED m, merged before the next view (any thread, never blocks)."""
        with self._cond:
            self._scans.append(np.asarray(points_ned, np.float32))
            self._cond.notify()

    def poll(self, core, now: float, ticked: bool) -> None:
        """A runner plugin (run_daemon's ``plugins``): a "site" event for each view built
        (the window scrolled) and each error once; nothing else on the loop."""
        if self.views != self._views_said:  # one event a view: the window scrolled
            self._views_said = self.views
            p = self.pilot
            core.note(now, "site", built=self.views, merged=self.merged,
                      build_ms=round(self.last_build_s * 1e3, 1), **p.counts)
        while len(self.errors) > self._said:
            core.note(now, "error", where="site map", error=self.errors[self._said])
            self._said += 1

    def _run(self) -> None:
        lower_priority(BUILD_NICE)
        pilot = self.pilot
        while True:
            with self._cond:
                while not self._stop and not self._scans and not pilot.pending:
                    self._cond.wait()
                if self._stop:
                    return
                scans = list(self._scans)
                self._scans.clear()
            try:
                for pts in scans:
                    pilot.merge_scan(pts)
                    self.merged += 1
                request = pilot.take_request()
                if request is not None:
                    t0 = time.perf_counter()
                    pilot.hand(pilot.build(*request))
                    self.last_build_s = time.perf_counter() - t0
                    self.views += 1
            except Exception as exc:  # a bug here must not end the flight: the tick holds on
                self.errors.append(f"{type(exc).__name__}: {exc}")  # the last view
                pilot.hand(None)
