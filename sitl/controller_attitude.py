"""The inner loops of the cascade: attitude -> body rates -> torques -> rotor thrusts (numba).

The thesis's inner loop (section 3.4, figure 3.2) tracks attitude and thrust; these are
the PX4 multicopter versions of it.

Attitude (PX4 AttitudeControl, "reduced attitude first"): the shortest rotation that tilts
the current thrust axis e_z onto the desired one, q_red, is applied at full gain; the
remaining rotation about the thrust axis (yaw) is scaled by yaw_weight, so a large yaw error
never costs tilt. With q_e = q^-1 (x) q_d, the rate set-point is
    omega_sp = K_att (.) 2 sign(q_e,w) q_e,xyz  +  R^T e3 yaw_rate_ff,   clipped to rate_max.
Rates: PI on the body-rate error, in angular acceleration, turned into torque with the
inertia and the gyroscopic feed-forward:
    tau = I (K_p (.) e + integral K_i e dt) + omega x I omega.
The integral freezes while the mixer saturates (anti-windup). PX4's D term on the measured
rate derivative is left out: the simulated gyro is noise-free and the motor lag dominates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sitl.attitude import (
    add,
    cross,
    matvec,
    quat_conj,
    quat_from_two_vectors,
    quat_mul,
    quat_normalize,
    to_frd,
    to_ned,
)
from sitl.rotors import allocate


@njit(cache=True)
def attitude_rates(
    q: np.ndarray,
    q_sp: np.ndarray,
    yaw_rate_ff: float,
    att_p: np.ndarray,
    yaw_weight: float,
    rate_max: np.ndarray,
) -> np.ndarray:
    """Body-rate set-point (FRD, rad/s) steering attitude q towards q_sp."""
    e_z = to_ned(q, (0.0, 0.0, 1.0))
    e_z_d = to_ned(q_sp, (0.0, 0.0, 1.0))
    tilt = quat_from_two_vectors(np.array(e_z), np.array(e_z_d))
    if abs(tilt[1]) > 1.0 - 1e-5 or abs(tilt[2]) > 1.0 - 1e-5:
        q_red = q_sp  # thrust axis exactly reversed: full attitude control
    else:
        q_red = quat_mul(tilt, q)
    q_mix = quat_mul(quat_conj(q_red), q_sp)  # what remains: a rotation about the thrust axis
    if q_mix[0] < 0.0:
        q_mix = -q_mix
    w_mix = min(1.0, max(-1.0, q_mix[0]))
    z_mix = min(1.0, max(-1.0, q_mix[3]))
    q_d = quat_normalize(
        quat_mul(
            q_red,
            np.array(
                [
                    np.cos(yaw_weight * np.arccos(w_mix)),
                    0.0,
                    0.0,
                    np.sin(yaw_weight * np.arcsin(z_mix)),
                ]
            ),
        )
    )
    q_e = quat_mul(quat_conj(q), q_d)
    sign = 1.0 if q_e[0] >= 0.0 else -1.0
    rate_sp = np.empty(3)
    yaw_axis_frd = to_frd(q, (0.0, 0.0, 1.0))
    for a in range(3):
        gain = att_p[a] / yaw_weight if (a == 2 and yaw_weight > 1e-4) else att_p[a]
        r = gain * 2.0 * sign * q_e[1 + a] + yaw_axis_frd[a] * yaw_rate_ff
        rate_sp[a] = min(rate_max[a], max(-rate_max[a], r))
    return rate_sp


@njit(cache=True)
def rates_to_motors(
    omega: np.ndarray,
    rate_sp: np.ndarray,
    thrust_N: float,
    integral: np.ndarray,
    rate_p: np.ndarray,
    rate_i: np.ndarray,
    integral_max: np.ndarray,
    inertia: np.ndarray,
    mix_inv: np.ndarray,
    rotor_max: float,
    dt: float,
    frozen: bool,
):
    """Rate PI -> torque -> rotor thrusts -> normalised motor commands (4,).

    Updates ``integral`` (angular acceleration, rad/s^2) in place. Returns
    (motor_cmd, torque (3,), saturated).
    """
    alpha = np.empty(3)
    for a in range(3):
        e = rate_sp[a] - omega[a]
        alpha[a] = rate_p[a] * e + integral[a]
        if not frozen:
            integral[a] = min(
                integral_max[a], max(-integral_max[a], integral[a] + rate_i[a] * e * dt)
            )
    w = (omega[0], omega[1], omega[2])
    torque = np.array(
        add(matvec(inertia, (alpha[0], alpha[1], alpha[2])), cross(w, matvec(inertia, w)))
    )
    T, saturated = allocate(thrust_N, torque, mix_inv, rotor_max)
    return T / rotor_max, torque, saturated
