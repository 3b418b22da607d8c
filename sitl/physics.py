"""The quadrotor's nonlinear equations of motion, thesis (3.1)-(3.13), integrated with RK4.

Symbols (thesis -> code), NED world frame, FRD body frame
    r_A (3.1)        pos_ned              position of the reference point A, m
    v_A (3.1)        vel_ned = R v_A      we integrate A's velocity in NED, not FRD (below)
    phi, theta, psi  q = [w, x, y, z]     body -> NED quaternion instead of (3.3)'s Euler angles
    omega (3.3)      omega_frd            body rates, rad/s
    Omega_P,i (3.7)  rotor_speed          rad/s (magnitudes; spin direction d_i from params)
    F_g (3.6)        F_g = m R^T g e3     weight in FRD
    -F_T             [0, 0, -sum T_i]     rotor thrust in FRD (u1 = -sum T_i, see rotors.py)
    F (3.5)          drag                 environment.drag_force_frd
    M_T (3.7)        rotor moment         [u2, u3, u4] of (3.10) with the rotor geometry
    M_g (3.8)        r_C x F_g
    I_P sum Omega_dot  counter_torque     I_P sum d_i Omega_dot_i e3
    w x I_P sum Omega  gyroscopic         omega x (I_P sum d_i Omega_i e3)

Rigid body with a centre-of-mass offset, (3.5) and (3.7) with r_C constant in FRD
(r_C_dot = r_C_ddot = 0), written with a_A = v_A_dot + omega x v_A (A's inertial
acceleration in FRD):
    m (a_A + w_dot x r_C + w x (w x r_C)) = F_g - F_T + F                          (3.5)
    I w_dot + w x I w + counter_torque + gyroscopic + m r_C x a_A = M_T + M_g + M   (3.7)
Eliminating a_A gives (I + m [r_C]x [r_C]x) w_dot = ..., the inertia about C; with r_C = 0
these are (3.12)-(3.13). Then r_dot = R v_A = vel_ned and vel_ned_dot = R a_A, and
q_dot = 1/2 q (x) [0, omega].

Departures from the thesis, and why
- Quaternion attitude: (3.4)'s Gamma is singular at theta = +-pi/2; a quaternion is not.
  It is renormalised after each RK4 step.
- NED velocity state: it is what telemetry, the controller and PX4 use, and it makes
  v_dot a rotation of a_A. The thesis's v_A (FRD) is R^T vel_ned.
- Rotor speeds are states with a first-order motor lag (rotors.py), so counter_torque uses
  the lag's Omega_dot; the thesis leaves Omega_P,i as given inputs.
- Drag, wind, the floor and solid obstacles are added (environment.py, collision.py).

Flat state x (17,): pos_ned 0:3, vel_ned 3:6, q 6:10, omega_frd 10:13, rotor_speed 13:17.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from common.structs import record
from sitl.attitude import add, cross, matvec, quat_normalize, scale, sub, to_frd, to_ned, vec
from sitl.collision import NO_HIT, CollisionLog, ObstacleSet, resolve
from sitl.environment import drag_force_frd, floor_height, ground_contact
from sitl.params import QuadParams
from sitl.rotors import commanded_speed, motor_lag, rotor_moment, rotor_thrust
from sitl.types import VehicleState

N_X = 17
POS, VEL, QUAT, OMEGA, ROTOR = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)

# The vehicle as the kernels read it: one (1,) structured array (common.structs.record), its
# fields read by name (p[0].mass). Why a record and not a NamedTuple: the physics step is
# called from Python at 1 kHz and more, and numba types a record array in C (docs/decisions.md).
PHYSICS_PARAMS = np.dtype([
    ("mass", "f8"),  # kg
    ("g", "f8"),  # m/s^2
    ("k_thrust", "f8"),  # T_i = k_thrust Omega_i^2 (3.11)
    ("c_torque", "f8"),  # rotor drag torque per thrust, m
    ("rotor_inertia", "f8"),  # I_P, kg m^2
    ("motor_tau", "f8"),  # first-order motor lag, s
    ("omega_max", "f8"),  # rad/s
    ("radius", "f8"),  # collision radius, m
    ("friction", "f8"),  # ground friction coefficient
    ("r_C", "f8", (3,)),  # centre of mass from A, FRD m
    ("drag", "f8", (3,)),  # linear drag per body axis, N s/m
    ("inertia", "f8", (3, 3)),  # I, kg m^2
    ("inertia_C_inv", "f8", (3, 3)),  # the inverse of the inertia about C (QuadParams)
    ("rotor_x", "f8", (4,)),  # rotor positions, FRD m
    ("rotor_y", "f8", (4,)),
    ("rotor_dir", "f8", (4,)),  # spin directions d_i = +-1
])


def pack_params(params: QuadParams) -> np.ndarray:
    """QuadParams -> the kernels' PHYSICS_PARAMS record (the one place it is built)."""
    rotors = np.asarray(params.rotor_positions, dtype=np.float64)
    return record(PHYSICS_PARAMS, {
        "mass": params.mass, "g": params.g, "k_thrust": params.k_thrust,
        "c_torque": params.c_torque, "rotor_inertia": params.rotor_inertia,
        "motor_tau": params.motor_time_constant, "omega_max": params.omega_max,
        "radius": params.collision_radius, "friction": params.ground_friction,
        "r_C": params.r_C, "drag": params.drag_linear, "inertia": params.inertia,
        "inertia_C_inv": np.linalg.inv(params.inertia_about_C), "rotor_x": rotors[:, 0],
        "rotor_y": rotors[:, 1], "rotor_dir": params.rotor_directions})


