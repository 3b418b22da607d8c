"""Compile (or load from numba's cache) every kernel of the guidance path before it is needed.

On a cold cache the first plan in a process costs seconds; landing mid-flight it would stall the
loop. The daemon opens its sockets and heartbeats at once, runs this in a thread, and leaves
``waiting_for_pose`` (so arms nothing) only when it is done; a progress line each second says
it is still compiling. It flies a throwaway stack on the daemon's own map and settings: the
planner, the corridor and the MPC run once each, and the daemon's stack is untouched.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from common.world import load_world
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap
from guidance.stack import GuidanceStack


def _free_points(omap, n: int = 2) -> list[np.ndarray]:
    """``n`` points of the map with room for the vehicle, spread over the flight volume."""
    lo, hi = np.asarray(omap.bounds_min, float), np.asarray(omap.bounds_max, float)
    rng = np.random.default_rng(0)
    cand = lo + (hi - lo) * rng.random((4000, 3))
    free = cand[omap.clearance(cand) > 0.5]
    if len(free) < n:
        return [0.5 * (lo + hi)] * n
    far = free[np.argmax(np.linalg.norm(free - free[0], axis=1))]
    return [free[0], far][:n]


def warm_up(core, done: threading.Event, log, progress_every: float = 1.0) -> None:
    t0 = time.perf_counter()
    stop = threading.Event()

    def progress() -> None:
        while not stop.wait(progress_every):
            log({"t": None, "event": "warming", "seconds": round(time.perf_counter() - t0, 1),
                 "what": "compiling the guidance kernels (numba); cached after the first run"})

    ticker = threading.Thread(target=progress, name="warm-up-progress", daemon=True)
    ticker.start()
    try:
        # a scene with walls first (the daemon's own map may have none yet, with zenoh maps:
        # an empty map leaves the corridor's and the cover cost's kernels uncompiled), then its own
        walls = load_world("lwall_cage")
        s = core.stack.settings
        scene = ObstacleMap.from_world(walls, resolution=core.stack.omap.resolution,
                                       vehicle_radius=s.vehicle_radius, surface_spacing=0.05)
        for omap, a, b in ((scene, walls.start, walls.goal("hidden")),
                           (core.stack.omap, *_free_points(core.stack.omap))):
            stack = GuidanceStack(omap, s, core.params, timer=None)
            x = np.zeros(N_STATE)
            x[POS] = a
            stack.tick(x, 0.0)
            stack.set_goal(b, 0.0)
            for k in range(1, 4):
                stack.tick(x, 0.1 * k)
        log({"t": None, "event": "warm", "seconds": round(time.perf_counter() - t0, 2)})
    except Exception as exc:  # never fatal: the kernels then compile at first use
        log({"t": None, "event": "error", "where": "warm-up", "error": f"{type(exc).__name__}: "
             f"{exc}"})
    finally:
        stop.set()
        done.set()
