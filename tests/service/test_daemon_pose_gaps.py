"""Pose gaps mid-flight (the vehicle's stream cut for 0.45 s, three times) on the daemon's core
flying the SITL in simulated time: the daemon brakes for the stale pose and flies on when it
is back, and never for an unusable MPC solve. Before the fix, the stack predicted the plan's
attitude again over the pose's age under the plan's torques, and the solve from that runaway
attitude was unusable (docs/decisions.md, demo scene 2 and tick misses)."""

import numpy as np

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from service.daemon.core import DaemonCore, State
from service.sitl_flight import STEP_S, SimulatedLink, flight_config
from sitl.simulator import Simulator

WORLD = load_world("lwall_cage")
CUTS_S = (1.5, 2.5, 3.5)  # s after the goal was set, each 0.45 s long (stale after 0.3 s)


def test_pose_gaps_brake_for_the_stale_pose_only_and_the_goal_is_reached():
    goal = WORLD.goal("open")
    sim = Simulator(WORLD, vehicle="f450")
    cfg = flight_config(WORLD, [(WORLD.start, 0.0), (goal, 0.0)], "odometry", None)
    omap = ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35,
                                  surface_spacing=0.05)
    core = DaemonCore(cfg, omap, plan_inline=True)
    link = SimulatedLink(sim, core)
    while not (core.state is State.FLYING and core.mission.index == 1):
        link.advance(sim.time + 0.05)
        assert sim.time < 40.0, core.reason
    t0, brakes, arrived = sim.time, [], None
    while sim.time < t0 + 15.0 and arrived is None:
        t = sim.time - t0
        link.cut_vehicle = any(c <= t < c + 0.45 for c in CUTS_S)
        link.advance(sim.time + STEP_S)
        brakes += [e["reason"] for e in core.drain_events() if e["event"] == "brake"]
        if np.linalg.norm(sim.state.pos_ned - goal) <= 0.25:
            arrived = t
    assert brakes.count("pose stale") == len(CUTS_S), brakes
    assert not [b for b in brakes if "unusable" in b], brakes
    assert arrived is not None and sim.collisions.count == 0