@njit(cache=True)
def rigid_body_rhs(
    x: np.ndarray,
    force_frd,
    moment_frd,
    h_rotor_frd,
    h_rotor_dot_frd,
    params: np.ndarray,
    out: np.ndarray,
) -> None:
    """out[0:13] = d/dt x[0:13] under a non-gravity force and moment about A, (3.1), (3.5)-(3.8).

    force_frd   -F_T + F, N;  moment_frd  M_T + M, N m (3-tuples, FRD, about A)
    h_rotor_frd  I_P sum d_i Omega_i e3 (rotor angular momentum), h_rotor_dot_frd its rate.
    params       the PHYSICS_PARAMS record (``pack_params``)
    """
    p = params[0]
    q = (x[6], x[7], x[8], x[9])
    w = vec(x, 10)
    m, r_C = p.mass, vec(p.r_C)
    F_g = to_frd(q, (0.0, 0.0, m * p.g))  # (3.6)
    F = add(F_g, force_frd)  # F_g - F_T + F of (3.5)
    M_g = cross(r_C, F_g)  # (3.8)
    gyroscopic = cross(w, h_rotor_frd)
    counter_torque = h_rotor_dot_frd
    w_x_Iw = cross(w, matvec(p.inertia, w))
    w_x_rC = cross(w, r_C)
    # (3.7) solved for w_dot, a_A eliminated with (3.5):
    # I_C w_dot = M_T + M + M_g - w x I w - gyroscopic - counter_torque - r_C x F
    #             + m r_C x (w x (w x r_C))
    rhs_w = add(moment_frd, M_g)
    rhs_w = sub(rhs_w, w_x_Iw)
    rhs_w = sub(rhs_w, gyroscopic)
    rhs_w = sub(rhs_w, counter_torque)
    rhs_w = sub(rhs_w, cross(r_C, F))
    rhs_w = add(rhs_w, scale(m, cross(r_C, cross(w, w_x_rC))))
    w_dot = matvec(p.inertia_C_inv, rhs_w)
    a_A = sub(sub(scale(1.0 / m, F), cross(w_dot, r_C)), cross(w, w_x_rC))
    v_dot_ned = to_ned(q, a_A)
    # q_dot = 1/2 q (x) [0, w]
    out[0], out[1], out[2] = x[3], x[4], x[5]  # (3.1): r_dot = R v_A = vel_ned
    out[3], out[4], out[5] = v_dot_ned
    out[6] = 0.5 * (-q[1] * w[0] - q[2] * w[1] - q[3] * w[2])
    out[7] = 0.5 * (q[0] * w[0] + q[2] * w[2] - q[3] * w[1])
    out[8] = 0.5 * (q[0] * w[1] - q[1] * w[2] + q[3] * w[0])
    out[9] = 0.5 * (q[0] * w[2] + q[1] * w[1] - q[2] * w[0])
    out[10], out[11], out[12] = w_dot


