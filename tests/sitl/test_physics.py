"""Physics of the SITL vehicle: equilibrium, signs, conservation laws, floor, obstacles, wind."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from common.world import load_world
from sitl.attitude import euler_from_quat, quat_from_euler, quat_to_rot
from sitl.collision import ObstacleSet, first_hit
from sitl.environment import Wind, WindError
from sitl.params import load_vehicle
from sitl.physics import QuadrotorPhysics, pack_params, rhs, rigid_body_rhs
from sitl.rotors import allocate, mixer_matrix
from sitl.types import VehicleState

DT = 1e-3
F450 = load_vehicle("f450")


def flying(params, pos=(0.0, 0.0, -2.0), **kw) -> VehicleState:
    """A state in the air with the rotors at hover speed."""
    return VehicleState(
        pos_ned=np.array(pos, float), rotor_speed=np.full(4, params.hover_rotor_speed), **kw
    )


def run(sim: QuadrotorPhysics, cmd, seconds: float):
    for _ in range(round(seconds / DT)):
        sim.step(cmd, DT)


def cmd_for_speeds(params, omega) -> np.ndarray:
    """Motor commands whose steady rotor speeds are omega (thrust-linear commands)."""
    return (np.asarray(omega, float) / params.omega_max) ** 2


# --- parameters (the files themselves: tests/common/test_vehicle.py) ---
@pytest.mark.parametrize("name", ["f450", "crazyflie"])
def test_shipped_vehicles_hover_as_the_physics_says(name):
    """The derived hover quantities against the physics' own right-hand side."""
    p = load_vehicle(name)
    # At hover rotor speed, level and at rest, the vehicle neither climbs nor sinks.
    v_dot, w_dot = _accelerations_at_speeds(p, np.full(4, p.hover_rotor_speed))
    np.testing.assert_allclose(v_dot, 0.0, atol=1e-12 * p.g)
    np.testing.assert_allclose(w_dot, 0.0, atol=1e-9)
    # At full speed the climb is (T_max - m g) / m = g (1 / f_hover - 1): f_hover is m g / T_max
    # with T_max the thrust the physics really makes at omega_max.
    v_dot, _ = _accelerations_at_speeds(p, np.full(4, p.omega_max))
    assert -v_dot[2] == pytest.approx(p.g * (1 / p.hover_thrust_fraction - 1), rel=1e-12)


# --- equilibrium (3.21)-(3.22) ---
@pytest.mark.parametrize("name", ["f450", "crazyflie"])
def test_hover_commands_keep_the_vehicle_still(name):
    params = load_vehicle(name)
    sim = QuadrotorPhysics(params, state=flying(params))
    run(sim, np.full(4, params.hover_thrust_fraction), 5.0)
    s = sim.state
    np.testing.assert_allclose(s.pos_ned, [0, 0, -2], atol=1e-8)
    np.testing.assert_allclose(s.vel_ned, 0, atol=1e-8)
    np.testing.assert_allclose(s.omega_frd, 0, atol=1e-8)
    np.testing.assert_allclose(s.rotor_speed, params.hover_rotor_speed, rtol=1e-12)
    assert not sim.landed and sim.collisions.count == 0


# --- signs demanded by NED/FRD ---
def _accelerations(params, thrust_per_rotor):
    """(v_dot_ned, omega_dot) at level attitude with rotor thrusts T held steady."""
    return _accelerations_at_speeds(params, np.sqrt(np.asarray(thrust_per_rotor) / params.k_thrust))


def _accelerations_at_speeds(params, omega):
    """(v_dot_ned, omega_dot) at rest, level, with rotor speeds omega (rad/s) held steady."""
    omega = np.asarray(omega, float)
    x = np.zeros(17)
    x[6] = 1.0
    x[13:17] = omega
    out = np.empty(17)
    rhs(x, omega, (0.0, 0.0, 0.0), pack_params(params), out)
    return out[3:6], out[10:13]


def test_left_rotor_rolls_right():
    """Rotor 4 (left, y = -l) pushes up on the left side: +roll (right side down), u2 = l T4."""
    T = np.full(4, F450.mass * F450.g / 4)
    _, w_dot = _accelerations(F450, T + [0, 0, 0, 0.5])
    assert w_dot[0] > 0 and abs(w_dot[1]) < 1e-9
    assert w_dot[0] == pytest.approx(F450.arm_length * 0.5 / F450.inertia[0, 0], rel=1e-9)


