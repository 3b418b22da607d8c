"""Quaternion and Euler-angle helpers, compiled with numba so the physics kernels can call them.

Convention (stated once for the package in sitl/types.py): q = [w, x, y, z], unit norm,
body FRD -> NED, v_ned = R(q) v_frd. Euler angles are the thesis's 3-2-1 sequence (3.2):
R = R_z(psi) R_y(theta) R_x(phi), roll phi, pitch theta, yaw psi.

The physics integrates the quaternion, not the Euler angles, because (3.4)'s Gamma is
singular at theta = +-pi/2; Euler angles appear only at the boundary (tests, telemetry).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


@njit(cache=True)
def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


@njit(cache=True)
def quat_normalize(q: np.ndarray) -> np.ndarray:
    return q / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@njit(cache=True)
def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """R(q): rotation matrix body FRD -> NED (the R of (3.1)-(3.2))."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


@njit(cache=True)
def quat_from_rot(R: np.ndarray) -> np.ndarray:
    """Inverse of quat_to_rot (Shepperd's method, w >= 0)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    q = np.empty(4)
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    if q[0] < 0.0:
        q = -q
    return quat_normalize(q)


@njit(cache=True)
def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """q of the 3-2-1 rotation (3.2): R_z(yaw) R_y(pitch) R_x(roll)."""
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.array(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ]
    )


@njit(cache=True)
def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] of (3.2), rad; yaw and roll in (-pi, pi], pitch in [-pi/2, pi/2]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = min(1.0, max(-1.0, s))
    pitch = np.arcsin(s)
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


@njit(cache=True)
def yaw_from_quat(q: np.ndarray) -> float:
    return np.arctan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))


@njit(cache=True)
def wrap_pi(angle: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def quat_from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest rotation taking unit vector a onto unit vector b (any axis if opposite)."""
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    cross = np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
    if c < -1.0 + 1e-9:
        # opposite: rotate pi about any axis normal to a
        axis = np.array([0.0, -a[2], a[1]]) if abs(a[0]) < 0.9 else np.array([-a[2], 0.0, a[0]])
        axis = axis / np.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
        return np.array([0.0, axis[0], axis[1], axis[2]])
    q = np.array([1.0 + c, cross[0], cross[1], cross[2]])
    return quat_normalize(q)


@njit(cache=True)
def skew(v: np.ndarray) -> np.ndarray:
    """[v]x, so that skew(a) @ b = a x b (the thesis's a^x)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


# --- 3-vectors as tuples: no heap allocation inside the 1 kHz kernels ---
@njit(cache=True)
def vec(a: np.ndarray, i: int = 0):
    """The 3-vector a[i:i+3] as a tuple."""
    return (a[i], a[i + 1], a[i + 2])


@njit(cache=True)
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True)
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True)
def scale(s: float, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True)
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def matvec(M: np.ndarray, a):
    """M @ a for a (3, 3) array M."""
    return (
        M[0, 0] * a[0] + M[0, 1] * a[1] + M[0, 2] * a[2],
        M[1, 0] * a[0] + M[1, 1] * a[1] + M[1, 2] * a[2],
        M[2, 0] * a[0] + M[2, 1] * a[1] + M[2, 2] * a[2],
    )


@njit(cache=True)
def to_ned(q, v):
    """R(q) v: an FRD vector expressed in NED (q a 4-tuple or array)."""
    u = (q[1], q[2], q[3])
    t = scale(2.0, cross(u, v))
    return add(add(v, scale(q[0], t)), cross(u, t))


@njit(cache=True)
def to_frd(q, v):
    """R(q)^T v: an NED vector expressed in FRD."""
    u = (-q[1], -q[2], -q[3])
    t = scale(2.0, cross(u, v))
    return add(add(v, scale(q[0], t)), cross(u, t))