@njit(cache=True)
def rhs(
    x: np.ndarray, omega_cmd: np.ndarray, wind_ned, params: np.ndarray, out: np.ndarray
) -> None:
    """out = d/dt x (17,): motor lag, thrust (3.11), mixer moments (3.10), drag, rigid body."""
    p = params[0]
    q = (x[6], x[7], x[8], x[9])
    rotor_thrust_sum = 0.0
    M_T = (0.0, 0.0, 0.0)
    h, h_dot = 0.0, 0.0
    for i in range(4):
        omega_i, d_i = x[13 + i], p.rotor_dir[i]
        omega_dot_i = motor_lag(omega_cmd[i], omega_i, p.motor_tau)
        T_i = rotor_thrust(p.k_thrust, omega_i)  # (3.11); its moment is a column of (3.10)
        moment_i = rotor_moment(p.rotor_x[i], p.rotor_y[i], d_i, p.c_torque, T_i)
        M_T = add(M_T, moment_i)
        rotor_thrust_sum += T_i
        h += p.rotor_inertia * d_i * omega_i
        h_dot += p.rotor_inertia * d_i * omega_dot_i
        out[13 + i] = omega_dot_i
    thrust_force = (0.0, 0.0, -rotor_thrust_sum)  # -F_T = [0, 0, u1], u1 = -sum T_i
    drag = drag_force_frd(q, vec(x, 3), wind_ned, p.drag)
    rigid_body_rhs(x, add(thrust_force, drag), M_T, (0.0, 0.0, h), (0.0, 0.0, h_dot), params, out)


@njit(cache=True)
def rk4_step(
    x: np.ndarray, omega_cmd: np.ndarray, wind_ned, dt: float, params: np.ndarray
) -> np.ndarray:
    """One classical Runge-Kutta step; the wind and commands are held over the step."""
    k1, k2, k3, k4 = np.empty(N_X), np.empty(N_X), np.empty(N_X), np.empty(N_X)
    rhs(x, omega_cmd, wind_ned, params, k1)
    rhs(x + 0.5 * dt * k1, omega_cmd, wind_ned, params, k2)
    rhs(x + 0.5 * dt * k2, omega_cmd, wind_ned, params, k3)
    rhs(x + dt * k3, omega_cmd, wind_ned, params, k4)
    x_next = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    x_next[6:10] = quat_normalize(x_next[6:10])
    for i in range(13, 17):  # rotors cannot exceed their limit or reverse
        x_next[i] = min(params[0].omega_max, max(0.0, x_next[i]))
    return x_next


@njit(cache=True)
def physics_step(x, motor_cmd, wind_ned, dt, params, floor_z, boxes, bounds, walls):
    """RK4, then the floor and the obstacles. Returns (x, on_floor, normal_load N, hit)."""
    p = params[0]
    omega_cmd = np.empty(4)
    for i in range(4):
        omega_cmd[i] = commanded_speed(motor_cmd[i], p.omega_max)
    x = rk4_step(x, omega_cmd, (wind_ned[0], wind_ned[1], wind_ned[2]), dt, params)
    thrust = 0.0
    for i in range(4):
        thrust += rotor_thrust(p.k_thrust, x[13 + i])
    thrust_up = thrust * to_ned((x[6], x[7], x[8], x[9]), (0.0, 0.0, 1.0))[2]
    normal_load = p.mass * p.g - thrust_up
    on_floor = ground_contact(x, floor_z, normal_load, p.friction, p.mass, dt)
    hit = resolve(x, p.radius, boxes, bounds, walls)
    return x, on_floor, (normal_load if on_floor else 0.0), hit


def state_to_array(state: VehicleState) -> np.ndarray:
    x = np.empty(N_X)
    x[POS], x[VEL], x[OMEGA], x[ROTOR] = (
        state.pos_ned,
        state.vel_ned,
        state.omega_frd,
        state.rotor_speed,
    )
    q = np.asarray(state.q_wxyz, float)
    x[QUAT] = q / np.linalg.norm(q)
    return x


