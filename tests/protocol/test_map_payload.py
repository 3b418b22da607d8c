"""Map payloads: the kind from the zenoh encoding or the configuration, size and finiteness
checks, and the rmw_zenoh key form (matched by zenoh's own key-expression intersection)."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from protocol.map_payload import (
    MapPayloadError,
    PayloadKind,
    decode_map_payload,
    parse_rmw_zenoh_key,
    payload_kind,
    rmw_zenoh_key,
)
from protocol.pointcloud import encode_pointcloud2, encode_xyz_f32

P2, XYZ = PayloadKind.POINTCLOUD2, PayloadKind.XYZ_F32
HASH = "RIHS01_" + "ab" * 32


@pytest.mark.parametrize("encoding, configured, kind", [
    ("application/cdr", XYZ, P2),
    ("application/cdr;sensor_msgs/msg/PointCloud2", XYZ, P2),
    ("application/octet-stream;xyz_f32", P2, XYZ),
    ("zenoh/bytes", XYZ, XYZ),
    ("zenoh/bytes", P2, P2),
    (None, XYZ, XYZ),
    ("", P2, P2),
])  # fmt: skip
def test_the_kind_comes_from_the_encoding_else_the_configuration(encoding, configured, kind):
    assert payload_kind(encoding, configured) is kind


@pytest.mark.parametrize("encoding", ["application/json", "application/cdr;nav_msgs/msg/Path",
                                      "application/octet-stream", "text/plain;xyz_f32"])
def test_other_encodings_are_refused(encoding):
    with pytest.raises(MapPayloadError, match="is not a map payload"):
        payload_kind(encoding, P2)


def test_limits_and_finiteness():
    pts = np.random.default_rng(1).normal(size=(50, 3))
    cloud = decode_map_payload(encode_pointcloud2(pts, frame_id="map"), P2, 50)
    np.testing.assert_allclose(cloud.points, pts.astype(np.float32))
    assert cloud.frame_id == "map"
    raw = decode_map_payload(encode_xyz_f32(pts), XYZ, 50, frame_id="lidar")
    assert raw.frame_id == "lidar" and len(raw.points) == 50
    with pytest.raises(MapPayloadError, match="exceed the limit of 49"):
        decode_map_payload(encode_pointcloud2(pts), P2, 49)
    with pytest.raises(MapPayloadError, match="exceed the limit of 49"):
        decode_map_payload(encode_xyz_f32(pts), XYZ, 49)
    bad = pts.copy()
    bad[3, 2] = np.inf
    with pytest.raises(MapPayloadError, match="1 points with a NaN or infinite"):
        decode_map_payload(encode_xyz_f32(bad), XYZ, 50)
    with pytest.raises(MapPayloadError, match="PointCloud2: payload of 3 bytes"):
        decode_map_payload(b"abc", P2, 50)


def test_holes_of_a_cloud_that_says_it_has_them_are_dropped():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    pts = np.random.default_rng(2).normal(size=(10, 3))
    pts[4] = np.nan
    dense = encode_pointcloud2(pts)  # our encoder says is_dense = False: a hole is there
    cloud = decode_map_payload(dense, P2, 10)
    assert cloud.holes == 1 and len(cloud.points) == 9
    msg = ts.deserialize_cdr(dense, "sensor_msgs/msg/PointCloud2")
    msg.is_dense = True  # a sender that claims no holes but sends one is refused
    lying = bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
    with pytest.raises(MapPayloadError, match="has no holes"):
        decode_map_payload(lying, P2, 10)


def test_rmw_zenoh_keys():
    zenoh = pytest.importorskip("zenoh")
    sub = rmw_zenoh_key("/map/points", domain=3)
    assert sub == "3/map/points/sensor_msgs::msg::dds_::PointCloud2_/*"
    key = f"3/map/points/sensor_msgs::msg::dds_::PointCloud2_/{HASH}"
    assert zenoh.KeyExpr(sub).intersects(zenoh.KeyExpr(key))
    other = f"3/map/points/sensor_msgs::msg::dds_::Image_/{HASH}"
    assert not zenoh.KeyExpr(sub).intersects(zenoh.KeyExpr(other))
    assert parse_rmw_zenoh_key(key) == (3, "/map/points", "sensor_msgs/msg/PointCloud2", HASH)
    with pytest.raises(MapPayloadError, match="expected <domain>"):
        parse_rmw_zenoh_key("map/points")
    with pytest.raises(MapPayloadError, match="pkg/msg/Type"):
        rmw_zenoh_key("/map", "PointCloud2")
