"""PoseStamped and Path in CDR against rosbags (an independent serialiser and deserialiser)."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from common.rotations import euler_xyz_to_matrix, matrix_to_quat
from protocol.ros2_nav import (
    PATH_TYPE,
    POSE_STAMPED_TYPE,
    NavMessageError,
    Pose,
    decode_path,
    decode_pose_stamped,
    encode_path,
    encode_pose_stamped,
    path_from_positions,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
RNG = np.random.default_rng(3)


def random_pose(frame="tacguide_ned", stamp=12.25) -> Pose:
    q = matrix_to_quat(euler_xyz_to_matrix(RNG.uniform(-3, 3, 3)))
    return Pose(RNG.normal(scale=4, size=3), q, frame, stamp)


def assert_same(msg, pose: Pose):
    p, o = msg.pose.position, msg.pose.orientation
    np.testing.assert_array_equal([p.x, p.y, p.z], pose.position)
    np.testing.assert_array_equal([o.w, o.x, o.y, o.z], pose.quaternion_wxyz)
    assert msg.header.frame_id == pose.frame_id
    assert msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 == pytest.approx(pose.stamp)


@pytest.mark.parametrize("frame", ["tacguide_ned", "a", "map_frame_with_odd_len"])
def test_pose_stamped_reads_in_rosbags_and_back(frame):
    pose = random_pose(frame)
    raw = encode_pose_stamped(pose)
    assert raw[:4] == b"\x00\x01\x00\x00"
    assert_same(TS.deserialize_cdr(raw, POSE_STAMPED_TYPE), pose)
    back = decode_pose_stamped(raw)
    np.testing.assert_array_equal(back.position, pose.position)
    np.testing.assert_array_equal(back.quaternion_wxyz, pose.quaternion_wxyz)
    # and rosbags' own bytes, both byte orders, decode to the same pose
    msg = TS.deserialize_cdr(raw, POSE_STAMPED_TYPE)
    for little in (True, False):
        theirs = decode_pose_stamped(bytes(TS.serialize_cdr(msg, POSE_STAMPED_TYPE,
                                                            little_endian=little)))  # fmt: skip
        np.testing.assert_array_equal(theirs.position, pose.position)
    assert bytes(TS.serialize_cdr(msg, POSE_STAMPED_TYPE)) == raw


def test_path_is_byte_for_byte_rosbags():
    poses = [random_pose(f"f{i}" * (i + 1), stamp=i * 0.05) for i in range(7)]
    raw = encode_path(poses, frame_id="tacguide_ned", stamp=3.5)
    msg = TS.deserialize_cdr(raw, PATH_TYPE)
    assert msg.header.frame_id == "tacguide_ned" and len(msg.poses) == 7
    for m, p in zip(msg.poses, poses, strict=True):
        assert_same(m, p)
    assert bytes(TS.serialize_cdr(msg, PATH_TYPE)) == raw
    frame, stamp, back = decode_path(bytes(TS.serialize_cdr(msg, PATH_TYPE, little_endian=False)))
    assert frame == "tacguide_ned" and stamp == 3.5
    np.testing.assert_array_equal([b.position for b in back], [p.position for p in poses])
    empty = TS.deserialize_cdr(encode_path([]), PATH_TYPE)
    assert empty.poses == []


def test_plan_samples_become_a_path():
    t = np.linspace(0, 2, 5)
    p = np.column_stack([t, 2 * t, -np.ones(5)])
    msg = TS.deserialize_cdr(encode_path(path_from_positions(p, t)), PATH_TYPE)
    np.testing.assert_array_equal([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                                   for m in msg.poses], p)  # fmt: skip


def test_bad_poses_and_payloads_are_named():
    good = random_pose()
    with pytest.raises(NavMessageError, match="position: expected finite"):
        encode_pose_stamped(Pose([np.nan, 0, 0], good.quaternion_wxyz))
    with pytest.raises(NavMessageError, match="zero quaternion"):
        encode_pose_stamped(Pose([0, 0, 0], [0, 0, 0, 0]))
    with pytest.raises(NavMessageError, match="frame_id"):
        encode_pose_stamped(Pose([0, 0, 0], [1, 0, 0, 0], frame_id=""))
    with pytest.raises(NavMessageError, match="stamp"):
        encode_pose_stamped(Pose([0, 0, 0], [1, 0, 0, 0], stamp=-1.0))
    raw = encode_pose_stamped(good)
    for cut in range(len(raw)):
        with pytest.raises(NavMessageError):
            decode_pose_stamped(raw[:cut])
    with pytest.raises(NavMessageError, match="after the sample's end"):
        decode_pose_stamped(raw + b"\x00" * 8)
    with pytest.raises(NavMessageError, match="at most"):
        decode_path(encode_path([])[:-4] + (10**9).to_bytes(4, "little"))
