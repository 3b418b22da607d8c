"""``tacguide publish-map``: send obstacles as a point cloud over zenoh.

    tacguide publish-map (--world NAME | --file CLOUD.npy|.ply|.pcd) --connect tcp/127.0.0.1:7447
                         [--vehicle NAME] [--replace | --add] [--key KEY]
                         [--format pointcloud2|xyz_f32] [--frame FRAME_ID] [--transform SPEC]
                         [--spacing 0.05] [--rate HZ] [--count N (0: until interrupted)]

Points: a world's boxes' surfaces sampled every ``--spacing`` m (NED), or a point-cloud file
(protocol/cloud_files.py: .npy, .ply ascii/binary, .pcd ascii/binary), taken as given.
``--transform`` (``enu``, ``flu``, ``ned`` or a JSON ``{"rotation": [w, x, y, z] | "enu" ...,
"translation": [x, y, z]}``, guidance/map_frames.py) is applied to them before sending:
p_sent = R p + t. ``--frame`` is the PointCloud2 frame_id (default ``tacguide_ned``, the world's
NED frame; the daemon needs a transform configured for any other); raw xyz_f32 carries no frame
(the subscription's configuration gives it). The key defaults to the daemon's
``tacguide/<vehicle>/map/replace`` (a full map: ``--replace``) or ``.../map/add`` (a scan to
accumulate: ``--add``). ``pointcloud2``: a ROS 2 sensor_msgs/PointCloud2 CDR sample as
zenoh-bridge-ros2dds carries it (encoding application/cdr, schema the type); ``xyz_f32``: raw
little-endian float32 xyz (encoding application/octet-stream;xyz_f32). A file it cannot read
gets one line naming the problem and exit status 2.
"""

from __future__ import annotations

import time
from pathlib import Path

DEFAULT_VEHICLE = "default"


def register(sub) -> None:
    p = sub.add_parser(
        "publish-map",
        help="publish obstacles (a world or a point-cloud file) as a point cloud over zenoh",
        description="Publish a world's obstacle surfaces (NED m) or a point-cloud file as a "
        "point cloud on a zenoh key, as a map source for the guidance daemon.",
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--world", default=None, help="world JSON file or shipped world name "
                     "(default lwall_cage)")
    src.add_argument("--file", default=None, help="point-cloud file: .npy, .ply or .pcd")
    p.add_argument("--vehicle", default=DEFAULT_VEHICLE, help="the daemon's vehicle name")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--replace", dest="mode", action="store_const", const="replace",
                      help="a full map that replaces the last one (the default)")
    mode.add_argument("--add", dest="mode", action="store_const", const="add",
                      help="points to add to the map (a scan)")
    p.set_defaults(mode="replace")
    p.add_argument("--key", default=None, help="zenoh key expression "
                   "(default tacguide/<vehicle>/map/<replace|add>)")
    p.add_argument("--format", choices=("pointcloud2", "xyz_f32"), default="pointcloud2")
    p.add_argument("--frame", default="tacguide_ned", help="PointCloud2 frame_id")
    p.add_argument("--transform", default=None, metavar="SPEC",
                   help='applied to the points first: enu, flu, ned or JSON {"rotation": ..., '
                   '"translation": [x, y, z]}')
    p.add_argument("--spacing", type=float, default=0.05, help="surface sample spacing, m")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to as a client (e.g. tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on as a peer instead")
    p.add_argument("--rate", type=float, default=1.0, help="clouds per second, Hz")
    p.add_argument("--count", type=int, default=1, help="clouds to send (0: until interrupted)")
    p.set_defaults(func=_run)


def world_points(world, spacing: float):
    """The world's box surfaces sampled every ``spacing`` m, NED (N, 3)."""
    import numpy as np

    from guidance.obstacle_map import sample_box_surface

    if not spacing > 0:
        raise ValueError(f"--spacing: expected > 0 m, got {spacing}")
    parts = [sample_box_surface(b.min, b.max, spacing) for b in world.obstacles]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def file_points(path: str):
    """The points of a point-cloud file (rows with a non-finite coordinate dropped)."""
    from protocol.cloud_files import CloudFileError, read_cloud

    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise CloudFileError(f"{path}: cannot read it ({exc.strerror})") from None
    try:
        return read_cloud(data, p.suffix)[0]
    except CloudFileError as exc:
        raise CloudFileError(f"{path}: {exc}") from None


def transform(spec: str | None):
    """The FrameTransform of ``--transform`` (None: none)."""
    import json

    from guidance.map_frames import FrameTransform

    if spec is None:
        return None
    text = spec.strip()
    if text.startswith("{"):
        try:
            text = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--transform: not JSON ({exc})") from None
    return FrameTransform.parse(text, "--transform")


def encode(points, fmt: str, stamp: float, frame_id: str = "tacguide_ned"):
    """(payload bytes, zenoh encoding) of one cloud."""
    import zenoh

    from protocol.pointcloud import XYZ_F32_SCHEMA, encode_pointcloud2, encode_xyz_f32

    if fmt == "xyz_f32":
        return encode_xyz_f32(points), zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(
            XYZ_F32_SCHEMA
        )
    return (
        encode_pointcloud2(points, frame_id=frame_id, stamp=stamp),
        zenoh.Encoding.APPLICATION_CDR.with_schema("sensor_msgs/msg/PointCloud2"),
    )


def _points(args):
    from common.world import load_world

    if args.file is not None:
        points = file_points(args.file)
    else:
        points = world_points(load_world(args.world or "lwall_cage"), args.spacing)
    tf = transform(args.transform)
    return points if tf is None else tf.apply(points)


def _run(args) -> int:
    import zenoh

    from common.world import WorldError
    from protocol.pointcloud import PointCloudError
    from service.errors import fail
    from service.zenoh_session import ZenohConfigError, session_config

    try:
        points = _points(args)
        if args.count < 0 or not args.rate > 0:
            raise ValueError(f"--count >= 0 and --rate > 0 Hz, got {args.count} and {args.rate}")
        key = args.key or f"tacguide/{args.vehicle}/map/{args.mode}"
        encode(points[:1], args.format, 0.0, args.frame)  # a bad --frame fails here
        config = session_config(args.connect, args.listen)
    except (ValueError, WorldError, ZenohConfigError, PointCloudError) as exc:
        return fail(str(exc))
    try:
        session = zenoh.open(config)
    except Exception as exc:  # zenoh's own error: nothing listens at --connect, say
        return fail(f"zenoh: cannot open the session ({exc})")
    count = args.count or None
    with session:
        pub = session.declare_publisher(key)
        period, t0, k = 1.0 / args.rate, time.monotonic(), 0
        while count is None or k < count:
            payload, encoding = encode(points, args.format, time.time(), args.frame)
            pub.put(payload, encoding=encoding)
            k += 1
            total = "" if count is None else f"/{count}"
            print(f"publish-map: cloud {k}{total}: {len(points)} points, {len(payload)} bytes "
                  f"({args.format}) on {key}", flush=True)
            if count is None or k < count:
                time.sleep(max(0.0, t0 + k * period - time.monotonic()))
        pub.undeclare()
    return 0
