"""ROS 2 ``geometry_msgs/msg/PoseStamped`` and ``nav_msgs/msg/Path`` in CDR (sans-I/O), as
zenoh-bridge-ros2dds carries them (encapsulation header included; protocol/cdr.py).

    PoseStamped = header (stamp: int32 sec, uint32 nanosec; frame_id: string),
                  pose (position: float64 x, y, z; orientation: float64 x, y, z, w)
    Path        = header, poses: sequence<PoseStamped>

``Pose`` here holds the position and the quaternion [w, x, y, z] (ours, common/rotations.py)
in ``frame_id``; the ROS order x, y, z, w is the wire's only. The daemon publishes in
``tacguide_ned`` (body FRD -> NED); RViz shows that frame given a static transform from its
fixed frame, which is the ROS side's choice, so no frame is converted here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.cdr import MAX_STRING, CdrReader, CdrWriter, stamp_parts
from protocol.errors import ProtocolError

POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
PATH_TYPE = "nav_msgs/msg/Path"
MAX_POSES = 100_000


class NavMessageError(ProtocolError):
    """A pose or path that does not encode or decode; the message says which field."""


@dataclass(frozen=True)
class Pose:
    """position (3,) m and quaternion [w, x, y, z] in ``frame_id``; stamp in s (ROS time)."""

    position: np.ndarray
    quaternion_wxyz: np.ndarray
    frame_id: str = "tacguide_ned"
    stamp: float = 0.0


def _frame(frame_id: str) -> str:
    if not frame_id or len(frame_id.encode("utf-8")) >= MAX_STRING:
        raise NavMessageError(f"frame_id: expected 1..{MAX_STRING - 1} bytes, got {frame_id!r}")
    return frame_id


def _vec(name: str, value, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(n)
    except (TypeError, ValueError):
        raise NavMessageError(f"{name}: expected {n} numbers, got {value!r}") from None
    if not np.all(np.isfinite(v)):
        raise NavMessageError(f"{name}: expected finite numbers, got {v.tolist()}")
    return v


def _write_header(w: CdrWriter, stamp: float, frame_id: str) -> None:
    sec, nsec = stamp_parts(stamp, NavMessageError)
    w.i32(sec)
    w.u32(nsec)
    w.string(_frame(frame_id))


def _write_pose_stamped(w: CdrWriter, pose: Pose) -> None:
    _write_header(w, pose.stamp, pose.frame_id)
    q = _vec("quaternion_wxyz", pose.quaternion_wxyz, 4)
    if np.linalg.norm(q) == 0:
        raise NavMessageError("quaternion_wxyz: the zero quaternion is not a rotation")
    w.f64(*_vec("position", pose.position, 3), q[1], q[2], q[3], q[0])


def encode_pose_stamped(pose: Pose) -> bytes:
    """A PoseStamped CDR sample (little endian, header included)."""
    w = CdrWriter()
    _write_pose_stamped(w, pose)
    return w.payload()


def encode_path(poses: list[Pose], frame_id: str = "tacguide_ned", stamp: float = 0.0) -> bytes:
    """A Path CDR sample of ``poses`` (each keeps its own header, as ROS does)."""
    if len(poses) > MAX_POSES:
        raise NavMessageError(f"path: {len(poses)} poses (at most {MAX_POSES})")
    w = CdrWriter()
    _write_header(w, stamp, frame_id)
    w.u32(len(poses))
    for pose in poses:
        _write_pose_stamped(w, pose)
    return w.payload()


def path_from_positions(positions, times, frame_id: str = "tacguide_ned") -> list[Pose]:
    """Poses of a plan's samples: positions (K, 3) m at ``times`` (K,) s, identity attitude."""
    p = np.asarray(positions, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or t.shape != (len(p),):
        raise NavMessageError(
            f"path: positions (K, 3) and times (K,), got {p.shape} and {t.shape}")
    one = np.array([1.0, 0.0, 0.0, 0.0])
    return [Pose(pi, one, frame_id, float(ti)) for pi, ti in zip(p, t, strict=True)]


def _read_pose_stamped(r: CdrReader, where: str) -> Pose:
    sec, nsec = r.i32(f"{where}header.stamp.sec"), r.u32(f"{where}header.stamp.nanosec")
    frame_id = r.string(f"{where}header.frame_id")
    x, y, z, qx, qy, qz, qw = r.f64(f"{where}pose", 7)
    return Pose(np.array([x, y, z]), np.array([qw, qx, qy, qz]), frame_id, sec + nsec * 1e-9)


def decode_pose_stamped(payload: bytes) -> Pose:
    r = CdrReader(bytes(payload), NavMessageError, "PoseStamped")
    pose = _read_pose_stamped(r, "")
    r.done()
    return pose


def decode_path(payload: bytes) -> tuple[str, float, list[Pose]]:
    """(frame_id, stamp, poses) of a Path CDR sample."""
    r = CdrReader(bytes(payload), NavMessageError, "Path")
    sec, nsec = r.i32("header.stamp.sec"), r.u32("header.stamp.nanosec")
    frame_id = r.string("header.frame_id")
    n = r.u32("poses length")
    if n > MAX_POSES:
        raise NavMessageError(f"Path: {n} poses (at most {MAX_POSES})")
    poses = [_read_pose_stamped(r, f"poses[{i}].") for i in range(n)]
    r.done()
    return frame_id, sec + nsec * 1e-9, poses
