"""The quadrotor model the guidance uses: hover linearization and its discretization.

Thesis chapter 3, sections 3.3 and 3.4.

Symbols (thesis -> code)
    x  (3.9)   state [r_A (NED, m), phi, theta, psi (rad), v_A (NED, m/s), omega (rad/s)]
    u  (3.10)  input [u1 (N, body z force; negative is upward thrust), u2, u3, u4 (N m)]
    x_e, u_e (3.21)-(3.22)  hover equilibrium: x_e = [0, 0, -z_e, 0...], u_e = [-m g, 0, 0, 0]
    A, B (3.23)  continuous Jacobians at hover
    G(T), H(T) (3.24)-(3.27)  zero-order-hold discretization -> ``Ad``, ``Bd`` here

Frames, stated once (a departure from (3.9), which writes v_A in FRD)
    The linearization (3.23) is taken at hover with the body axes on NED (psi = 0), where FRD
    and NED velocity coincide, and its translational rows do not depend on psi. We use it as
    a heading-free model: v is the NED velocity, phi and theta are the tilts about north and
    east, omega the body rates turned by the heading into those axes, psi the heading. Read
    as FRD, every velocity would be turned by the heading: NED setpoints made from it agree
    with the vehicle only near psi = 0. ``state_from_pose`` converts a measured pose once.

Departures from the thesis
    (3.24) as printed maps deviations to absolute states. Written correctly it is
    x+ - x_e = G (x - x_e) + H (u - u_e). We keep absolute coordinates for the MPC, which
    gives the affine model x+ = Ad x + Bd u + w_bar with w_bar = (I - Ad) x_e - Bd u_e.
    Because every position is an equilibrium, (I - Ad) x_e = 0 and w_bar = -Bd u_e: the
    gravity drift the thrust must cancel. This is the ``w_bar`` of (2.1)/(2.22).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from common.rotations import euler_zyx, quat_to_matrix
from common.vehicle import Vehicle, load_vehicle
from guidance.errors import InvalidInputError
from guidance.validate import as_array, check_fields, positive

N_STATE = 12
N_INPUT = 4
G_STANDARD = 9.80665  # m/s^2

# Named slices of the 12-state vector (3.9).
POS = slice(0, 3)
EULER = slice(3, 6)
VEL = slice(6, 9)
OMEGA = slice(9, 12)


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body parameters the linear model needs.

    mass     kg
    inertia  (3,) kg m^2, principal moments about body x, y, z (FRD)
    g        m/s^2
    """

    mass: float
    inertia: tuple[float, float, float]
    g: float = G_STANDARD

    def __post_init__(self) -> None:
        check_fields(self, positive=("mass", "g"))
        inertia = as_array("inertia", self.inertia, (3,))
        if np.any(inertia <= 0):
            raise InvalidInputError(
                f"inertia: every principal moment must be > 0, got {tuple(inertia)}"
            )
        object.__setattr__(self, "inertia", tuple(float(v) for v in inertia))

    @classmethod
    def from_vehicle(cls, vehicle: Vehicle) -> VehicleParams:
        """The linear model's part of a vehicle description (principal moments only)."""
        return cls(mass=vehicle.mass, inertia=vehicle.principal_inertia, g=vehicle.g)

    @property
    def hover_input(self) -> np.ndarray:
        """u_e of (3.22): body-z force -m g (upward in FRD) and zero torques."""
        return np.array([-self.mass * self.g, 0.0, 0.0, 0.0])


# The F450 of common/vehicles/f450.json, the vehicle the SITL flies; its collision radius is
# the stack's default vehicle radius.
F450_VEHICLE = load_vehicle("f450")
F450 = VehicleParams.from_vehicle(F450_VEHICLE)


