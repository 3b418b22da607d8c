"""Rotations shared by the codecs and the guidance: quaternions [w, x, y, z] (body FRD to NED
unless said otherwise), rotation matrices (v_parent = R v_child) and Euler angles."""

from __future__ import annotations

import math

import numpy as np


def quat_to_matrix(q_wxyz) -> np.ndarray:
    """R(q) for [w, x, y, z] (normalised here): v_parent = R v_child."""
    w, x, y, z = (float(c) for c in q_wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """[w, x, y, z] with w >= 0 (Shepperd's method: stable for every rotation)."""
    r = np.asarray(r, float)
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def euler_xyz_to_matrix(rot_xyz) -> np.ndarray:
    """Rx(a) Ry(b) Rz(c) for (a, b, c) = rot_xyz [rad]."""
    a, b, c = (float(v) for v in rot_xyz)
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    cc, sc = math.cos(c), math.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz


def matrix_to_euler_xyz(r: np.ndarray) -> np.ndarray:
    """The inverse of ``euler_xyz_to_matrix``; b in [-pi/2, pi/2].

    c first, then a and b from N = R Rz(c)^T = Rx(a) Ry(b), whose entries are O(1): stable
    next to gimbal lock (b = +-pi/2), where c = 0 and a carries a +- c.
    """
    r = np.asarray(r, float)
    c = math.atan2(-r[0, 1], r[0, 0])
    cc, sc = math.cos(c), math.sin(c)
    n00 = r[0, 0] * cc - r[0, 1] * sc
    n11 = r[1, 0] * sc + r[1, 1] * cc
    n21 = r[2, 0] * sc + r[2, 1] * cc
    a = math.atan2(n21, n11)
    b = math.atan2(r[0, 2], n00)
    return np.array([a, b, c])


def euler_zyx(q_wxyz) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (ZYX, as ATTITUDE carries them) of a body FRD -> NED quaternion."""
    w, x, y, z = (float(v) for v in q_wxyz)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw
