"""Rotors: thrust (3.11), the mixer (3.10), motor lag and saturation, and the inverse mixer.

Symbols
    T_i = k Omega_i^2                         (3.11), N
    [sum T, u2, u3, u4] = Mix T              (3.10), with
        u2 = -sum y_i T_i   (roll torque, N m)  u3 = sum x_i T_i   (pitch torque)
        u4 = -sum d_i c_T T_i                    (yaw torque; d_i = +1 spins about body +z)
    For the '+' layout (rotor 1 front, 2 right, 3 back, 4 left; d = [+1, -1, +1, -1]) these
    rows are exactly (3.10): [0, -l, 0, l], [l, 0, -l, 0], [-c_T, c_T, -c_T, c_T].
    Omega_dot = (Omega_cmd - Omega) / tau     first-order motor lag (not in the thesis)

Departure from the thesis: (3.10)'s first row is sum T_i while -F_T = [0, 0, u1] with
u1 = -m g at hover (3.22); the rotors push along -z (FRD up), so in the model's sign
u1 = -sum T_i. We keep the mixer's first row as the positive collective thrust and
apply the sign where the force enters the dynamics.

Motor commands are normalised 0..1 and linear in thrust, as PX4's actuator_motors (the
mixer's output, before THR_MDL_FAC shapes it into a motor signal):
T_cmd,i = cmd_i k Omega_max^2, so Omega_cmd,i = Omega_max sqrt(cmd_i).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sitl.params import QuadParams


def mixer_matrix(params: QuadParams) -> np.ndarray:
    """(4, 4) Mix of (3.10): rows collective thrust, u2, u3, u4 from rotor thrusts T."""
    pos = params.rotor_positions
    d = params.rotor_directions
    return np.vstack([np.ones(4), -pos[:, 1], pos[:, 0], -d * params.c_torque])


@njit(cache=True)
def rotor_thrust(k_thrust: float, omega_i: float) -> float:
    """T_i = k Omega_i^2 (3.11), N."""
    return k_thrust * omega_i * omega_i


@njit(cache=True)
def rotor_moment(x_i: float, y_i: float, d_i: float, c_torque: float, T_i: float):
    """One rotor's column of (3.10), times T_i: (p_i x [0, 0, -T_i]) + the spin drag torque.

    The drag torque on a rotor opposes its spin (d_i e3), so the body feels -d_i c_T T_i e3.
    """
    return (-y_i * T_i, x_i * T_i, -d_i * c_torque * T_i)


@njit(cache=True)
def commanded_speed(motor_cmd: float, omega_max: float) -> float:
    """Rotor speed set-point from a normalised command (saturated to 0..1), rad/s."""
    return omega_max * np.sqrt(min(1.0, max(0.0, motor_cmd)))


@njit(cache=True)
def motor_lag(omega_cmd: float, omega_i: float, tau: float) -> float:
    """Omega_dot of a first-order motor, rad/s^2."""
    return (omega_cmd - omega_i) / tau


@njit(cache=True)
def allocate(thrust: float, torque: np.ndarray, mix_inv: np.ndarray, rotor_max: float):
    """Rotor thrusts for collective thrust (N) and torques (N m), within 0..rotor_max.

    Priorities as PX4's multicopter mixer: roll and pitch first (scaled down only when their
    spread alone exceeds the rotors' range), then collective thrust (shifted to make room),
    then yaw (reduced to what is left). Returns (T (4,), saturated: bool).
    """
    T_rp = mix_inv[:, 1] * torque[0] + mix_inv[:, 2] * torque[1]
    T_yaw = mix_inv[:, 3] * torque[2]
    saturated = False
    spread = T_rp.max() - T_rp.min()
    if spread > rotor_max:
        T_rp = T_rp * (rotor_max / spread)
        saturated = True
    T = mix_inv[:, 0] * thrust + T_rp
    low, high = T.min(), T.max()
    if low < 0.0:
        T = T - low
        saturated = True
    elif high > rotor_max:
        T = T - (high - rotor_max)
        saturated = True
    # largest a in [0, 1] keeping T + a T_yaw inside [0, rotor_max]
    a = 1.0
    for i in range(4):
        if T_yaw[i] > 1e-12:
            a = min(a, (rotor_max - T[i]) / T_yaw[i])
        elif T_yaw[i] < -1e-12:
            a = min(a, -T[i] / T_yaw[i])
    a = max(0.0, a)
    if a < 1.0:
        saturated = True
    T = T + a * T_yaw
    for i in range(4):
        T[i] = min(rotor_max, max(0.0, T[i]))
    return T, saturated
