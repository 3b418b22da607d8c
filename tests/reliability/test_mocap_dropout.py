"""Motion-capture dropouts mid-flight (the L-wall hidden goal, pose source vicon, simulated
time): 0.5 s -> brake and hold within a tick of the pose going stale, resume when it is back and
reach the goal; 3 s -> land (NAV_LAND; the vehicle disarms on the floor). The reference is the
vehicle's own view: its true speed while braking, its mode, armed state and position."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from protocol.px4_modes import FlightMode
from service.daemon.core import DaemonCore, State
from service.sitl_flight import SimulatedLink, flight_config
from sitl.mocap import MocapConfig
from sitl.simulator import Simulator

pytestmark = pytest.mark.slow

WORLD = load_world("lwall_cage")
OMAP = ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35, surface_spacing=0.05)
GOAL = WORLD.goal("hidden")


def vicon_flight(**pose):
    sim = Simulator(WORLD, mocap=MocapConfig())
    cfg = flight_config(WORLD, [(GOAL, 0.0)], "mocap", MocapConfig())
    cfg = replace(cfg, pose=replace(cfg.pose, **pose))
    core = DaemonCore(cfg, OMAP, plan_inline=True)
    return sim, core, SimulatedLink(sim, core)


def run_until(link, done, limit: float, step: float = 0.01) -> None:
    """test_daemon_core's, at a finer step: the braking is judged within a tenth of a second."""
    end = link.sim.time + limit
    while not done() and link.sim.time < end:
        link.advance(link.sim.time + step)
    assert done(), f"not done in {limit} s: {link.core.state.value} ({link.core.reason})"


def mid_flight(sim, core, link) -> float:
    run_until(link, lambda: core.state is State.FLYING and np.linalg.norm(sim.state.vel_ned) >
              0.5, 40.0)  # fmt: skip
    return float(np.linalg.norm(sim.state.vel_ned))


def test_half_a_second_of_mocap_lost_brakes_holds_and_resumes_to_the_goal():
    sim, core, link = vicon_flight()  # defaults: stale after 0.3 s, land after 3 s more
    v0 = mid_flight(sim, core, link)
    link.cut_mocap = True
    cut = sim.time
    run_until(link, lambda: core.state is State.HOLDING, 0.5)
    v_brake = float(np.linalg.norm(sim.state.vel_ned))
    speeds = []  # after the brake, to the pose's return: the autopilot's lag, then slowing
    while sim.time < cut + 0.5 - 1e-9:
        link.advance(min(sim.time + 0.01, cut + 0.5))
        speeds.append(float(np.linalg.norm(sim.state.vel_ned)))
    brake = [e for e in core.events if e["event"] == "brake"]
    assert brake and brake[-1]["reason"] == "pose stale"
    # within a tick (0.1 s at 10 Hz) of the pose going stale (0.3 s after the last frame)
    assert brake[-1]["t"] - cut <= 0.3 + 0.1 + 0.02
    assert core.state is State.HOLDING and sim.autopilot.mode is FlightMode.OFFBOARD
    v_at_back = float(np.linalg.norm(sim.state.vel_ned))
    link.cut_mocap = False
    run_until(link, lambda: core.state is State.HOLDING and "mission done" in core.reason, 25.0)
    back = [e for e in core.events if e["event"] == "pose_back"]
    assert back and 0.2 <= back[-1]["after_s"] <= 0.35
    # it was braking when the pose came back: slower than its peak since the brake (the
    # vehicle may still have been speeding up at the cut: the tilt takes a moment to reverse)
    assert v_at_back < max(speeds) and speeds[-1] < speeds[-2]
    assert sim.collisions.count == 0 and sim.autopilot.armed
    assert np.linalg.norm(sim.state.pos_ned - GOAL) < 0.25
    print(f"\n0.5 s dropout: braked {brake[-1]['t'] - cut:.3f} s after the cut, speed "
          f"{v0:.2f} at the cut, {v_brake:.2f} at the brake, peak {max(speeds):.2f}, "
          f"{v_at_back:.2f} m/s when the pose came back, resumed "
          f"after {back[-1]['after_s']} s stale")


@pytest.mark.parametrize("land_after_s, gap_s", [(2.5, 3.0), (3.0, 3.5)])
def test_seconds_of_mocap_lost_land_the_vehicle(land_after_s, gap_s):
    """land_after_s counts from the pose going stale (stale_s = 0.3 s after the last frame):
    a 3 s gap lands with land_after_s 2.5; the default (3 s) lands a gap of 3.3 s or more."""
    sim, core, link = vicon_flight(land_after_s=land_after_s)
    mid_flight(sim, core, link)
    link.cut_mocap = True
    cut = sim.time
    run_until(link, lambda: core.state is State.LANDING, gap_s)
    landing_at = sim.time - cut
    # the last frame is up to a frame (plus its latency) before the cut; going stale and then
    # landing are each decided at the next guidance tick after the moment: up to two ticks late
    nominal, tick = core.cfg.pose.stale_s + land_after_s, 1.0 / core.cfg.guidance.rate_hz
    frame = 1.0 / MocapConfig().rate_hz + MocapConfig().faults.latency_s
    assert nominal - frame - 1e-9 <= landing_at <= nominal + 2 * tick + 0.01 + 1e-9  # 0.01: step
    link.cut_mocap = False  # the pose comes back: too late, the landing goes on
    run_until(link, lambda: core.state is State.DONE, 25.0)
    assert not sim.autopilot.armed and sim.collisions.count == 0
    assert sim.state.pos_ned[2] > -0.1  # on the floor (NED z up is negative)
    print(f"\n{gap_s} s dropout, land_after_s {land_after_s}: NAV_LAND {landing_at:.2f} s "
          "after the cut; landed and disarmed")
