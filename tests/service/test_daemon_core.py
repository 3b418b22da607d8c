"""The daemon's logic (service/daemon/core.py) against the SITL in simulated time: every state
change from the ground to the goal, and each failsafe, with the vehicle's own view (its mode,
its position, what it received) as the reference."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from common.world import box_clearance, load_world
from guidance.obstacle_map import ObstacleMap
from protocol.mavlink import MavlinkCodec
from protocol.px4_modes import FlightMode
from service.daemon.core import STOP_HOLD_S, DaemonCore, State
from service.sitl_flight import SimulatedLink, flight_config
from sitl.simulator import Simulator

pytestmark = pytest.mark.slow  # seconds of simulated physics each

WORLD = load_world("lwall_cage")
OMAP = ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35, surface_spacing=0.05)


def flight(goal="hidden", *, pose="odometry", at_end="hold", **pose_cfg):
    sim = Simulator(WORLD, mocap=None)
    cfg = flight_config(WORLD, [(WORLD.goal(goal), 0.0)], pose, None)
    cfg = replace(cfg, mission=replace(cfg.mission, at_end=at_end),
                  pose=replace(cfg.pose, **pose_cfg))
    core = DaemonCore(cfg, OMAP, plan_inline=True)
    return sim, core, SimulatedLink(sim, core)


def run_until(link, done, limit: float) -> None:
    t_end = link.sim.time + limit
    while not done() and link.sim.time < t_end:
        link.advance(link.sim.time + 0.05)
    assert done(), f"not done after {limit} s: {link.core.state.value} ({link.core.reason})"


def states(core) -> list[str]:
    return [e["to"] for e in core.events if e["event"] == "state"]


def test_from_the_floor_every_state_in_order_to_the_goal_and_hold():
    sim, core, link = flight()
    assert core.state is State.WAITING_FOR_LINK
    run_until(link, lambda: core.state is State.HOLDING, 40.0)
    seen = [s for i, s in enumerate(states(core)) if i == 0 or s != states(core)[i - 1]]
    assert seen == ["waiting_for_pose", "arming", "taking_off", "streaming", "offboard",
                    "flying", "holding"]
    assert sim.autopilot.mode is FlightMode.OFFBOARD and sim.autopilot.armed
    assert np.linalg.norm(sim.state.pos_ned - WORLD.goal("hidden")) < 0.25
    assert sim.collisions.count == 0
    # each state change names its reason
    assert all(e["reason"] for e in core.events if e["event"] == "state")


def test_a_stale_pose_brakes_in_the_same_tick_then_lands():
    sim, core, link = flight(stale_s=0.3, land_after_s=2.0)
    run_until(link, lambda: core.state is State.FLYING and core.output is not None and
              np.linalg.norm(sim.state.vel_ned) > 0.5, 40.0)  # fmt: skip
    link.cut_vehicle = True  # ODOMETRY (and everything else) stops arriving
    cut_at = sim.time
    run_until(link, lambda: core.state is State.HOLDING, 1.0)
    brake = next(e for e in core.events if e["event"] == "brake")
    assert brake["reason"] == "pose stale"
    # braked within a tick of the pose going stale: stale_s after the last pose, + one tick
    assert brake["t"] - cut_at <= 0.3 + 0.1 + 1e-6
    run_until(link, lambda: core.state is State.LANDING, 3.0)
    assert core.state is State.LANDING and "pose stale" in core.reason
    link.cut_vehicle = False  # the vehicle hears NAV_LAND and lands; we hear it disarm
    run_until(link, lambda: core.state is State.DONE, 20.0)
    assert not sim.autopilot.armed and sim.collisions.count == 0


def test_a_short_pose_gap_holds_then_resumes_to_the_goal():
    sim, core, link = flight(stale_s=0.3, land_after_s=3.0)
    run_until(link, lambda: core.state is State.FLYING and core.output is not None, 40.0)
    link.advance(sim.time + 1.0)
    link.cut_vehicle = True
    run_until(link, lambda: core.state is State.HOLDING, 1.0)
    v_brake = np.linalg.norm(sim.state.vel_ned)
    link.advance(sim.time + 0.5)
    # braking: at least 1 m/s^2 on average (the SITL's position loop brakes at ~3 m/s^2)
    assert np.linalg.norm(sim.state.vel_ned) < v_brake - 0.5
    link.cut_vehicle = False
    run_until(link, lambda: core.state is State.HOLDING and "mission done" in core.reason, 20.0)
    assert any(e["event"] == "pose_back" for e in core.events)
    assert sim.collisions.count == 0
    assert np.linalg.norm(sim.state.pos_ned - WORLD.goal("hidden")) < 0.25


def test_an_unusable_solve_sends_the_brake_in_the_same_tick_and_restarts_cold():
    sim, core, link = flight()
    run_until(link, lambda: core.state is State.FLYING and core.output is not None, 40.0)
    link.advance(sim.time + 1.0)
    real_tick = core.stack.tick
    calls = []

    def failing_tick(x, now, measured_at=None):  # a solver failure injected on purpose
        out = real_tick(x, now, measured_at)
        calls.append(now)
        return replace(out, x_pred=np.full_like(out.x_pred, np.nan))

    core.stack.tick = failing_tick
    sent_before = len(link.sent)
    n_ticks = core.counts["ticks"]
    link.advance(sim.time + 0.1 + 1e-3)
    core.stack.tick = real_tick
    assert core.counts["ticks"] == n_ticks + 1 and calls
    brake = [e for e in core.events if e["event"] == "brake"]
    assert brake and brake[-1]["reason"].startswith("MPC solution unusable")
    assert brake[-1]["t"] == pytest.approx(calls[-1])  # in the tick that failed
    # the brake setpoint went out at the failing tick's time, before the next stream slot
    codec = MavlinkCodec(1, 1)
    at_tick = [codec.parse(d) for t, d in link.sent[sent_before:] if t == pytest.approx(calls[-1])]
    kinds = [m.get_type() for ms in at_tick for m in ms]
    assert "SET_POSITION_TARGET_LOCAL_NED" in kinds
    assert core.counts["mpc_restarts"] == 1
    run_until(link, lambda: core.state is State.HOLDING and "mission done" in core.reason, 20.0)
    assert sim.collisions.count == 0


def test_the_vehicle_leaving_offboard_stops_the_commands_for_good():
    sim, core, link = flight()
    run_until(link, lambda: core.state is State.FLYING and core.output is not None, 40.0)
    link.advance(sim.time + 0.5)
    sim.autopilot.command_mode(FlightMode.HOLD, sim.time)  # the pilot takes over
    run_until(link, lambda: core.state is State.FAILSAFE, 2.0)
    assert "left OFFBOARD" in core.reason
    t = sim.time
    link.advance(sim.time + 3.0)
    codec = MavlinkCodec(1, 1)
    after = [m.get_type() for when, d in link.sent if when > t + 0.05 for m in codec.parse(d)]
    assert "SET_POSITION_TARGET_LOCAL_NED" not in after
    assert not any(m == "COMMAND_LONG" for m in after)  # no DO_SET_MODE: never asks again
    assert sim.autopilot.mode is FlightMode.HOLD


def test_a_silent_vehicle_link_resumes_when_it_is_back_in_offboard():
    """Only the vehicle -> us direction fails (a one-way radio fade): our setpoints still
    arrive, so the vehicle stays in OFFBOARD; we brake on the stale pose and, when the link is
    back within land_after_s, fly on."""
    sim, core, link = flight(land_after_s=10.0)
    run_until(link, lambda: core.state is State.FLYING and core.output is not None, 40.0)
    link.cut_vehicle = True
    link.advance(sim.time + 4.0)  # past the 3 s heartbeat timeout: LOST
    assert core.link.offboard.phase.value == "lost"
    assert sim.autopilot.mode is FlightMode.OFFBOARD  # the brake setpoints kept it there
    link.cut_vehicle = False
    run_until(link, lambda: core.state is State.HOLDING and "mission done" in core.reason, 25.0)
    assert sim.collisions.count == 0


def test_stop_holds_a_moment_then_finishes():
    sim, core, link = flight()
    run_until(link, lambda: core.state is State.FLYING and core.output is not None, 40.0)
    core.stop(sim.time)
    t = sim.time
    run_until(link, lambda: core.finished, 1.0)
    assert STOP_HOLD_S - 0.05 <= sim.time - t <= STOP_HOLD_S + 0.05  # hold, then done


def test_the_vicon_pose_flies_and_is_forwarded_to_the_autopilot():
    from sitl.mocap import MocapConfig

    sim = Simulator(WORLD, mocap=MocapConfig())
    cfg = flight_config(WORLD, [(WORLD.goal("hidden"), 0.0)], "mocap", MocapConfig())
    core = DaemonCore(cfg, OMAP, plan_inline=True)
    link = SimulatedLink(sim, core)
    run_until(link, lambda: core.state is State.HOLDING, 40.0)
    assert sim.collisions.count == 0
    assert np.linalg.norm(sim.state.pos_ned - WORLD.goal("hidden")) < 0.25
    ev = sim.endpoint.vision
    assert ev.valid > 100 and not ev.refused  # forwarded at the mocap rate, all accepted


def test_a_goal_inside_a_box_is_refused_and_the_vehicle_holds():
    box = WORLD.obstacles[0]
    inside = 0.5 * (box.min + box.max)
    sim = Simulator(WORLD, mocap=None)
    cfg = flight_config(WORLD, [(inside, 0.0)], "odometry", None)
    core = DaemonCore(cfg, OMAP, plan_inline=True)
    link = SimulatedLink(sim, core)
    run_until(link, lambda: core.state is State.HOLDING, 40.0)
    assert core.reason.startswith("goal refused: goal_in_collision")
    p0 = sim.state.pos_ned.copy()
    link.advance(sim.time + 2.0)
    assert np.linalg.norm(sim.state.pos_ned - p0) < 0.1
    assert box_clearance(WORLD, sim.state.pos_ned[None], 0.35).min() > 0
