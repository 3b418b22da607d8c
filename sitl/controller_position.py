"""The outer loops of the cascade: position -> velocity -> acceleration -> thrust -> attitude.

The thesis's outer loop (section 3.4, figure 3.2) turns a position reference into the roll and
pitch that tilt the thrust; these are PX4's PositionControl steps, compiled with numba.

Symbols (NED; thrust normalised so that hover_thrust carries the weight)
    v_sp = K_pos (.) (r_sp - r) + v_ff                position P, per axis (NaN: not controlled)
    a_sp = K_vel (.) (v_sp - v) + integral + a_ff     velocity PI
    b_z  = normalise([-a_x, -a_y, g]), tilt-limited  body z (FRD down) the thrust needs
    thr  = b_z (a_z thr_hover / g - thr_hover) / b_z,z   collective, projected on b_z
    vertical priority: |thr_z| in [thrust_min, thrust_max]; horizontal gets what is left
    anti-windup: vertical integral frozen while saturated in the error's direction; horizontal
    by tracking (PX4's arw gain 2 / K_vel,xy on the acceleration that could not be produced)

Left out of PX4's version: the velocity D term (MPC_*_VEL_D_ACC, on a filtered
acceleration estimate) and the horizontal thrust margin MPC_THR_XY_MARG; the simulated
states are noise-free and the step response stays well damped without them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sitl.attitude import cross, quat_from_rot


@njit(cache=True)
def limit_tilt(body_z: np.ndarray, tilt_max: float) -> np.ndarray:
    """Rotate the unit vector body_z towards NED down until its angle from it is <= tilt_max."""
    if np.arccos(min(1.0, max(-1.0, body_z[2]))) <= tilt_max:
        return body_z
    xy = np.sqrt(body_z[0] ** 2 + body_z[1] ** 2)
    if xy < 1e-12:
        return np.array([0.0, 0.0, 1.0])
    s = np.sin(tilt_max) / xy
    return np.array([body_z[0] * s, body_z[1] * s, np.cos(tilt_max)])


@njit(cache=True)
def thrust_to_attitude(thr_ned: np.ndarray, yaw: float) -> np.ndarray:
    """q whose FRD z axis is along -thr_ned (thrust pushes along -z) with heading yaw."""
    norm = np.sqrt(thr_ned[0] ** 2 + thr_ned[1] ** 2 + thr_ned[2] ** 2)
    body_z = (
        (0.0, 0.0, 1.0)
        if norm < 1e-9
        else (-thr_ned[0] / norm, -thr_ned[1] / norm, -thr_ned[2] / norm)
    )
    body_x = cross((-np.sin(yaw), np.cos(yaw), 0.0), body_z)
    if body_z[2] < 0.0:  # upside down: keep the heading's sense
        body_x = (-body_x[0], -body_x[1], -body_x[2])
    nx = np.sqrt(body_x[0] ** 2 + body_x[1] ** 2 + body_x[2] ** 2)
    if nx < 1e-9:  # thrust horizontal: no heading information
        body_x, nx = (0.0, 0.0, 1.0), 1.0
    body_x = (body_x[0] / nx, body_x[1] / nx, body_x[2] / nx)
    body_y = cross(body_z, body_x)
    R = np.empty((3, 3))
    for i in range(3):
        R[i, 0], R[i, 1], R[i, 2] = body_x[i], body_y[i], body_z[i]
    return quat_from_rot(R)


@njit(cache=True)
def position_velocity_control(
    pos,
    vel,
    pos_sp,
    vel_ff,
    acc_ff,
    pos_p,
    vel_p,
    vel_i,
    vel_int,
    tilt_max,
    vel_xy_max,
    vel_up_max,
    vel_down_max,
    thrust_min,
    thrust_max,
    hover,
    g,
    dt,
):
    """One run of the position and velocity loops. Updates vel_int in place.

    NaN in pos_sp / vel_ff / acc_ff marks an axis as not controlled at that level. An axis
    with nothing at all gets v_sp = 0. Returns (v_sp (3,), a_sp (3,), thr (3,) normalised NED).
    """
    vel_sp = np.empty(3)
    for a in range(3):
        has_pos, has_vel, has_acc = (
            np.isfinite(pos_sp[a]),
            np.isfinite(vel_ff[a]),
            np.isfinite(acc_ff[a]),
        )
        ff = vel_ff[a] if has_vel else 0.0
        if has_pos:
            vel_sp[a] = pos_p[a] * (pos_sp[a] - pos[a]) + ff
        elif has_vel:
            vel_sp[a] = ff
        elif has_acc:
            vel_sp[a] = np.nan  # acceleration only: velocity is free
        else:
            vel_sp[a] = 0.0  # nothing given: brake and hold
    speed_xy = np.sqrt(
        (vel_sp[0] if np.isfinite(vel_sp[0]) else 0.0) ** 2
        + (vel_sp[1] if np.isfinite(vel_sp[1]) else 0.0) ** 2
    )
    if speed_xy > vel_xy_max:
        vel_sp[0] *= vel_xy_max / speed_xy
        vel_sp[1] *= vel_xy_max / speed_xy
    if np.isfinite(vel_sp[2]):
        vel_sp[2] = min(vel_down_max, max(-vel_up_max, vel_sp[2]))
    vel_err = np.zeros(3)
    acc_sp = np.zeros(3)
    for a in range(3):
        if np.isfinite(vel_sp[a]):
            vel_err[a] = vel_sp[a] - vel[a]
            acc_sp[a] = vel_p[a] * vel_err[a] + vel_int[a]
        if np.isfinite(acc_ff[a]):
            acc_sp[a] += acc_ff[a]
    # acceleration -> thrust vector
    norm = np.sqrt(acc_sp[0] ** 2 + acc_sp[1] ** 2 + g * g)
    body_z = limit_tilt(np.array([-acc_sp[0] / norm, -acc_sp[1] / norm, g / norm]), tilt_max)
    collective = min((acc_sp[2] * hover / g - hover) / body_z[2], -thrust_min)
    thr = body_z * collective
    thr[2] = min(-thrust_min, max(-thrust_max, thr[2]))
    thr_xy_max = np.sqrt(max(thrust_max**2 - thr[2] ** 2, 0.0))
    thr_xy = np.sqrt(thr[0] ** 2 + thr[1] ** 2)
    if thr_xy > thr_xy_max:
        thr[0] *= thr_xy_max / thr_xy
        thr[1] *= thr_xy_max / thr_xy
    # anti-windup
    if (thr[2] >= -thrust_min and vel_err[2] >= 0.0) or (
        thr[2] <= -thrust_max and vel_err[2] <= 0.0
    ):
        vel_err[2] = 0.0
    acc_prod_x, acc_prod_y = thr[0] * g / hover, thr[1] * g / hover
    if acc_sp[0] ** 2 + acc_sp[1] ** 2 > acc_prod_x**2 + acc_prod_y**2:
        arw = 2.0 / vel_p[0]
        if np.isfinite(vel_sp[0]):
            vel_err[0] -= arw * (acc_sp[0] - acc_prod_x)
        if np.isfinite(vel_sp[1]):
            vel_err[1] -= arw * (acc_sp[1] - acc_prod_y)
    for a in range(3):
        vel_int[a] += vel_i[a] * vel_err[a] * dt
    vel_int[2] = min(g, max(-g, vel_int[2]))
    return vel_sp, acc_sp, thr