def test_front_rotor_pitches_nose_up_and_then_accelerates_backwards():
    """Rotor 1 (front) lifts the nose: +pitch; then a_x < 0 (A_7,5 = -g)."""
    T = np.full(4, F450.mass * F450.g / 4)
    _, w_dot = _accelerations(F450, T + [0.5, 0, 0, 0])
    assert w_dot[1] > 0 and abs(w_dot[0]) < 1e-9
    # pitched up by 0.1 rad at hover thrust: the vehicle accelerates north-backwards (-x)
    sim = QuadrotorPhysics(F450, state=flying(F450, q_wxyz=quat_from_euler(0.0, 0.1, 0.0)))
    sim.step(np.full(4, F450.hover_thrust_fraction), DT)
    assert sim.state.vel_ned[0] < 0
    assert sim.state.vel_ned[0] / DT == pytest.approx(-F450.g * np.sin(0.1), rel=1e-2)


def test_roll_right_accelerates_east():
    """+roll tilts the thrust to the right (+y, east at zero yaw): A_8,4 = +g."""
    sim = QuadrotorPhysics(F450, state=flying(F450, q_wxyz=quat_from_euler(0.1, 0.0, 0.0)))
    sim.step(np.full(4, F450.hover_thrust_fraction), DT)
    assert sim.state.vel_ned[1] / DT == pytest.approx(F450.g * np.sin(0.1), rel=1e-2)


def test_positive_yaw_torque_turns_clockwise_seen_from_above():
    """Rotors 2 and 4 spin counter-clockwise (d = -1), so their drag torque on the body is +z:
    u4 = c_T (T2 + T4 - T1 - T3) > 0 gives psi_dot > 0, from north towards east."""
    T = np.full(4, F450.mass * F450.g / 4)
    v_dot, w_dot = _accelerations(F450, T + [-0.3, 0.3, -0.3, 0.3])
    assert w_dot[2] == pytest.approx(F450.c_torque * 1.2 / F450.inertia[2, 2], rel=1e-9)
    assert abs(w_dot[0]) < 1e-9 and abs(w_dot[1]) < 1e-9
    assert abs(v_dot[2]) < 1e-9  # the total thrust is unchanged
    cmd = cmd_for_speeds(F450, np.sqrt((T + [-0.3, 0.3, -0.3, 0.3]) / F450.k_thrust))
    sim = QuadrotorPhysics(F450, state=flying(F450))
    run(sim, cmd, 0.5)
    assert euler_from_quat(sim.state.q_wxyz)[2] > 0.01


def test_spinning_up_ccw_rotors_yaws_clockwise_by_counter_torque():
    """I_P sum d_i Omega_dot_i of (3.7): accelerating the d = -1 rotors reacts as +z on the body."""
    p = pack_params(F450)
    x = np.zeros(17)
    x[6] = 1.0
    out = np.empty(17)
    rhs(
        x, np.array([0.0, 100.0, 0.0, 100.0]), (0.0, 0.0, 0.0), p, out
    )  # rotors at rest, 2 and 4 commanded
    omega_dot_rotor = 100.0 / F450.motor_time_constant
    expected = 2 * F450.rotor_inertia * omega_dot_rotor / F450.inertia[2, 2]
    assert out[12] == pytest.approx(expected, rel=1e-9)


def test_free_fall_accelerates_down():
    v_dot, w_dot = _accelerations(F450, np.zeros(4))
    np.testing.assert_allclose(v_dot, [0.0, 0.0, F450.g], atol=1e-12)
    sim = QuadrotorPhysics(F450, state=VehicleState(pos_ned=np.array([0.0, 0.0, -50.0])))
    run(sim, np.zeros(4), 1.0)
    # v_z = (m g / D_z) (1 - exp(-D_z t / m)) with linear drag D_z
    tau = F450.mass / F450.drag_linear[2]
    assert sim.state.vel_ned[2] == pytest.approx(F450.g * tau * (1 - np.exp(-1.0 / tau)), rel=1e-9)


# --- conservation: ballistic spinning flight, no drag, no rotor torque ---
def _no_drag(params, **changes):
    return dataclasses.replace(params, drag_linear=np.zeros(3), **changes)


