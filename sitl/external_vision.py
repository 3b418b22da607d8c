"""External-vision ODOMETRY a companion sends the vehicle (mocap forwarded to the autopilot):
checked as PX4 would route it to EKF2, and counted (the SITL does not fuse it).

Spec (shared/reference/px4-external-vision.md; PX4 mavlink_receiver handle_message_odometry):
    frame_id        LOCAL_FRD (20, PX4 1.14+) or LOCAL_NED (1); others are not published
    child_frame_id  BODY_FRD (12), or a local frame for a velocity in it
    estimator_type  UNKNOWN 0, NAIVE 1, VISION 2, VIO 3 -> vehicle_visual_odometry (EKF2 fuses
                    it); MOCAP 6 -> vehicle_mocap_odometry, which EKF2 does not read
    x, y, z         finite [m]; q [w, x, y, z] finite and unit (within 1 %)
    velocity, rates NaN allowed (unknown, as PX4 takes it); infinite refused
``check(msg)`` -> None (fused) or (field, text): the field keys the refusal counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as M

FRAMES = (M.MAV_FRAME_LOCAL_FRD, M.MAV_FRAME_LOCAL_NED)
CHILD_FRAMES = (M.MAV_FRAME_BODY_FRD, *FRAMES)
FUSED_ESTIMATORS = (M.MAV_ESTIMATOR_TYPE_UNKNOWN, M.MAV_ESTIMATOR_TYPE_NAIVE,
                    M.MAV_ESTIMATOR_TYPE_VISION, M.MAV_ESTIMATOR_TYPE_VIO)
QUAT_TOLERANCE = 0.01


@dataclass
class VisionCounts:
    """What arrived: ``valid`` ODOMETRY EKF2 would fuse, ``refused`` by field, and when the
    last valid one came [s, vehicle clock]."""

    valid: int = 0
    refused: dict[str, int] = field(default_factory=dict)
    last_valid: float = -math.inf

    @property
    def refused_total(self) -> int:
        return sum(self.refused.values())


def check(msg) -> tuple[str, str] | None:
    """None when EKF2 would take this ODOMETRY as external vision, else (field, why)."""
    if msg.frame_id not in FRAMES:
        return "frame_id", (f"frame_id {msg.frame_id}: PX4 takes external vision in LOCAL_FRD "
                            "(20) or LOCAL_NED (1)")
    if msg.child_frame_id not in CHILD_FRAMES:
        return "child_frame_id", f"child_frame_id {msg.child_frame_id}: expected BODY_FRD (12)"
    if msg.estimator_type not in FUSED_ESTIMATORS:
        hint = " (PX4 routes MOCAP to vehicle_mocap_odometry, which EKF2 does not fuse)" \
            if msg.estimator_type == M.MAV_ESTIMATOR_TYPE_MOCAP else ""
        return "estimator_type", (f"estimator_type {msg.estimator_type}{hint}: send VISION (2) "
                                  "or VIO (3)")
    if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z)):
        return "position", "position has NaN or infinite values"
    q = msg.q
    if not all(math.isfinite(v) for v in q) or \
            abs(math.sqrt(sum(v * v for v in q)) - 1.0) > QUAT_TOLERANCE:
        return "q", "q is not a unit quaternion [w, x, y, z]"
    rest = (msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
    if any(math.isinf(v) for v in rest):
        return "velocity", "velocity or rates infinite (NaN means unknown)"
    return None
