"""PointCloud2 CDR and raw xyz_f32 clouds, decoded against rosbags (an independent CDR
implementation) and refused, with a reason, whenever they are malformed."""

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from protocol.pointcloud import (
    FLOAT32,
    FLOAT64,
    INT32,
    PointCloudError,
    decode_pointcloud2,
    decode_xyz_f32,
    encode_pointcloud2,
    encode_xyz_f32,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
TYPE = "sensor_msgs/msg/PointCloud2"
PF, HEADER, TIME = (TS.types[k] for k in ("sensor_msgs/msg/PointField", "std_msgs/msg/Header",
                                          "builtin_interfaces/msg/Time"))  # fmt: skip
RNG = np.random.default_rng(7)


def ros_cloud(fields, records: np.ndarray, height=1, row_pad=0, big_data=False,
              little_endian=True, frame_id="lidar", stamp=(12, 500_000_000)) -> bytes:  # fmt: skip
    """A PointCloud2 serialised by rosbags: ``records`` a structured array (height * width)."""
    point_step = records.dtype.itemsize
    width = len(records) // height
    rows = records.tobytes()
    data = b"".join(
        rows[r * width * point_step : (r + 1) * width * point_step] + b"\xaa" * row_pad
        for r in range(height)
    )
    msg = TS.types[TYPE](
        header=HEADER(stamp=TIME(sec=stamp[0], nanosec=stamp[1]), frame_id=frame_id),
        height=height,
        width=width,
        fields=[PF(name=n, offset=o, datatype=d, count=c) for n, o, d, c in fields],
        is_bigendian=big_data,
        point_step=point_step,
        row_step=width * point_step + row_pad,
        data=np.frombuffer(data, np.uint8),
        is_dense=True,
    )
    return bytes(TS.serialize_cdr(msg, TYPE, little_endian=little_endian))


def xyz_records(n, order="<", kind="f4", extra=()):
    """Structured points: x, y, z (dtype ``order kind``) then ``extra`` (name, dtype) fields."""
    dt = np.dtype([(a, order + kind) for a in "xyz"] + list(extra))
    rec = np.zeros(n, dt)
    pts = RNG.normal(scale=5.0, size=(n, 3))
    for i, a in enumerate("xyz"):
        rec[a] = pts[:, i]
    return rec, np.column_stack([rec[a] for a in "xyz"]).astype(np.float64)


def fields_of(rec, datatype):
    return [(a, rec.dtype.fields[a][1], datatype, 1) for a in "xyz"]


def test_our_encoding_round_trips_and_rosbags_reads_it():
    pts = RNG.normal(size=(1000, 3))
    raw = encode_pointcloud2(pts, frame_id="map", stamp=42.25)
    cloud = decode_pointcloud2(raw)
    np.testing.assert_array_equal(cloud.points, pts.astype(np.float32).astype(np.float64))
    assert (cloud.frame_id, cloud.stamp) == ("map", 42.25)
    msg = TS.deserialize_cdr(raw, TYPE)  # an independent decoder
    assert (msg.height, msg.width, msg.point_step, msg.header.frame_id) == (1, 1000, 12, "map")
    assert [(f.name, f.offset, f.datatype) for f in msg.fields] == [
        ("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32)]  # fmt: skip
    np.testing.assert_array_equal(msg.data.view("<f4").reshape(-1, 3), pts.astype(np.float32))
    assert decode_pointcloud2(encode_pointcloud2(np.zeros((0, 3)))).points.shape == (0, 3)


@pytest.mark.parametrize(
    ("kind", "datatype", "order", "big_data"),
    [("f4", FLOAT32, "<", False), ("f8", FLOAT64, "<", False), ("f4", FLOAT32, ">", True)],
)
@pytest.mark.parametrize("little_endian", [True, False])
def test_rosbags_clouds_decode_whatever_the_layout(kind, datatype, order, big_data, little_endian):
    """Padding and extra fields (intensity, ring), float64, big-endian point data, a
    big-endian CDR stream, an organised cloud with padded rows."""
    rec, pts = xyz_records(120, order, kind, extra=[("intensity", order + "f4"), ("ring", "u2"),
                                                   ("pad", "V6")])  # fmt: skip
    fields = fields_of(rec, datatype) + [("intensity", rec.dtype.fields["intensity"][1],
                                          FLOAT32, 1)]  # fmt: skip
    for height, row_pad in ((1, 0), (4, 5)):
        raw = ros_cloud(fields, rec, height=height, row_pad=row_pad, big_data=big_data,
                        little_endian=little_endian)  # fmt: skip
        cloud = decode_pointcloud2(raw)
        np.testing.assert_array_equal(cloud.points, pts)
        assert cloud.frame_id == "lidar" and cloud.stamp == pytest.approx(12.5)


def test_fields_in_any_order_and_holes_dropped():
    dt = np.dtype([("z", "<f4"), ("pad", "V4"), ("y", "<f4"), ("x", "<f4")])
    rec = np.zeros(5, dt)
    rec["x"], rec["y"], rec["z"] = [1, 2, np.nan, 4, 5], [6, 7, 8, np.inf, 10], [0, 1, 2, 3, 4]
    fields = [(a, dt.fields[a][1], FLOAT32, 1) for a in "xyz"]
    cloud = decode_pointcloud2(ros_cloud(fields, rec))
    np.testing.assert_array_equal(cloud.points, [[1, 6, 0], [2, 7, 1], [5, 10, 4]])


def test_xyz_f32_round_trip_and_holes():
    pts = RNG.normal(size=(50, 3))
    pts[3, 1] = np.nan
    got = decode_xyz_f32(encode_xyz_f32(pts))
    np.testing.assert_array_equal(got, np.delete(pts, 3, axis=0).astype(np.float32))
    assert decode_xyz_f32(b"").shape == (0, 3)
    with pytest.raises(PointCloudError, match="not a whole number of 12-byte points"):
        decode_xyz_f32(b"\x00" * 13)


def _malformed():
    rec, _ = xyz_records(10)
    good = fields_of(rec, FLOAT32)
    yield "no CDR header", b"\x00\x01"
    yield "is not plain CDR", b"\x00\x03\x00\x00" + b"\x00" * 40
    yield "no field 'z'", ros_cloud(good[:2], rec)
    yield "expected FLOAT32 \\(7\\) or FLOAT64", ros_cloud(
        [good[0], ("y", 4, INT32, 1), good[2]], rec)  # fmt: skip
    yield "count 2", ros_cloud([good[0], ("y", 4, FLOAT32, 2), good[2]], rec)
    yield "does not fit in a point_step", ros_cloud([good[0], good[1], ("z", 10, FLOAT32, 1)], rec)
    yield "'x' and 'y' overlap", ros_cloud([good[0], ("y", 2, FLOAT32, 1), good[2]], rec)
    raw = bytearray(encode_pointcloud2(np.ones((10, 3))))
    header_len = 4 + 8 + 4 + 4  # encapsulation, stamp, frame_id length, "map\0"
    short_rows = raw.copy()
    # height, width, fields length, 3 fields of 20 bytes, is_bigendian (+3 pad), point_step
    row_step_at = header_len + 8 + 4 + 3 * 20 + 1 + 3 + 4
    short_rows[row_step_at : row_step_at + 4] = (60).to_bytes(4, "little")
    yield "row_step 60 is shorter than width 10", bytes(short_rows)
    yield "ends inside|runs past the payload end", bytes(raw[:-20])
    no_nul = raw.copy()
    no_nul[header_len - 1] = ord("x")
    yield "not NUL-terminated", bytes(no_nul)
    huge = raw.copy()
    huge[12:16] = (10**6).to_bytes(4, "little")
    yield "header.frame_id length 1000000", bytes(huge)


@pytest.mark.parametrize(("reason", "raw"), list(_malformed()))
def test_malformed_clouds_are_refused_with_the_reason(reason, raw):
    with pytest.raises(PointCloudError, match=reason):
        decode_pointcloud2(raw)


def test_every_truncation_is_refused():
    rec, _ = xyz_records(8, extra=[("intensity", "<f4")])
    raw = ros_cloud(fields_of(rec, FLOAT32), rec)
    for n in range(len(raw)):
        with pytest.raises(PointCloudError):
            decode_pointcloud2(raw[:n])


def rosbags_points(raw: bytes) -> tuple[np.ndarray, str]:
    """The x, y, z of every finite point as rosbags parses ``raw``: point by point with struct.

    The reference for accepted payloads; only the rules our decoder states (x, y, z FLOAT32 or
    FLOAT64 at ``offset + row * row_step + col * point_step``, holes dropped) are applied here.
    """
    msg = TS.deserialize_cdr(raw, TYPE)
    data = bytes(msg.data)
    order = ">" if msg.is_bigendian else "<"
    fields = {f.name: f for f in msg.fields}
    code = {FLOAT32: "f", FLOAT64: "d"}
    out = []
    for row in range(msg.height):
        for col in range(msg.width):
            base = row * msg.row_step + col * msg.point_step
            p = [struct.unpack_from(order + code[fields[a].datatype], data,
                                    base + fields[a].offset)[0] for a in "xyz"]  # fmt: skip
            if all(np.isfinite(p)):
                out.append(p)
    return np.array(out, dtype=np.float64).reshape(-1, 3), msg.header.frame_id


def check_against_rosbags(raw: bytes) -> None:
    """Refused with a PointCloudError, or decoded to what rosbags reads."""
    try:
        cloud = decode_pointcloud2(raw)
    except PointCloudError:
        return
    points, frame_id = rosbags_points(raw)
    np.testing.assert_array_equal(cloud.points, points)
    assert cloud.frame_id == frame_id


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.sampled_from([b"\x00\x01\x00\x00", b"\x00\x00\x00\x00"]))
def test_random_payloads_raise_only_point_cloud_errors(tail, head):
    check_against_rosbags(head + tail)


VALID = ros_cloud(fields_of(xyz_records(6, extra=[("intensity", "<f4")])[0], FLOAT32),
                  xyz_records(6, extra=[("intensity", "<f4")])[0], height=2, row_pad=3)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(4, len(VALID) - 1), st.integers(0, 255)), max_size=4))
def test_corrupted_clouds_are_refused_or_read_as_rosbags_reads_them(edits):
    """A valid cloud with a few bytes overwritten (counts, offsets, datatypes, point data):
    many still parse, and then every point must be the one rosbags finds."""
    raw = bytearray(VALID)
    for i, v in edits:
        raw[i] = v
    check_against_rosbags(bytes(raw))


def test_encoder_names_bad_input():
    with pytest.raises(PointCloudError, match=r"points: expected shape \(N, 3\)"):
        encode_pointcloud2(np.zeros((4, 2)))
    with pytest.raises(PointCloudError, match="frame_id"):
        encode_pointcloud2(np.zeros((1, 3)), frame_id="")
    with pytest.raises(PointCloudError, match="stamp"):
        encode_pointcloud2(np.zeros((1, 3)), stamp=float("nan"))
    with pytest.raises(PointCloudError, match="points: expected an"):
        encode_xyz_f32([["a", "b", "c"]])
