"""The commander's rules, with no physics: arming, modes, offboard entry and loss, takeoff, land."""

import math

import numpy as np
import pytest

from protocol.px4_modes import FlightMode, SystemStatus
from protocol.setpoints import AttitudeSetpoint, TrajectorySetpoint
from sitl.autopilot import Autopilot, MavResult, trapezoid
from sitl.params_store import ParamStore
from sitl.types import VehicleState

GROUND = VehicleState(pos_ned=np.array([1.0, 2.0, 0.0]))
T_READY = 2.0  # past SIM_EKF_WARMUP (1 s)


def at(z: float, x: float = 1.0, y: float = 2.0) -> VehicleState:
    return VehicleState(pos_ned=np.array([x, y, z]))


def armed_on_ground(params: ParamStore | None = None) -> Autopilot:
    ap = Autopilot(params or ParamStore())
    ap.update(GROUND, True, T_READY)
    assert ap.command_arm(True, False, T_READY).result == MavResult.ACCEPTED
    return ap


def flying_offboard(params: ParamStore | None = None, t: float = 10.0) -> Autopilot:
    ap = armed_on_ground(params)
    ap.update(at(-2.0), False, t)
    ap.offboard_setpoint_received(TrajectorySetpoint(pos_ned=np.array([3.0, 2.0, -2.0])), t)
    assert ap.command_mode(FlightMode.OFFBOARD, t).result == MavResult.ACCEPTED
    return ap


def texts(ap: Autopilot) -> str:
    return " | ".join(t for _, t in ap.pop_texts())


def test_arming_refused_while_the_estimator_warms_up_with_a_reason():
    ap = Autopilot(ParamStore())
    ap.update(GROUND, True, 0.2)
    out = ap.command_arm(True, False, 0.2)
    assert out.result == MavResult.TEMPORARILY_REJECTED and not ap.armed
    assert "estimator not ready" in out.text and "estimator not ready" in texts(ap)
    assert not ap.armable(0.2) and ap.armable(T_READY)
    assert ap.command_arm(True, False, T_READY).result == MavResult.ACCEPTED and ap.armed
    assert ap.system_status == SystemStatus.ACTIVE


def test_arming_refused_for_a_pose_fault_even_later():
    ap = Autopilot(ParamStore(), pose_fault="vehicle starts inside obstacle 'long_leg'")
    ap.update(GROUND, True, 50.0)
    out = ap.command_arm(True, False, 50.0)
    assert out.result == MavResult.TEMPORARILY_REJECTED and "long_leg" in out.text
    assert ap.command_arm(True, True, 50.0).result == MavResult.ACCEPTED  # 21196 forces


def test_arm_and_disarm_are_idempotent_and_disarm_in_air_is_refused():
    ap = armed_on_ground()
    assert ap.command_arm(True, False, T_READY).result == MavResult.ACCEPTED and ap.armed
    np.testing.assert_array_equal(ap.home_ned, GROUND.pos_ned)
    ap.update(at(-2.0), False, 3.0)
    out = ap.command_arm(False, False, 3.0)
    assert out.result == MavResult.DENIED and ap.armed and "in air" in out.text
    assert ap.command_arm(False, True, 3.0).result == MavResult.ACCEPTED and not ap.armed
    assert ap.command_arm(False, False, 3.0).result == MavResult.ACCEPTED


def test_heartbeat_status_follows_arming_and_failsafe():
    ap = Autopilot(ParamStore())
    assert ap.system_status == SystemStatus.STANDBY
    ap = flying_offboard()
    assert ap.system_status == SystemStatus.ACTIVE
    ap.update(at(-2.0), False, 11.5)
    assert ap.system_status == SystemStatus.CRITICAL


def test_offboard_entry_needs_a_recent_setpoint_recency_only():
    ap = armed_on_ground()
    ap.update(at(-2.0), False, 5.0)
    out = ap.command_mode(FlightMode.OFFBOARD, 5.0)
    assert out.result == MavResult.TEMPORARILY_REJECTED and "never received" in out.text
    assert "Offboard refused" in texts(ap) and ap.mode != FlightMode.OFFBOARD
    sp = TrajectorySetpoint(vel_ned=np.array([0.5, 0.0, 0.0]))
    ap.offboard_setpoint_received(sp, 5.0)
    # One setpoint a millisecond earlier is enough (SDKs do exactly this).
    assert ap.command_mode(FlightMode.OFFBOARD, 5.001).result == MavResult.ACCEPTED
    assert ap.mode == FlightMode.OFFBOARD
    assert ap.update(at(-2.0), False, 5.01) is sp  # applied only now, in OFFBOARD
    ap2 = armed_on_ground()
    ap2.offboard_setpoint_received(sp, 5.0)
    out = ap2.command_mode(FlightMode.OFFBOARD, 6.2)  # older than COM_OF_LOSS_T = 1 s
    assert out.result == MavResult.TEMPORARILY_REJECTED and "last one 1.20 s ago" in out.text


