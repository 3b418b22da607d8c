"""``tacguide publish-map``: send a world's obstacles as a point cloud over zenoh.

    tacguide publish-map --world lwall_cage --connect tcp/127.0.0.1:7447
                         [--key tacguide/map/points] [--format pointcloud2|xyz_f32]
                         [--spacing 0.05] [--rate HZ] [--count N]

The points are the boxes' surfaces sampled every ``--spacing`` m, in the world's NED frame
(PointCloud2 frame_id ``tacguide_ned``). ``pointcloud2``: a ROS 2 sensor_msgs/PointCloud2 CDR
sample as zenoh-bridge-ros2dds carries it (encoding application/cdr, schema the type);
``xyz_f32``: raw little-endian float32 xyz (encoding application/octet-stream;xyz_f32). Sends
``--count`` clouds at ``--rate`` Hz (default one), printing a line per cloud.
"""

from __future__ import annotations

import time


def register(sub) -> None:
    p = sub.add_parser(
        "publish-map",
        help="publish a world's obstacles as a point cloud over zenoh",
        description="Publish a world's obstacle surfaces (NED m) as a point cloud on a zenoh "
        "key, as a map source for the guidance daemon.",
    )
    p.add_argument("--world", default="lwall_cage", help="world JSON file or shipped world name")
    p.add_argument("--key", default="tacguide/map/points", help="zenoh key expression")
    p.add_argument("--format", choices=("pointcloud2", "xyz_f32"), default="pointcloud2")
    p.add_argument("--spacing", type=float, default=0.05, help="surface sample spacing, m")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to as a client (e.g. tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on as a peer instead",
    )
    p.add_argument("--rate", type=float, default=1.0, help="clouds per second, Hz")
    p.add_argument("--count", type=int, default=1, help="clouds to send")
    p.set_defaults(func=_run)


def world_points(world, spacing: float):
    """The world's box surfaces sampled every ``spacing`` m, NED (N, 3)."""
    import numpy as np

    from guidance.obstacle_map import sample_box_surface

    if not spacing > 0:
        raise ValueError(f"--spacing: expected > 0 m, got {spacing}")
    parts = [sample_box_surface(b.min, b.max, spacing) for b in world.obstacles]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def encode(points, fmt: str, stamp: float):
    """(payload bytes, zenoh encoding) of one cloud."""
    import zenoh

    from protocol.pointcloud import XYZ_F32_SCHEMA, encode_pointcloud2, encode_xyz_f32

    if fmt == "xyz_f32":
        return encode_xyz_f32(points), zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(
            XYZ_F32_SCHEMA
        )
    return (
        encode_pointcloud2(points, frame_id="tacguide_ned", stamp=stamp),
        zenoh.Encoding.APPLICATION_CDR.with_schema("sensor_msgs/msg/PointCloud2"),
    )


def _run(args) -> int:
    import zenoh

    from common.world import WorldError, load_world
    from service.errors import fail
    from service.zenoh_session import ZenohConfigError, session_config

    try:
        world = load_world(args.world)
        points = world_points(world, args.spacing)
        if args.count < 1 or not args.rate > 0:
            raise ValueError(f"--count >= 1 and --rate > 0 Hz, got {args.count} and {args.rate}")
        config = session_config(args.connect, args.listen)
    except (ValueError, WorldError, ZenohConfigError) as exc:
        return fail(str(exc))
    try:
        session = zenoh.open(config)
    except Exception as exc:  # zenoh's own error: nothing listens at --connect, say
        return fail(f"zenoh: cannot open the session ({exc})")
    with session:
        pub = session.declare_publisher(args.key)
        period, t0 = 1.0 / args.rate, time.monotonic()
        for k in range(args.count):
            payload, encoding = encode(points, args.format, time.time())
            pub.put(payload, encoding=encoding)
            print(
                f"publish-map: cloud {k + 1}/{args.count}: {len(points)} points, "
                f"{len(payload)} bytes ({args.format}) on {args.key}",
                flush=True,
            )
            if k + 1 < args.count:
                time.sleep(max(0.0, t0 + (k + 1) * period - time.monotonic()))
        pub.undeclare()
    return 0
