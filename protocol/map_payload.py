"""Which map payload a zenoh sample carries, and its decoding into a checked cloud (sans-I/O).

    payload_kind(encoding, configured)   the kind from the sample's zenoh encoding where the
                                         publisher set one, else the subscription's ``configured``
    decode_map_payload(payload, kind, max_points, frame_id)
                                         -> PointCloud, or MapPayloadError naming the problem
    rmw_zenoh_key(topic, type_name, domain) / parse_rmw_zenoh_key(key)
                                         the key form of rmw_zenoh, the hash matched by ``*``

Encodings (zenoh's strings): ``application/cdr`` with no schema or the schema
``sensor_msgs/msg/PointCloud2`` is a PointCloud2 CDR sample; ``application/octet-stream;xyz_f32``
is raw xyz (protocol/pointcloud.py documents both). ``zenoh/bytes`` (zenoh's default, what
zenoh-bridge-ros2dds leaves) or no encoding means "not said": the configured kind. Any other
encoding is refused rather than guessed.

Payload checks: more than ``max_points`` points is refused before the points are read; a
non-finite coordinate is allowed only as a hole of a PointCloud2 that says it is not dense
(ROS's convention for an organised cloud's missing returns: dropped and counted); in a dense
cloud or a raw xyz_f32 payload (which has no holes) it is refused. A raw payload carries no
frame: it takes the subscription's ``frame_id``.

rmw_zenoh keys: ``<domain>/<topic without its leading />/<type with :: and dds_>/<type hash>``,
e.g. ``0/map/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_<64 hex>``; the topic keeps its
slashes, so a subscription uses ``rmw_zenoh_key`` (hash ``*``) and ``parse_rmw_zenoh_key`` reads
a sample's key back from the right.
"""

from __future__ import annotations

from enum import Enum

from protocol.errors import ProtocolError
from protocol.pointcloud import (
    XYZ_F32_SCHEMA,
    PointCloud,
    PointCloudError,
    decode_pointcloud2,
    decode_xyz_f32,
)

POINTCLOUD2_TYPE = "sensor_msgs/msg/PointCloud2"
UNSET_ENCODINGS = ("", "zenoh/bytes")


class MapPayloadError(ProtocolError):
    """A map sample refused: wrong encoding, malformed, too large or non-finite."""


class PayloadKind(Enum):
    POINTCLOUD2 = "pointcloud2"
    XYZ_F32 = "xyz_f32"

    @classmethod
    def parse(cls, text: str, where: str = "format") -> PayloadKind:
        try:
            return cls(text)
        except ValueError:
            raise MapPayloadError(
                f"{where}: {text!r} is not a map format; expected one of "
                f"{[k.value for k in cls]}"
            ) from None


def payload_kind(encoding: str | None, configured: PayloadKind) -> PayloadKind:
    """The kind a sample's zenoh ``encoding`` (its string form) names, else ``configured``."""
    text = (encoding or "").strip()
    if text in UNSET_ENCODINGS:
        return configured
    mime, _, schema = text.partition(";")
    if mime == "application/cdr" and schema in ("", POINTCLOUD2_TYPE):
        return PayloadKind.POINTCLOUD2
    if mime == "application/octet-stream" and schema == XYZ_F32_SCHEMA:
        return PayloadKind.XYZ_F32
    raise MapPayloadError(
        f"encoding {text!r} is not a map payload (expected application/cdr[;{POINTCLOUD2_TYPE}]"
        f" or application/octet-stream;{XYZ_F32_SCHEMA})"
    )


def decode_map_payload(
    payload: bytes, kind: PayloadKind, max_points: int, frame_id: str = "tacguide_ned"
) -> PointCloud:
    """One map sample -> a cloud with finite points only (see the module docstring)."""
    try:
        if kind is PayloadKind.POINTCLOUD2:
            cloud = decode_pointcloud2(payload, max_points=max_points)
        else:
            n = len(payload) // 12
            if n > max_points:
                raise PointCloudError(f"xyz_f32: {n} points exceed the limit of {max_points}")
            points = decode_xyz_f32(payload)
            cloud = PointCloud(points, frame_id=frame_id, holes=n - len(points), is_dense=True)
    except PointCloudError as exc:
        raise MapPayloadError(str(exc)) from None
    if cloud.holes and cloud.is_dense:
        raise MapPayloadError(
            f"{kind.value}: {cloud.holes} points with a NaN or infinite coordinate in a cloud "
            "that has no holes"
        )
    return cloud


def rmw_zenoh_key(topic: str, type_name: str = POINTCLOUD2_TYPE, domain: int = 0) -> str:
    """The key expression an rmw_zenoh publisher of ``topic`` matches (any type hash)."""
    name = topic.strip("/")
    parts = type_name.split("/")
    if not name or len(parts) != 3 or not all(parts):
        raise MapPayloadError(
            f"rmw_zenoh: topic {topic!r} and type {type_name!r} (expected pkg/msg/Type)"
        )
    if not isinstance(domain, int) or not 0 <= domain <= 232:
        raise MapPayloadError(f"rmw_zenoh: domain {domain!r} (expected 0..232)")
    return f"{domain}/{name}/{parts[0]}::{parts[1]}::dds_::{parts[2]}_/*"


def parse_rmw_zenoh_key(key: str) -> tuple[int, str, str, str]:
    """(domain, topic with its leading /, pkg/msg/Type, hash) of an rmw_zenoh data key."""
    chunks = str(key).split("/")
    if len(chunks) < 4 or not chunks[0].isdigit():
        raise MapPayloadError(f"rmw_zenoh key {key!r}: expected <domain>/<topic>/<type>/<hash>")
    pkg, _, rest = chunks[-2].partition("::")
    sub, _, dds_type = rest.partition("::dds_::")
    if not (pkg and sub and dds_type.endswith("_")):
        raise MapPayloadError(
            f"rmw_zenoh key {key!r}: type {chunks[-2]!r} is not pkg::msg::dds_::Type_"
        )
    topic = "/" + "/".join(chunks[1:-2])
    return int(chunks[0]), topic, f"{pkg}/{sub}/{dds_type[:-1]}", chunks[-1]