def test_setpoints_are_proof_of_life_in_any_mode_but_applied_only_in_offboard():
    ap = flying_offboard(t=10.0)
    ap.update(at(-2.0, x=2.0), False, 10.5)
    assert ap.command_mode(FlightMode.HOLD, 10.5).result == MavResult.ACCEPTED
    sp = TrajectorySetpoint(pos_ned=np.array([9.0, 9.0, -2.0]))
    for k in range(30):  # a stream at 10 Hz keeps coming: no failsafe, not applied
        ap.offboard_setpoint_received(sp, 10.5 + 0.1 * k)
        out = ap.update(at(-2.0, x=2.0), False, 10.55 + 0.1 * k)
        assert ap.mode == FlightMode.HOLD and out is not sp and not ap.failsafe
    np.testing.assert_allclose(out.pos_ned, [2.0, 2.0, -2.0])  # holds where Hold began
    # ... and the stream keeps OFFBOARD available.
    assert ap.command_mode(FlightMode.OFFBOARD, 13.5).result == MavResult.ACCEPTED


@pytest.mark.parametrize("action,mode", [(5, FlightMode.HOLD), (4, FlightMode.LAND),
                                         (0, FlightMode.POSCTL)])
def test_offboard_loss_triggers_the_configured_failsafe(action, mode):
    params = ParamStore({"COM_OBL_RC_ACT": action, "COM_OF_LOSS_T": 0.5})
    ap = flying_offboard(params, t=10.0)
    texts(ap)
    ap.update(at(-2.0, x=2.0), False, 10.4)
    assert ap.mode == FlightMode.OFFBOARD and not ap.failsafe
    ap.update(at(-2.0, x=2.0), False, 10.6)
    assert ap.mode == mode and ap.failsafe and ap.system_status == SystemStatus.CRITICAL
    said = texts(ap)
    assert "Failsafe" in said and mode.px4_name in said
    out = ap.update(at(-2.0, x=2.0), False, 10.7)
    if mode == FlightMode.LAND:
        assert math.isnan(out.pos_ned[2]) and out.vel_ned[2] > 0  # descending
    else:
        np.testing.assert_allclose(out.pos_ned, [2.0, 2.0, -2.0])  # holds where it was lost
    # A new mode request clears the failsafe.
    ap.offboard_setpoint_received(TrajectorySetpoint(vel_ned=np.zeros(3)), 11.0)
    assert ap.command_mode(FlightMode.OFFBOARD, 11.0).result == MavResult.ACCEPTED
    assert not ap.failsafe and ap.system_status == SystemStatus.ACTIVE


def test_failsafe_parameter_rejects_unimplemented_actions():
    params = ParamStore()
    assert "unsupported" in params.set("COM_OBL_RC_ACT", 6)
    assert params.get("COM_OBL_RC_ACT") == 5


def test_takeoff_climbs_to_the_parameter_altitude_and_holds():
    params = ParamStore({"MIS_TAKEOFF_ALT": 3.0})
    ap = armed_on_ground(params)
    assert ap.command_takeoff(T_READY).result == MavResult.ACCEPTED
    assert ap.mode == FlightMode.TAKEOFF
    zs, t = [], T_READY
    while ap.mode == FlightMode.TAKEOFF and t < 20:
        t += 0.05
        out = ap.update(at(zs[-1] if zs else 0.0), zs == [], t)
        zs.append(out.pos_ned[2])  # a perfect tracker sits on its setpoint
    assert ap.mode == FlightMode.HOLD
    assert min(zs) == pytest.approx(-3.0) and all(np.diff(zs) <= 1e-12)  # monotone climb
    np.testing.assert_allclose(ap.update(at(-3.0), False, t + 0.1).pos_ned, [1, 2, -3])


def test_takeoff_refused_when_disarmed():
    ap = Autopilot(ParamStore())
    ap.update(GROUND, True, T_READY)
    out = ap.command_takeoff(T_READY)
    assert out.result == MavResult.TEMPORARILY_REJECTED and "not armed" in texts(ap)


def test_land_descends_then_disarms_on_touchdown():
    ap = armed_on_ground()
    ap.update(at(-2.0), False, 5.0)
    assert ap.command_land(5.0).result == MavResult.ACCEPTED
    out = ap.update(at(-1.0), False, 6.0)
    assert out.vel_ned[2] == pytest.approx(ap.params.get("MPC_LAND_SPEED"))
    ap.update(at(0.0), True, 8.0)
    assert ap.armed  # touchdown must last TOUCHDOWN_CONFIRM_S
    ap.update(at(0.0), True, 8.5)
    assert not ap.armed and "Landing complete" in texts(ap)
    assert ap.update(at(0.0), True, 8.6) is None


def test_armed_on_the_ground_in_hold_idles():
    ap = armed_on_ground()
    assert ap.update(GROUND, True, 3.0) is None


def test_attitude_setpoints_pass_through_in_offboard():
    ap = armed_on_ground()
    sp = AttitudeSetpoint(q_wxyz=np.array([1.0, 0, 0, 0]), thrust=0.6)
    ap.offboard_setpoint_received(sp, 3.0)
    ap.command_mode(FlightMode.OFFBOARD, 3.0)
    assert ap.update(GROUND, True, 3.01) is sp


@pytest.mark.parametrize("d,v,a", [(2.5, 1.5, 1.0), (0.5, 1.5, 1.0), (10.0, 2.0, 0.5)])
def test_trapezoid_profile_is_consistent(d, v, a):
    ts = np.linspace(0, 30, 30001)
    s = np.array([trapezoid(d, v, a, t)[0] for t in ts])
    vel = np.array([trapezoid(d, v, a, t)[1] for t in ts])
    assert s[-1] == pytest.approx(d) and vel.max() <= v + 1e-12
    np.testing.assert_allclose(np.gradient(s, ts)[1:-1], vel[1:-1], atol=2e-3)
    assert np.all(np.abs(np.diff(vel)) <= a * (ts[1] - ts[0]) + 1e-9)


def test_simulated_takeoff_hold_and_land_with_physics():
    """The commander on the real physics and controller: climb, hold, land, disarm."""
    from common.world import load_world
    from sitl.simulator import Simulator

    sim = Simulator(load_world("lwall_cage"), mocap=None)
    sim.advance(1.5)
    ap = sim.autopilot
    assert ap.command_arm(True, False, sim.time).result == MavResult.ACCEPTED
    assert ap.command_takeoff(sim.time).result == MavResult.ACCEPTED
    sim.advance(9.0)
    alt = sim.params.get("MIS_TAKEOFF_ALT")
    assert ap.mode == FlightMode.HOLD and not sim.physics.landed
    np.testing.assert_allclose(sim.state.pos_ned, [1.5, 3.0, -alt], atol=0.1)
    assert ap.command_land(sim.time).result == MavResult.ACCEPTED
    sim.advance(16.0)
    assert not ap.armed and sim.physics.landed and "Landing complete" in texts(ap)
    assert abs(sim.state.pos_ned[2]) < 0.01 and sim.collisions.count == 0
    np.testing.assert_allclose(sim.state.pos_ned[:2], [1.5, 3.0], atol=0.1)


def test_preflight_auto_disarm_and_land_mode_on_the_ground():
    ap = armed_on_ground(ParamStore({"COM_DISARM_PRFLT": 5.0}))
    ap.command_land(T_READY)  # LAND while still on the ground: idles, no touchdown disarm
    assert ap.update(GROUND, True, T_READY + 1.0) is None and ap.armed
    ap.update(GROUND, True, T_READY + 5.5)
    assert not ap.armed and "no takeoff within COM_DISARM_PRFLT=5 s" in texts(ap)
    never = armed_on_ground(ParamStore({"COM_DISARM_PRFLT": 0.0}))
    never.update(GROUND, True, 500.0)
    assert never.armed


def test_a_collision_is_counted_and_told_never_passed_through():
    """Offboard into the L-wall's long leg: the hit is counted once, a CRITICAL STATUSTEXT names
    the obstacle, and the vehicle does not pass through it."""
    from common.world import load_world
    from sitl.simulator import Simulator

    world = load_world("lwall_cage")
    sim = Simulator(world, mocap=None, start_ned=np.array([5.0, 3.0, 0.0]))
    sim.advance(1.5)
    ap = sim.autopilot
    assert ap.command_arm(True, False, sim.time).result == MavResult.ACCEPTED
    assert ap.command_takeoff(sim.time).result == MavResult.ACCEPTED
    sim.advance(8.0)
    texts(ap)
    target = TrajectorySetpoint(pos_ned=np.array([7.0, 3.0, -1.0]), yaw=0.0)  # behind the leg
    ap.offboard_setpoint_received(target, sim.time)
    assert ap.command_mode(FlightMode.OFFBOARD, sim.time).result == MavResult.ACCEPTED
    for _ in range(40):  # keep streaming for 4 s
        ap.offboard_setpoint_received(target, sim.time)
        sim.advance(sim.time + 0.1)
    said = texts(ap)
    assert sim.collisions.count >= 1 and sim.collisions.last_obstacle == "long_leg"
    assert "Collision #1 with long_leg" in said
    assert sim.state.pos_ned[0] < 6.0  # stopped at the leg's near face (x = 6.0), not through
