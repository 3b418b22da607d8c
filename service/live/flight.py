"""A SITL flight of the daemon's core in one process with the runner's ``on_tick`` hook: what
the live view's tests and benchmark watch, and what ``tacguide fly`` can show live.

    core, sim = fly_hooked(world, goal, on_tick, realtime=True)

Simulated time as service/sitl_flight.py flies it (planning inside the tick), with
``on_tick(core, now)`` called after each guidance tick as ``run_daemon`` calls it. ``realtime``
paces the simulation to the wall clock (never faster), so a viewer and the live view's worker
see the daemon's rhythm: one tick every 0.1 s.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from common.world import World
from guidance.obstacle_map import ObstacleMap
from service.daemon.core import DaemonCore, State
from service.sitl_flight import FlightError, SimulatedLink, flight_config
from sitl.simulator import Simulator

STEP_S = 0.01  # s of simulated time per pump of the link (ticks are 0.1 s apart)


def fly_hooked(world: World, goal: str, on_tick: Callable[[DaemonCore, float], None], *,
               realtime: bool = True, max_time: float = 40.0) -> tuple[DaemonCore, Simulator]:
    """From the floor to the world's goal ``goal`` and the hold there (or ``max_time`` s)."""
    omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=0.35,
                                  surface_spacing=0.05)
    sim = Simulator(world, mocap=None)
    core = DaemonCore(flight_config(world, [(world.goal(goal), 0.0)], "odometry", None), omap,
                      plan_inline=True)
    link = SimulatedLink(sim, core)
    ticked = core.counts["ticks"]
    t_wall, t_sim = time.monotonic(), sim.time
    while not (core.state is State.HOLDING and "mission done" in core.reason):
        if sim.time > max_time or core.state is State.FAILSAFE:
            raise FlightError(f"no hold at {goal!r} after {sim.time:.1f} s: {core.state.value} "
                              f"({core.reason})")
        link.advance(sim.time + STEP_S)
        ahead = (sim.time - t_sim) - (time.monotonic() - t_wall)
        if realtime and ahead > 0:
            time.sleep(ahead)
        if core.counts["ticks"] != ticked:
            ticked = core.counts["ticks"]
            on_tick(core, sim.time)
    return core, sim