class QuadrotorPhysics:
    """The simulated vehicle: call ``step(motor_cmd, dt)``; read ``state`` when needed.

    params   QuadParams (sitl.params.load_vehicle)
    world    common.world.World or None: floor height, obstacles (solid), walls
    state    initial VehicleState (default: at rest on the floor below world.start, or at
             the origin; rotors stopped). Starting on or below the floor puts it on the floor.
    wind     object with velocity_ned(t) -> (3,) m/s (e.g. environment.Wind), or None
    """

    LANDED_AFTER_S = 0.1  # on the floor and pressed onto it this long -> landed
    MAX_SUBSTEP_S = 0.0025  # longer steps are split (RK4 accuracy, contact resolution)

    def __init__(
        self, params: QuadParams, world=None, state: VehicleState | None = None, wind=None
    ):
        self.params = params
        self.world = world
        self.wind = wind
        self.p = pack_params(params)
        self.obstacles = ObstacleSet.from_world(world)
        self.floor_z = floor_height(world)
        if state is None:  # at rest on the floor, below the world's start if it has one
            state = VehicleState()
            if world is not None and world.start is not None:
                state.pos_ned = np.array(world.start, float)
            state.pos_ned[2] = floor_height(world)
        self._x = state_to_array(state)
        for name, arr in (
            ("pos_ned", self._x[POS]),
            ("vel_ned", self._x[VEL]),
            ("q_wxyz", self._x[QUAT]),
            ("omega_frd", self._x[OMEGA]),
            ("rotor_speed", self._x[ROTOR]),
        ):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"state.{name}: expected finite numbers, got {arr.tolist()}")
        self.time = float(state.time)
        self.collisions = CollisionLog()
        self.on_floor = self._x[2] >= self.floor_z
        self._x[2] = min(self._x[2], self.floor_z)
        self._pressed_s = self.LANDED_AFTER_S if self.on_floor else 0.0
        self._zero_wind = np.zeros(3)
        self._cmd = np.zeros(4)

    @property
    def state(self) -> VehicleState:
        """A copy of the current state (built on demand)."""
        x = self._x
        return VehicleState(
            x[POS].copy(),
            x[VEL].copy(),
            x[QUAT].copy(),
            x[OMEGA].copy(),
            x[ROTOR].copy(),
            self.time,
        )

    @property
    def x(self) -> np.ndarray:
        """The flat state (read-only): pos 0:3, vel_ned 3:6, q 6:10, omega 10:13, rotors 13:17."""
        v = self._x.view()
        v.flags.writeable = False
        return v

    @property
    def landed(self) -> bool:
        """On the floor, pressed onto it (thrust below weight) for LANDED_AFTER_S."""
        return self._pressed_s >= self.LANDED_AFTER_S

    def wind_ned(self, t: float) -> np.ndarray:
        return (
            self._zero_wind if self.wind is None else np.asarray(self.wind.velocity_ned(t), float)
        )

    def step(self, motor_cmd, dt: float) -> None:
        """Advance by dt (s) with motor commands held (normalised 0..1, saturated).

        Steps longer than MAX_SUBSTEP_S are split into equal RK4 sub-steps, so any dt keeps
        the floor, the obstacles and the motor lag resolved.
        """
        if not dt > 0.0 or not np.isfinite(dt):
            raise ValueError(f"dt: must be a finite time step > 0 s, got {dt!r}")
        cmd = self._cmd
        try:
            cmd[:] = motor_cmd
        except (TypeError, ValueError):
            raise ValueError(f"motor_cmd: expected 4 commands in 0..1, got {motor_cmd!r}") from None
        if not np.all(np.isfinite(cmd)):
            raise ValueError(f"motor_cmd: expected 4 finite commands in 0..1, got {cmd.tolist()}")
        n = max(1, int(np.ceil(dt / self.MAX_SUBSTEP_S - 1e-9)))
        for _ in range(n):
            self._substep(cmd, dt / n)

    def _substep(self, cmd: np.ndarray, dt: float) -> None:
        ob = self.obstacles
        self._x, on_floor, load, hit = physics_step(
            self._x, cmd, self.wind_ned(self.time + 0.5 * dt), dt, self.p, self.floor_z,
            ob.boxes, ob.bounds, ob.walls,
        )  # fmt: skip
        self.time += dt
        self.on_floor = on_floor
        self._pressed_s = self._pressed_s + dt if (on_floor and load > 0.0) else 0.0
        log = self.collisions
        if hit != NO_HIT:
            if not log.in_contact:
                log.count += 1
                log.last_obstacle = ob.name(hit)
                log.last_time = self.time
                log.last_pos_ned = self._x[POS].copy()
            log.in_contact = True
        else:
            log.in_contact = False