def hover_jacobians(params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time A (12x12) and B (12x4) of (3.23) at the hover point (3.21)-(3.22).

    Zero-based, the thesis's one-based entries are: position and Euler rates equal
    velocity and body rates; dvx/dtheta = -g, dvy/dphi = +g (NED/FRD); dvz/du1 = 1/m,
    domega/du_{2,3,4} = I^-1.
    """
    A = np.zeros((N_STATE, N_STATE))
    A[POS, VEL] = np.eye(3)
    A[EULER, OMEGA] = np.eye(3)
    A[6, 4] = -params.g
    A[7, 3] = params.g
    B = np.zeros((N_STATE, N_INPUT))
    B[8, 0] = 1.0 / params.mass
    B[9, 1], B[10, 2], B[11, 3] = (1.0 / i for i in params.inertia)
    return A, B


def discretize_zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (3.25)-(3.27) through one matrix exponential.

    exp([[A, B], [0, 0]] dt) = [[G, H], [0, I]], so G = e^{A dt} and
    H = (integral_0^dt e^{A s} ds) B, exactly, with no inverse of A (A is singular here).
    """
    dt = positive("dt", dt)
    A = as_array("A", A, (None, None))
    n = A.shape[0]
    B = as_array("B", B, (n, None))
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * dt)
    return E[:n, :n].copy(), E[:n, n:].copy()


@dataclass(frozen=True)
class DiscreteModel:
    """x+ = Ad x + Bd u + w_bar, absolute coordinates (see module docstring)."""

    Ad: np.ndarray
    Bd: np.ndarray
    w_bar: np.ndarray
    dt: float
    params: VehicleParams

    @property
    def hover_input(self) -> np.ndarray:
        return self.params.hover_input


def quadrotor_model(params: VehicleParams = F450, dt: float = 0.05) -> DiscreteModel:
    """The discretized hover model of section 3.4 with its gravity drift w_bar."""
    A, B = hover_jacobians(params)
    Ad, Bd = discretize_zoh(A, B, dt)
    w_bar = -Bd @ params.hover_input
    return DiscreteModel(Ad=Ad, Bd=Bd, w_bar=w_bar, dt=float(dt), params=params)


def state_from_pose(pos_ned, q_wxyz, vel_ned, omega_frd) -> np.ndarray:
    """The state vector (3.9) in the heading-free frame of the module docstring, from a
    measured pose: position NED (m), attitude as a body FRD -> NED quaternion [w, x, y, z],
    velocity NED (m/s), body rates FRD (rad/s).

    psi is the 3-2-1 heading; phi and theta are the tilt of the thrust axis z_b = R e3 about
    north and east, the angles with Ry(theta) Rx(phi) e3 = z_b: phi = -asin(z_b,E),
    theta = atan2(z_b,N, z_b,D) (the body's own roll and pitch at psi = 0, and independent of
    the heading; the tilt must stay under 90 degrees, as the linearization needs anyway); the
    body rates are turned by Rz(psi) into the same axes."""
    pos = as_array("pos_ned", pos_ned, (3,))
    q = as_array("q_wxyz", q_wxyz, (4,))
    if not 0.5 < float(np.linalg.norm(q)) < 1.5:
        raise InvalidInputError(f"q_wxyz: expected a unit quaternion, got norm {np.linalg.norm(q)}")
    q = q / np.linalg.norm(q)
    psi = float(euler_zyx(q)[2])
    rz = _rz(psi)
    z_b = quat_to_matrix(q)[:, 2]
    x = np.empty(N_STATE)
    x[POS] = pos
    x[EULER] = (-np.arcsin(np.clip(z_b[1], -1.0, 1.0)), np.arctan2(z_b[0], z_b[2]), psi)
    x[VEL] = as_array("vel_ned", vel_ned, (3,))
    x[OMEGA] = rz @ as_array("omega_frd", omega_frd, (3,))
    return x


def _rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def predict_state(params: VehicleParams, x, u, tau: float) -> np.ndarray:
    """The state tau seconds after x under the constant input u, on the hover model: the
    exact zero-order hold of (3.23) over tau, x(tau) = G(tau) x + H(tau) (u - u_e) (the affine
    form of (3.24) in absolute coordinates, as ``quadrotor_model``). Bridges a measurement's
    age: the state now from one taken tau ago while u was being flown."""
    x = as_array("x", x, (N_STATE,))
    u = as_array("u", u, (N_INPUT,))
    tau = float(tau)
    if not (np.isfinite(tau) and tau >= 0.0):
        raise InvalidInputError(f"tau: expected a finite time >= 0 s, got {tau!r}")
    if tau == 0.0:
        return x.copy()
    G, H = discretize_zoh(*hover_jacobians(params), tau)
    return G @ x + H @ (u - params.hover_input)
