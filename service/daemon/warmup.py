"""Compile (or load from numba's cache) every kernel of the guidance path before it is needed.

On a cold cache the first plan in a process costs seconds; landing mid-flight it would stall the
loop. The daemon opens its sockets and heartbeats at once, runs this in a thread, and leaves
``waiting_for_pose`` (so arms nothing) only when it is done; a progress line each second says
it is still compiling. It flies throwaway stacks, the daemon's own untouched: on a scene with
walls and an observer in the daemon's cover mode (observers may arrive over zenoh mid-flight;
each mode calls kernels of its own), in the box room, then on the daemon's own map; the
planner, the corridor and the MPC run in each. ``tacguide warm`` runs the same before a first
flight (service/commands/warm.py).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from common.world import load_world
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap
from guidance.planner.cost import CoverMode
from guidance.stack import GuidanceStack
from service.daemon.build import with_cover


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


def fly_throwaway_stacks(s, params, omap, modes=tuple(CoverMode), done=None) -> None:
    """Plan, corridor and MPC ticks on a scene with walls (the daemon's own map may have none
    yet, with zenoh maps: an empty map leaves the corridor's and the cover cost's kernels
    uncompiled) and an observer, in each cover mode of ``modes`` (the daemon: its own, which
    observers arriving later do not change; ``tacguide warm``: every one); in the box room
    (walls within reach of the start); then on ``omap`` with ``s``. ``done(what)`` after each
    step."""
    def mapped(world):
        return ObstacleMap.from_world(world, resolution=omap.resolution,
                                      vehicle_radius=s.vehicle_radius, surface_spacing=0.05)

    watched, room = load_world("lwall_watched"), load_world("box_room_f450")
    scene = mapped(watched)
    if done is not None:
        done(f"mapped {watched.name}")
    flights = [(f"{watched.name}, cover {mode.value}", scene, with_cover(s, mode),
                watched.observers, watched.start, watched.goal("hidden")) for mode in modes]
    # walls within reach from the start: the corridor's repair of planes that admit points
    flights.append((room.name, mapped(room), s, (), room.start, room.goal("corner")))
    flights.append(("the configured map", omap, s, (), *_free_points(omap)))
    for what, m, settings, observers, a, b in flights:
        stack = GuidanceStack(m, settings, params, timer=None, observers=observers)
        x = np.zeros(N_STATE)
        x[POS] = a
        stack.tick(x, 0.0)
        stack.set_goal(b, 0.0)
        for k in range(1, 4):
            stack.tick(x, 0.1 * k)
        if done is not None:
            done(f"flew the guidance on {what}")


def warm_up(core, done: threading.Event, log, progress_every: float = 1.0) -> None:
    t0 = time.perf_counter()
    stop = threading.Event()

    def progress() -> None:
        while not stop.wait(progress_every):
            log({"t": None, "event": "warming", "seconds": round(time.perf_counter() - t0, 1),
                 "what": "compiling the guidance kernels (numba); cached after the first run "
                 "(tacguide warm does it ahead)"})

    ticker = threading.Thread(target=progress, name="warm-up-progress", daemon=True)
    ticker.start()
    try:
        s = core.stack.settings
        fly_throwaway_stacks(s, core.params, core.stack.omap, modes=(s.cover,))
        log({"t": None, "event": "warm", "seconds": round(time.perf_counter() - t0, 2)})
    except Exception as exc:  # never fatal: the kernels then compile at first use
        log({"t": None, "event": "error", "where": "warm-up", "error": f"{type(exc).__name__}: "
             f"{exc}"})
    finally:
        stop.set()
        done.set()
