"""Vicon Tracker's "UDP Object Stream": encode and decode datagrams, and the room-frame pose.

Layout (little-endian; shared/reference/px4-mavlink.md "Pose input"; default port 51001):
    u32 FrameNumber, u8 ItemsInBlock, then per item:
    u8 ItemID (0 = object), u16 ItemDataSize (72), char[24] name,
    f64 TransX, TransY, TransZ [mm], f64 RotX, RotY, RotZ [rad] (Euler XYZ), room frame.

Rotation conventions, stated once:
    Euler XYZ is intrinsic x-y'-z'': R_obj_to_room = Rx(RotX) Ry(RotY) Rz(RotZ).
    The tracked object's axes follow the room's handedness convention (REP-103 style):
    NED room -> FRD body, ENU room -> FLU body, Y-up room -> (forward, up, right).
    With M = room -> NED (MocapFrame.rotation) and F = FRD -> object axes,
        p_ned = M p_room + origin_ned,     R_frd_to_ned = M R_obj_to_room F.
    Attitude is converted by composing rotations, never by swapping Euler angles
    (mavros #225, #523). Thesis chapter 7: VICON positions update the state x(t) in (2.1).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

from common.rotations import (
    euler_xyz_to_matrix,
    matrix_to_euler_xyz,
    matrix_to_quat,
    quat_to_matrix,
)
from common.world import MocapFrame
from protocol.errors import ProtocolError

ITEM_OBJECT = 0
OBJECT_DATA_SIZE = 72  # 24-byte name + 6 f64
NAME_LEN = 24
_HEADER = struct.Struct("<IB")
_ITEM_HEADER = struct.Struct("<BH")
_OBJECT = struct.Struct("<24s6d")

# F: FRD body vector -> the object's axes, per room convention (see the module docstring).
BODY_AXES: dict[str, np.ndarray] = {
    "NED": np.eye(3),
    "ENU": np.diag([1.0, -1.0, -1.0]),
    "YUP": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}


class ViconError(ProtocolError):
    """A datagram that is not a well-formed Vicon UDP Object Stream packet, or a bad object."""


@dataclass(frozen=True)
class ViconObject:
    """One tracked object, in the Tracker's room frame."""

    name: str
    trans_mm: np.ndarray  # (3,) mm
    rot_xyz_rad: np.ndarray  # (3,) rad, Euler XYZ (intrinsic)


@dataclass(frozen=True)
class ViconFrame:
    frame_number: int
    objects: tuple[ViconObject, ...] = field(default_factory=tuple)


def encode_frame(frame: ViconFrame) -> bytes:
    """One datagram holding every object of ``frame``."""
    if not 0 <= frame.frame_number <= 0xFFFFFFFF:
        raise ViconError(f"frame_number: expected 0..2**32-1, got {frame.frame_number}")
    if len(frame.objects) > 255:
        raise ViconError(f"objects: at most 255 per datagram, got {len(frame.objects)}")
    out = bytearray(_HEADER.pack(frame.frame_number, len(frame.objects)))
    for obj in frame.objects:
        name = obj.name.encode("ascii", errors="replace")
        if len(name) >= NAME_LEN:
            raise ViconError(f"object name {obj.name!r}: at most {NAME_LEN - 1} characters")
        values = [*np.asarray(obj.trans_mm, float), *np.asarray(obj.rot_xyz_rad, float)]
        if len(values) != 6:
            raise ViconError(f"object {obj.name!r}: trans_mm and rot_xyz_rad must be 3 each")
        out += _ITEM_HEADER.pack(ITEM_OBJECT, OBJECT_DATA_SIZE)
        out += _OBJECT.pack(name, *values)
    return bytes(out)


def decode_frame(data: bytes) -> ViconFrame:
    """Parse one datagram; items of other types are skipped by their declared size."""
    if len(data) < _HEADER.size:
        raise ViconError(f"datagram of {len(data)} bytes is shorter than the 5-byte header")
    frame_number, items = _HEADER.unpack_from(data, 0)
    off = _HEADER.size
    objects = []
    for i in range(items):
        if off + _ITEM_HEADER.size > len(data):
            raise ViconError(f"item {i}: header runs past the datagram end ({len(data)} bytes)")
        item_id, size = _ITEM_HEADER.unpack_from(data, off)
        off += _ITEM_HEADER.size
        if off + size > len(data):
            raise ViconError(f"item {i}: ItemDataSize {size} runs past the datagram end")
        if item_id == ITEM_OBJECT:
            if size < _OBJECT.size:
                raise ViconError(f"item {i}: object ItemDataSize {size}, "
                                 f"expected {OBJECT_DATA_SIZE}")
            raw_name, *vals = _OBJECT.unpack_from(data, off)
            name = raw_name.split(b"\x00", 1)[0].decode("ascii", errors="replace")
            objects.append(ViconObject(name, np.array(vals[:3]), np.array(vals[3:])))
        off += size
    return ViconFrame(frame_number, tuple(objects))


# -- pose <-> room frame ----------------------------------------------------------------------
def pose_to_object(name: str, pos_ned, q_wxyz, room: MocapFrame) -> ViconObject:
    """A vehicle pose (NED m, q body FRD -> NED) as the Tracker would report it."""
    m, f = room.rotation, BODY_AXES[room.axes]
    p_room_mm = room.ned_to_room(np.asarray(pos_ned, float)) * 1000.0
    r_obj_room = m.T @ quat_to_matrix(q_wxyz) @ f.T
    return ViconObject(name, p_room_mm, matrix_to_euler_xyz(r_obj_room))


def object_to_pose(obj: ViconObject, room: MocapFrame) -> tuple[np.ndarray, np.ndarray]:
    """(pos_ned [m], q_wxyz body FRD -> NED) of a tracked object."""
    m, f = room.rotation, BODY_AXES[room.axes]
    pos_ned = room.room_to_ned(np.asarray(obj.trans_mm, float) / 1000.0)
    r_frd_ned = m @ euler_xyz_to_matrix(obj.rot_xyz_rad) @ f
    return pos_ned, matrix_to_quat(r_frd_ned)