@pytest.mark.parametrize("r_C", [(0.0, 0.0, 0.0), (0.02, -0.01, 0.03)])
def test_energy_and_angular_momentum_are_conserved(r_C):
    """E = 1/2 m |v_C|^2 + 1/2 w.I_C w - m g z_C and H_C = R I_C w stay constant; |q| = 1.

    v_C = v_A + R (w x r_C). RK4 at 1 kHz over 3 s: relative drift below 1e-9.
    """
    params = _no_drag(F450, inertia=np.diag([0.0123, 0.0150, 0.0224]), r_C=np.array(r_C))
    I_C = params.inertia_about_C
    state = VehicleState(
        pos_ned=np.array([0.0, 0.0, -500.0]),
        vel_ned=np.array([3.0, -1.0, -20.0]),
        q_wxyz=quat_from_euler(0.3, -0.2, 1.0),
        omega_frd=np.array([4.0, -6.0, 2.5]),
    )
    sim = QuadrotorPhysics(params, state=state)

    def invariants():
        s = sim.state
        R = quat_to_rot(s.q_wxyz)
        v_C = s.vel_ned + R @ np.cross(s.omega_frd, params.r_C)
        z_C = s.pos_ned[2] + (R @ params.r_C)[2]
        energy = (
            0.5 * params.mass * v_C @ v_C
            + 0.5 * s.omega_frd @ I_C @ s.omega_frd
            - params.mass * params.g * z_C
        )
        return energy, R @ I_C @ s.omega_frd

    E0, H0 = invariants()
    for _ in range(3):
        run(sim, np.zeros(4), 1.0)
        E, H = invariants()
        assert abs(E - E0) <= 1e-9 * abs(E0)
        np.testing.assert_allclose(H, H0, rtol=0, atol=1e-9 * np.linalg.norm(H0))
        assert abs(np.linalg.norm(sim.state.q_wxyz) - 1.0) < 1e-12
    assert sim.state.pos_ned[2] < -400  # still in the air: no floor contact


def test_gyroscopic_term_conserves_total_angular_momentum():
    """Rotors spinning at constant speed (momentum h along body z), thrust and drag torque
    switched off: w x h of (3.7) exchanges momentum between axes; R (I w + h) and 1/2 w.I w
    are constant. Integrated here with RK4 on rigid_body_rhs directly."""
    params = _no_drag(F450, inertia=np.diag([0.0123, 0.0150, 0.0224]))
    p = pack_params(params)
    h = (0.0, 0.0, 0.05)  # N m s, e.g. two rotors 900 rad/s faster than the other two
    x = np.zeros(13)
    x[6:10] = quat_from_euler(0.2, 0.1, -0.4)
    x[10:13] = [3.0, -2.0, 1.0]
    zero = (0.0, 0.0, 0.0)

    def f(x):
        out = np.empty(13)
        rigid_body_rhs(x, (0.0, 0.0, -params.mass * params.g * 0.0), zero, h, zero, p, out)
        out[3:6] = 0.0  # translation is not under test
        return out

    def H(x):
        return quat_to_rot(x[6:10]) @ (params.inertia @ x[10:13] + np.array(h))

    H0, E0 = H(x), 0.5 * x[10:13] @ params.inertia @ x[10:13]
    for _ in range(2000):
        k1 = f(x)
        k2 = f(x + DT / 2 * k1)
        k3 = f(x + DT / 2 * k2)
        k4 = f(x + DT * k3)
        x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[6:10] /= np.linalg.norm(x[6:10])
    np.testing.assert_allclose(H(x), H0, atol=1e-9 * np.linalg.norm(H0))
    assert 0.5 * x[10:13] @ params.inertia @ x[10:13] == pytest.approx(E0, rel=1e-9)
    # and the term did act: without it the body-frame rates would differ
    assert not np.allclose(x[10:13], [3.0, -2.0, 1.0], atol=0.1)


# --- motors ---
def test_motor_lag_is_first_order_and_saturates():
    sim = QuadrotorPhysics(F450, state=flying(F450))
    tau, w0 = F450.motor_time_constant, F450.hover_rotor_speed
    w_cmd = F450.omega_max * np.sqrt(0.5)
    run(sim, np.full(4, 0.5), tau)
    expected = w_cmd + (w0 - w_cmd) * np.exp(-1.0)
    np.testing.assert_allclose(sim.state.rotor_speed, expected, rtol=1e-6)
    run(sim, np.full(4, 3.0), 1.0)  # over-range commands saturate at omega_max
    np.testing.assert_allclose(sim.state.rotor_speed, F450.omega_max, rtol=1e-6)
    assert np.all(sim.state.rotor_speed <= F450.omega_max)


# --- floor ---
def test_resting_on_the_floor_does_not_sink():
    world = load_world("lwall_cage")
    sim = QuadrotorPhysics(F450, world=world, state=VehicleState(pos_ned=np.array([1.5, 3.0, 0.0])))
    assert sim.landed
    run(sim, np.full(4, 0.2), 2.0)  # idling rotors: thrust below weight
    s = sim.state
    assert s.pos_ned[2] == 0.0 and np.all(s.vel_ned == 0.0)
    np.testing.assert_allclose(s.pos_ned[:2], [1.5, 3.0])
    assert sim.landed and sim.collisions.count == 0


