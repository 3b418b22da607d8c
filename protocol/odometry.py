"""The vehicle's pose from MAVLink ODOMETRY (331), sans-I/O.

Spec (shared/reference/px4-mavlink.md "Pose input"): frame_id LOCAL_NED (1) or LOCAL_FRD (20)
for the position and attitude; child_frame_id BODY_FRD (12) for the velocity and rates (PX4's
choice), or LOCAL_NED / LOCAL_FRD for a velocity in the local frame; q = [w, x, y, z], body FRD
to the local frame; NaN in the first element of a covariance means unknown. ENU/FLU frames are
refused here: a source that sends them is converted where it is read, once, not guessed at.
A quaternion is accepted within 1 % of unit norm and normalised.

Failures are ``OdometryError`` naming the field; nothing else escapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as M

from common.rotations import quat_to_matrix
from protocol.errors import ProtocolError

LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD)
QUAT_TOLERANCE = 0.01


class OdometryError(ProtocolError):
    """An ODOMETRY message this codec refuses; the message says which field and why."""


@dataclass(frozen=True)
class Odometry:
    """time_s: the sender's clock (time_usec); pos_ned m; q_wxyz body FRD -> NED; vel_ned and
    vel_frd m/s (the same velocity in both frames); omega_frd rad/s (all NaN: not measured,
    as an external-vision source sends it); quality 0..100 (-1:
    failed, as MAVLink says)."""

    time_s: float
    pos_ned: np.ndarray
    q_wxyz: np.ndarray
    vel_ned: np.ndarray
    vel_frd: np.ndarray
    omega_frd: np.ndarray
    quality: int
    estimator_type: int


def _finite(name: str, values) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise OdometryError(f"ODOMETRY: {name} has NaN or infinite values: {a.tolist()}")
    return a


def decode_odometry(msg) -> Odometry:
    """A pymavlink ODOMETRY message -> Odometry."""
    if msg.get_type() != "ODOMETRY":
        raise OdometryError(f"expected an ODOMETRY message, got {msg.get_type()}")
    if msg.frame_id not in LOCAL_FRAMES:
        raise OdometryError(
            f"ODOMETRY: frame_id {msg.frame_id} unsupported (LOCAL_NED 1 or LOCAL_FRD 20)"
        )
    child = msg.child_frame_id
    if child not in (M.MAV_FRAME_BODY_FRD, *LOCAL_FRAMES):
        raise OdometryError(
            f"ODOMETRY: child_frame_id {child} unsupported (BODY_FRD 12, or LOCAL_NED 1 / "
            "LOCAL_FRD 20 for a velocity in the local frame)"
        )
    pos = _finite("position (x, y, z)", [msg.x, msg.y, msg.z])
    q = _finite("q", msg.q)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUAT_TOLERANCE:
        raise OdometryError(f"ODOMETRY: q has norm {norm:.4f}, expected 1 (within 1 %)")
    q = q / norm
    if q[0] < 0:
        q = -q
    vel = _finite("velocity (vx, vy, vz)", [msg.vx, msg.vy, msg.vz])
    omega = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], float)
    if np.any(np.isinf(omega)) or (np.any(np.isnan(omega)) and not np.all(np.isnan(omega))):
        raise OdometryError("ODOMETRY: rates (rollspeed, pitchspeed, yawspeed) must be finite, "
                            f"or all NaN for unknown: {omega.tolist()}")
    r = quat_to_matrix(q)
    if child == M.MAV_FRAME_BODY_FRD:
        vel_frd, vel_ned = vel, r @ vel
    else:
        vel_ned, vel_frd = vel, r.T @ vel
    return Odometry(
        time_s=float(msg.time_usec) * 1e-6,
        pos_ned=pos,
        q_wxyz=q,
        vel_ned=vel_ned,
        vel_frd=vel_frd,
        omega_frd=omega,
        quality=int(getattr(msg, "quality", 0)),
        estimator_type=int(getattr(msg, "estimator_type", 0)),
    )
