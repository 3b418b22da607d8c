"""Obstacle point clouds on the wire (sans-I/O): ROS 2 ``sensor_msgs/msg/PointCloud2`` as CDR,
the way zenoh-bridge-ros2dds carries it, and a raw little-endian float32 xyz schema.

PointCloud2 (shared/reference/zenoh-ros2-systemd.md): the payload is the CDR sample with its
4-byte encapsulation header (``00 01 00 00``: CDR little endian; ``00 00``: big endian).
Fields in order: header (stamp: int32 sec, uint32 nanosec; frame_id: string), height, width,
fields[] (name: string, offset: uint32, datatype: uint8, count: uint32), is_bigendian (bool),
point_step, row_step (uint32), data (sequence<uint8>), is_dense (bool). Primitives align to
their size counted from the byte after the header; a string is a uint32 length including its
NUL, then the bytes. Points are read from the x, y, z fields (FLOAT32 or FLOAT64, count 1)
at ``offset + row * row_step + col * point_step`` of ``data``, in the byte order that
``is_bigendian`` says; non-finite points (an unorganised cloud's holes) are dropped.

Raw xyz (zenoh encoding ``application/octet-stream;xyz_f32``): N x 3 float32, little endian,
no header.

Coordinates come out as sent, in the message's frame (``frame_id``); turning a ROS ENU/FLU
frame into our NED is the caller's, once, at the boundary. Every malformed payload raises
``PointCloudError`` naming what is wrong and where; nothing else escapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.cdr import MAX_STRING, CdrReader, CdrWriter, stamp_parts
from protocol.errors import ProtocolError

XYZ_F32_SCHEMA = "xyz_f32"

# sensor_msgs/msg/PointField datatypes
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
_SIZE = {INT8: 1, UINT8: 1, INT16: 2, UINT16: 2, INT32: 4, UINT32: 4, FLOAT32: 4, FLOAT64: 8}
_FLOAT = {FLOAT32: "f4", FLOAT64: "f8"}


class PointCloudError(ProtocolError):
    """A payload that is not a point cloud this codec reads; the message says why and where."""


@dataclass(frozen=True)
class PointField:
    name: str
    offset: int
    datatype: int
    count: int = 1


@dataclass(frozen=True)
class PointCloud:
    """Points (N, 3) float64 in ``frame_id``; ``stamp`` in seconds (ROS time).

    ``holes``: points dropped for a NaN or infinite coordinate; ``is_dense``: the sender said
    there would be none (PointCloud2's flag; a raw xyz_f32 cloud has no holes by definition).
    """

    points: np.ndarray
    frame_id: str = ""
    stamp: float = 0.0
    holes: int = 0
    is_dense: bool = True


def decode_pointcloud2(payload: bytes, max_points: int | None = None) -> PointCloud:
    """A PointCloud2 CDR sample (with its encapsulation header) -> PointCloud.

    ``max_points``: a cloud of more points (height x width) is refused before its data is read.
    """
    r = CdrReader(bytes(payload), PointCloudError, "PointCloud2")
    sec, nsec = r.i32("header.stamp.sec"), r.u32("header.stamp.nanosec")
    frame_id = r.string("header.frame_id")
    height, width = r.u32("height"), r.u32("width")
    if max_points is not None and height * width > max_points:
        raise PointCloudError(
            f"PointCloud2: {height} x {width} points exceed the limit of {max_points}"
        )
    n_fields = r.u32("fields length")
    if n_fields > 256:
        raise PointCloudError(f"PointCloud2: {n_fields} fields (at most 256)")
    fields = {}
    for i in range(n_fields):
        name = r.string(f"fields[{i}].name")
        offset = r.u32(f"fields[{i}].offset")
        datatype = r.u8(f"fields[{i}].datatype")
        count = r.u32(f"fields[{i}].count")
        fields[name] = PointField(name, offset, datatype, count)
    big_data = r.u8("is_bigendian") != 0
    point_step, row_step = r.u32("point_step"), r.u32("row_step")
    n_data = r.u32("data length")
    blob = r.take_bytes(n_data, "data")
    is_dense = r.u8("is_dense") != 0
    raw = _points(blob, fields, height, width, point_step, row_step, big_data)
    points = _finite(raw)
    return PointCloud(points=points, frame_id=frame_id, stamp=sec + nsec * 1e-9,
                      holes=len(raw) - len(points), is_dense=is_dense)


def _points(blob, fields, height, width, point_step, row_step, big) -> np.ndarray:
    layout = []
    for axis in "xyz":
        f = fields.get(axis)
        if f is None:
            raise PointCloudError(
                f"PointCloud2: no field {axis!r} (fields: {', '.join(fields) or 'none'})"
            )
        if f.datatype not in _FLOAT or f.count != 1:
            raise PointCloudError(
                f"PointCloud2: field {axis!r} has datatype {f.datatype} count {f.count}; "
                "expected FLOAT32 (7) or FLOAT64 (8), count 1"
            )
        if f.offset + _SIZE[f.datatype] > point_step:
            raise PointCloudError(
                f"PointCloud2: field {axis!r} at offset {f.offset} does not fit in a "
                f"point_step of {point_step} bytes"
            )
        layout.append((f.offset, ">" if big else "<", _FLOAT[f.datatype]))
    n = height * width
    if n == 0:
        return np.zeros((0, 3))
    if width * point_step > row_step:
        raise PointCloudError(
            f"PointCloud2: row_step {row_step} is shorter than width {width} x point_step "
            f"{point_step}"
        )
    need = (height - 1) * row_step + width * point_step
    if len(blob) < need:
        raise PointCloudError(
            f"PointCloud2: data has {len(blob)} bytes; {height} x {width} points of "
            f"{point_step} bytes (rows of {row_step}) need {need}"
        )
    spans = sorted(
        (off, off + int(kind[1]), axis) for (off, _, kind), axis in zip(layout, "xyz", strict=True)
    )
    for (_, end, a), (start, _, b) in zip(spans, spans[1:], strict=False):
        if start < end:
            raise PointCloudError(f"PointCloud2: fields {a!r} and {b!r} overlap")
    dtype = np.dtype(
        {
            "names": list("xyz"),
            "formats": [order + kind for _, order, kind in layout],
            "offsets": [off for off, _, _ in layout],
            "itemsize": point_step,
        }
    )
    if height == 1 or row_step == width * point_step:
        rec = np.frombuffer(blob, dtype, count=n)
    else:  # organised, rows padded: one view a row
        rec = np.concatenate(
            [np.frombuffer(blob, dtype, count=width, offset=r * row_step) for r in range(height)]
        )
    return np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(np.float64)


def _finite(pts: np.ndarray) -> np.ndarray:
    """The rows of ``pts`` without a NaN or infinity (no copy when there are none)."""
    bad = ~np.isfinite(pts)
    if not bad.any():
        return pts
    return pts[~(bad[:, 0] | bad[:, 1] | bad[:, 2])]


def encode_pointcloud2(points, frame_id: str = "map", stamp: float = 0.0) -> bytes:
    """Points (N, 3) -> an unorganised PointCloud2 CDR sample (x, y, z FLOAT32, little
    endian, height 1, is_dense when every point is finite)."""
    pts = _as_points(points).astype("<f4")
    if not frame_id or len(frame_id.encode("utf-8")) >= MAX_STRING:
        raise PointCloudError(f"frame_id: expected 1..{MAX_STRING - 1} bytes, got {frame_id!r}")
    sec, nsec = stamp_parts(stamp, PointCloudError)
    w = CdrWriter()
    w.i32(sec)
    w.u32(nsec)
    w.string(frame_id)
    w.u32(1)
    w.u32(len(pts))
    w.u32(3)
    for i, axis in enumerate("xyz"):
        w.string(axis)
        w.u32(4 * i)
        w.u8(FLOAT32)
        w.u32(1)
    w.u8(0)  # little-endian point data
    w.u32(12)
    w.u32(12 * len(pts))
    w.u32(12 * len(pts))
    w.raw(pts.tobytes())
    w.u8(1 if np.all(np.isfinite(pts)) else 0)
    return w.payload()


def _as_points(points) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise PointCloudError("points: expected an (N, 3) array of numbers") from None
    if pts.size == 0:
        return np.zeros((0, 3))
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PointCloudError(f"points: expected shape (N, 3), got {pts.shape}")
    return pts


def encode_xyz_f32(points) -> bytes:
    """Points (N, 3) -> N x 3 little-endian float32 (the raw ``xyz_f32`` schema)."""
    return _as_points(points).astype("<f4").tobytes()


def decode_xyz_f32(payload: bytes) -> np.ndarray:
    """The raw ``xyz_f32`` schema -> points (N, 3) float64, non-finite points dropped."""
    data = bytes(payload)
    if len(data) % 12:
        raise PointCloudError(
            f"xyz_f32: payload of {len(data)} bytes is not a whole number of 12-byte points"
        )
    return _finite(np.frombuffer(data, "<f4").reshape(-1, 3).astype(np.float64))