def test_a_drop_lands_and_stops():
    world = load_world("lwall_cage")
    start = VehicleState(pos_ned=np.array([2.0, 2.0, -2.0]), vel_ned=np.array([1.5, 0.0, 0.0]))
    sim = QuadrotorPhysics(F450, world=world, state=start)
    assert not sim.landed
    z_max, t_land = -2.0, None
    for _ in range(3000):
        sim.step(np.zeros(4), DT)
        z_max = max(z_max, sim.state.pos_ned[2])
        if t_land is None and sim.on_floor:
            t_land = sim.time
    s = sim.state
    assert z_max <= 0.0  # never below the floor
    assert t_land == pytest.approx(np.sqrt(2 * 2.0 / F450.g), rel=0.05)  # free fall (light drag)
    assert s.pos_ned[2] == 0.0 and np.linalg.norm(s.vel_ned) == 0.0  # friction stopped the slide
    assert sim.landed
    assert abs(euler_from_quat(s.q_wxyz)[0]) < 1e-12  # sits level on its legs


def test_takeoff_leaves_the_floor():
    sim = QuadrotorPhysics(F450, state=VehicleState(rotor_speed=np.full(4, F450.hover_rotor_speed)))
    run(sim, np.full(4, 0.6), 0.5)
    assert sim.state.pos_ned[2] < -0.1 and not sim.landed and not sim.on_floor


# --- obstacles ---
def test_flying_into_a_wall_is_counted_and_stopped():
    world = load_world("lwall_cage")
    wall = next(b for b in world.obstacles if b.name == "long_leg")
    r = F450.collision_radius
    state = flying(F450, pos=(5.0, 3.0, -1.0), vel_ned=np.array([2.0, 0.0, 0.0]))
    sim = QuadrotorPhysics(F450, world=world, state=state)
    min_gap = np.inf
    for _ in range(1500):
        sim.step(np.full(4, F450.hover_thrust_fraction), DT)
        min_gap = min(min_gap, wall.distance(sim.state.pos_ned)[0])
    log = sim.collisions
    assert log.count == 1 and log.last_obstacle == "long_leg"
    assert log.last_pos_ned[0] == pytest.approx(wall.min[0] - r, abs=1e-9)
    assert min_gap >= r - 1e-9  # never inside the box
    assert sim.state.vel_ned[0] <= 1e-9


def test_compiled_collision_check_agrees_with_the_world():
    rng = np.random.default_rng(7)
    for name in ("lwall_cage", "box_room"):
        world = load_world(name)
        ob = ObstacleSet.from_world(world)
        lo, hi = world.bounds.min - 1.0, world.bounds.max + 1.0
        hi[2] = world.bounds.max[2] - 0.5  # the floor is the ground contact's, not a wall
        for p in rng.uniform(lo, hi, size=(2000, 3)):
            ours = first_hit(p, 0.3, ob.boxes, ob.bounds, ob.walls) != -1
            assert ours == world.collides(p, 0.3)[0], (name, p)


# --- wind ---
def test_steady_wind_carries_the_vehicle_at_wind_speed():
    wind = Wind(steady_ned=np.array([2.0, -1.0, 0.0]))
    sim = QuadrotorPhysics(F450, state=flying(F450, pos=(0, 0, -100)), wind=wind)
    run(sim, np.full(4, F450.hover_thrust_fraction), 40.0)  # tau = m / D ~ 5 s
    s = sim.state
    np.testing.assert_allclose(s.vel_ned[:2], [2.0, -1.0], atol=0.05)


def test_gusts_are_seeded_and_have_the_requested_spread():
    wind = Wind(steady_ned=np.array([1.0, 0.0, 0.0]), gust_std=np.array([0.5, 0.5, 0.2]), seed=4)
    again = Wind(steady_ned=np.array([1.0, 0.0, 0.0]), gust_std=np.array([0.5, 0.5, 0.2]), seed=4)
    other = Wind(steady_ned=np.array([1.0, 0.0, 0.0]), gust_std=np.array([0.5, 0.5, 0.2]), seed=5)
    t = np.arange(0.0, 2000.0, 0.05)
    samples = np.array([wind.velocity_ned(ti) for ti in t])
    np.testing.assert_array_equal(samples[:100], [again.velocity_ned(ti) for ti in t[:100]])
    assert not np.allclose(samples[:100], [other.velocity_ned(ti) for ti in t[:100]])
    np.testing.assert_allclose(samples.mean(axis=0), [1.0, 0.0, 0.0], atol=0.1)
    np.testing.assert_allclose(samples.std(axis=0), [0.5, 0.5, 0.2], rtol=0.25)


