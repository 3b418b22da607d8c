"""Vicon UDP Object Stream: byte layout, round trip, and the room-frame pose conversion."""

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.rotations import (
    euler_xyz_to_matrix,
    matrix_to_euler_xyz,
    matrix_to_quat,
    quat_to_matrix,
)
from common.world import MocapFrame
from protocol.vicon import (
    ViconError,
    ViconFrame,
    ViconObject,
    decode_frame,
    encode_frame,
    object_to_pose,
    pose_to_object,
)


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_hand_built_datagram_decodes():
    # u32 frame, u8 items, then per item u8 id, u16 size 72, char[24] name, 6 f64 (mm, rad).
    data = struct.pack("<IB", 4242, 2)
    data += struct.pack("<BH24s6d", 0, 72, b"quad", 1000.0, -2000.0, 500.0, 0.1, -0.2, 0.3)
    data += struct.pack("<BH24s6d", 0, 72, b"target", 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    frame = decode_frame(data)
    assert frame.frame_number == 4242 and [o.name for o in frame.objects] == ["quad", "target"]
    np.testing.assert_array_equal(frame.objects[0].trans_mm, [1000.0, -2000.0, 500.0])
    np.testing.assert_array_equal(frame.objects[0].rot_xyz_rad, [0.1, -0.2, 0.3])
    assert len(data) == 5 + 2 * (3 + 72)


def test_encode_matches_the_reference_layout_and_round_trips():
    obj = ViconObject("tacguide", np.array([1.5, -2.5, 3.5]), np.array([0.01, 0.02, -0.03]))
    data = encode_frame(ViconFrame(7, (obj,)))
    assert data[:5] == struct.pack("<IB", 7, 1)
    item_id, size = struct.unpack_from("<BH", data, 5)
    assert (item_id, size) == (0, 72) and len(data) == 5 + 3 + 72
    assert data[8:32].rstrip(b"\x00") == b"tacguide"
    back = decode_frame(data)
    np.testing.assert_array_equal(back.objects[0].trans_mm, obj.trans_mm)
    np.testing.assert_array_equal(back.objects[0].rot_xyz_rad, obj.rot_xyz_rad)


def test_malformed_datagrams_raise_vicon_error():
    good = encode_frame(ViconFrame(1, (ViconObject("a", np.zeros(3), np.zeros(3)),)))
    for bad in (b"", good[:4], good[:-1], struct.pack("<IB", 1, 1) + b"\x00\x10"):
        with pytest.raises(ViconError):
            decode_frame(bad)
    with pytest.raises(ViconError, match="name"):
        encode_frame(ViconFrame(1, (ViconObject("x" * 24, np.zeros(3), np.zeros(3)),)))


def test_unknown_items_are_skipped_by_their_size():
    data = struct.pack("<IB", 3, 2) + struct.pack("<BH", 9, 4) + b"abcd"
    data += struct.pack("<BH24s6d", 0, 72, b"quad", 1.0, 2.0, 3.0, 0.0, 0.0, 0.0)
    assert [o.name for o in decode_frame(data).objects] == ["quad"]


@settings(max_examples=100, deadline=None)
@given(st.tuples(st.floats(-3.0, 3.0), st.floats(-1.5, 1.5), st.floats(-3.0, 3.0)))
def test_euler_xyz_matrix_round_trip(angles):
    r = euler_xyz_to_matrix(angles)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(euler_xyz_to_matrix(matrix_to_euler_xyz(r)), r, atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(r)), r, atol=1e-9)


def test_enu_room_known_rotation():
    """A vehicle in an ENU room, yawed 30 deg and pitched 10 deg nose-up in NED/FRD terms."""
    room = MocapFrame(axes="ENU", origin_ned=np.array([6.0, 3.0, 0.0]))
    yaw, pitch = math.radians(30), math.radians(10)
    r_ned = rz(yaw) @ ry(pitch)  # ZYX: yaw then pitch (nose up is +pitch in FRD)
    p_ned = np.array([7.0, 1.0, -1.5])
    obj = pose_to_object("quad", p_ned, matrix_to_quat(r_ned), room)
    # Position: (x, y, z)_NED = (y, x, -z)_ENU about the room origin, in millimetres.
    np.testing.assert_allclose(obj.trans_mm, [(1.0 - 3.0) * 1e3, (7.0 - 6.0) * 1e3, 1.5e3])
    # Attitude: FLU body in ENU. Heading 30 deg east of north is 60 deg from east, counter-
    # clockwise from above; nose-up is a negative rotation about the left (y) axis.
    r_room = euler_xyz_to_matrix(obj.rot_xyz_rad)
    np.testing.assert_allclose(r_room, rz(math.radians(60)) @ ry(-pitch), atol=1e-12)
    fwd_enu = r_room @ [1, 0, 0]
    np.testing.assert_allclose(fwd_enu, [math.sin(yaw) * math.cos(pitch),
                                         math.cos(yaw) * math.cos(pitch), math.sin(pitch)],
                               atol=1e-12)
    p_back, q_back = object_to_pose(obj, room)
    np.testing.assert_allclose(p_back, p_ned, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q_back), r_ned, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["NED", "ENU", "YUP"]),
       st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1),
       st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_pose_round_trip_every_room(axes, q, p):
    room = MocapFrame(axes=axes, origin_ned=np.array([1.0, -2.0, 0.5]))
    q = np.asarray(q) / np.linalg.norm(q)
    p_back, q_back = object_to_pose(pose_to_object("x", p, q, room), room)
    np.testing.assert_allclose(p_back, p, atol=1e-9)
    np.testing.assert_allclose(quat_to_matrix(q_back), quat_to_matrix(q), atol=1e-9)


def test_ned_room_reports_frd_attitude_directly():
    room = MocapFrame()
    r = rz(0.4) @ ry(0.2)
    obj = pose_to_object("x", [1, 2, -3], matrix_to_quat(r), room)
    np.testing.assert_allclose(euler_xyz_to_matrix(obj.rot_xyz_rad), r, atol=1e-12)
    np.testing.assert_allclose(obj.trans_mm, [1000, 2000, -3000])


@pytest.mark.parametrize("b", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-7, -math.pi / 2 + 1e-9])
def test_euler_extraction_is_stable_at_gimbal_lock(b):
    r = euler_xyz_to_matrix([0.4, b, -0.3])
    np.testing.assert_allclose(euler_xyz_to_matrix(matrix_to_euler_xyz(r)), r, atol=1e-12)