# --- mixer and allocation (the controller's inverse of (3.10)) ---
@pytest.mark.parametrize("layout", ["plus", "x"])
def test_allocation_round_trips_through_the_physics(layout):
    """Thrust and torques asked of allocate() are what the physics' rotors then produce."""
    params = dataclasses.replace(F450, layout=layout)
    mix = mixer_matrix(params)
    mix_inv = np.linalg.inv(mix)
    p = pack_params(params)
    rng = np.random.default_rng(11)
    for _ in range(20):
        thrust = rng.uniform(8.0, 20.0)
        torque = rng.uniform(-0.3, 0.3, 3) * [1, 1, 0.2]
        T, saturated = allocate(thrust, torque, mix_inv, params.max_rotor_thrust)
        assert not saturated
        omega = np.sqrt(T / params.k_thrust)
        x = np.zeros(17)
        x[6] = 1.0
        x[13:17] = omega
        out = np.empty(17)
        rhs(x, omega, (0.0, 0.0, 0.0), p, out)
        np.testing.assert_allclose(params.inertia @ out[10:13], torque, atol=1e-9)
        assert out[5] == pytest.approx(params.g - thrust / params.mass, abs=1e-9)


def test_allocation_gives_up_yaw_before_roll_and_pitch():
    mix_inv = np.linalg.inv(mixer_matrix(F450))
    rotor_max = F450.max_rotor_thrust
    torque = np.array([1.2, 0.0, 0.5])  # roll needs a 5.3 N split; yaw cannot also fit
    T, saturated = allocate(15.0, torque, mix_inv, rotor_max)
    produced = mixer_matrix(F450) @ T
    assert saturated and np.all(T >= 0) and np.all(T <= rotor_max + 1e-12)
    assert produced[1] == pytest.approx(1.2)  # roll kept in full
    assert 0 <= produced[3] < 0.5  # yaw reduced


def test_replays_are_bit_identical():
    def flight():
        wind = Wind(steady_ned=[1.0, 0.0, 0.0], gust_std=[0.6, 0.6, 0.2], seed=9)
        sim = QuadrotorPhysics(
            F450,
            world=load_world("lwall_cage"),
            wind=wind,
            state=flying(F450, pos=(2.0, 2.0, -1.0)),
        )
        cmds = np.random.default_rng(1).uniform(0.3, 0.4, size=(1500, 4))
        for cmd in cmds:
            sim.step(cmd, DT)
        return sim.x.copy(), sim.collisions.count

    a, b = flight(), flight()
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]


@pytest.mark.parametrize(
    "kwargs", [{"gust_std": [-1.0, 0, 0]}, {"steady_ned": [np.nan, 0, 0]}, {"length_scale": 0.0}]
)
def test_bad_wind_is_refused(kwargs):
    with pytest.raises(WindError):
        Wind(**kwargs)


def test_one_long_step_matches_many_short_ones():
    """step(dt) with any dt: 50 ms at once (split internally) agrees with 50 steps of 1 ms."""
    start = flying(
        F450, q_wxyz=quat_from_euler(0.1, -0.05, 0.3), omega_frd=np.array([0.5, -0.2, 0.1])
    )
    cmd = np.array([0.36, 0.33, 0.35, 0.34])
    fine, coarse = (
        QuadrotorPhysics(F450, state=start.copy()),
        QuadrotorPhysics(F450, state=start.copy()),
    )
    run(fine, cmd, 0.05)
    coarse.step(cmd, 0.05)
    assert coarse.time == pytest.approx(fine.time)
    np.testing.assert_allclose(coarse.x, fine.x, rtol=1e-7, atol=1e-7)


def test_the_walls_of_a_closed_room_are_solid():
    world = load_world("box_room")
    state = flying(F450, pos=(1.2, 1.2, -1.0), vel_ned=np.array([0.0, -3.0, 0.0]))
    sim = QuadrotorPhysics(F450, world=world, state=state)
    run(sim, np.full(4, F450.hover_thrust_fraction), 1.0)
    assert sim.collisions.count == 1 and sim.collisions.last_obstacle == "walls"
    assert sim.state.pos_ned[1] == pytest.approx(F450.collision_radius)  # against the y = 0 wall
    assert sim.state.vel_ned[1] >= -1e-9
