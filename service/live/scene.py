"""Foxglove messages (its own protobuf schemas) from our geometry: pure functions, no I/O.

Frames (one ``FrameTransforms`` tree):
    world       z up, x north, y west: what Foxglove's 3D panel draws upright
    ned         our world frame (NED metres), ``world`` rotated 180 deg about x
    base_link   the vehicle's body (FRD), child of ``ned`` at the pose

    obstacles(world, t)        SceneUpdate: one cube per world box, the bounds as edges
    point_cloud(points, t)     PointCloud of the map's points (x, y, z float32, frame ned)
    pose_in_frame(p, q, t)     PoseInFrame (frame ned); q is [w, x, y, z] body FRD -> NED
    transforms(p, q, t)        FrameTransforms world -> ned -> base_link
    line(id, pts, colour, t)   SceneUpdate with one line strip (the plan, the MPC prediction)
    corridor(A, b, p, t)       SceneUpdate: the polytope {A x <= b} as its edges and a faint
                               hull mesh; ``polytope_edges`` finds the edges
"""

from __future__ import annotations

import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    PointCloud,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

WORLD, NED, BODY = "world", "ned", "base_link"
NED_IN_WORLD = Quaternion(x=1.0, y=0.0, z=0.0, w=0.0)  # 180 deg about x: z down -> z up
ACTIVE_TOL = 1e-5  # m: a vertex lies on a plane (vertices are rounded to 1e-6 m)
GREY, BLUE, ORANGE, GREEN = (0.55, 0.55, 0.6, 0.85), (0.1, 0.4, 1.0, 1.0), \
    (1.0, 0.55, 0.0, 1.0), (0.1, 0.8, 0.3, 1.0)  # fmt: skip


def stamp(t_ns: int) -> Timestamp:
    return Timestamp(int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000))


def _colour(rgba) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(p, q_wxyz=(1.0, 0.0, 0.0, 0.0)) -> Pose:
    return Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                orientation=Quaternion(w=float(q_wxyz[0]), x=float(q_wxyz[1]),
                                       y=float(q_wxyz[2]), z=float(q_wxyz[3])))


def _points(pts) -> list[Point3]:
    return [Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in np.asarray(pts, float)]


def box_edges(lo, hi) -> np.ndarray:
    """(24, 3) the 12 edges of the box [lo, hi] as point pairs (a line list)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[(hi if i >> k & 1 else lo)[k] for k in range(3)] for i in range(8)])
    pairs = [(i, i | 1 << k) for i in range(8) for k in range(3) if not i >> k & 1]
    return corners[np.array(pairs).ravel()]


def obstacles(world, t_ns: int) -> SceneUpdate:
    cubes = [CubePrimitive(pose=_pose((b.min + b.max) / 2.0), color=_colour(GREY),
                           size=Vector3(x=float(s[0]), y=float(s[1]), z=float(s[2])))
             for b in world.obstacles for s in [b.max - b.min]]
    bounds = LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.02,
                           points=_points(box_edges(world.bounds.min, world.bounds.max)),
                           color=_colour((0.3, 0.3, 0.3, 1.0)), pose=_pose((0, 0, 0)))
    return SceneUpdate(entities=[
        SceneEntity(timestamp=stamp(t_ns), frame_id=NED, id="obstacles", cubes=cubes),
        SceneEntity(timestamp=stamp(t_ns), frame_id=NED, id="bounds", lines=[bounds])])


def point_cloud(points: np.ndarray, t_ns: int) -> PointCloud:
    f32 = PackedElementFieldNumericType.Float32
    fields = [PackedElementField(name=n, offset=4 * i, type=f32) for i, n in enumerate("xyz")]
    data = np.ascontiguousarray(np.asarray(points).reshape(-1, 3), dtype="<f4").tobytes()
    return PointCloud(timestamp=stamp(t_ns), frame_id=NED, pose=_pose((0, 0, 0)),
                      point_stride=12, fields=fields, data=data)


def pose_in_frame(p, q_wxyz, t_ns: int) -> PoseInFrame:
    return PoseInFrame(timestamp=stamp(t_ns), frame_id=NED, pose=_pose(p, q_wxyz))


def yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])


def transforms(p, q_wxyz, t_ns: int) -> FrameTransforms:
    ts = stamp(t_ns)
    root = FrameTransform(timestamp=ts, parent_frame_id=WORLD, child_frame_id=NED,
                          translation=Vector3(x=0.0, y=0.0, z=0.0), rotation=NED_IN_WORLD)
    vehicle = FrameTransform(timestamp=ts, parent_frame_id=NED, child_frame_id=BODY,
                             translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                             rotation=Quaternion(w=float(q_wxyz[0]), x=float(q_wxyz[1]),
                                                 y=float(q_wxyz[2]), z=float(q_wxyz[3])))
    return FrameTransforms(transforms=[root, vehicle])


def line(entity_id: str, pts: np.ndarray, rgba, t_ns: int, thickness: float = 0.04) -> SceneUpdate:
    strip = LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=thickness,
                          points=_points(pts), color=_colour(rgba), pose=_pose((0, 0, 0)))
    return SceneUpdate(entities=[SceneEntity(timestamp=stamp(t_ns), frame_id=NED, id=entity_id,
                                             lines=[strip])])


def polytope_edges(A: np.ndarray, b: np.ndarray, interior: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (V, 3), edges (E, 2) and hull triangles (F, 3) of the bounded {A x <= b}
    (unit rows). Repeated planes and repeated vertices (where more than three planes meet) are
    merged first; then two vertices span an edge exactly when they share two planes (two
    distinct planes through one point of a polytope with an interior are never parallel)."""
    planes = np.unique(np.round(np.column_stack([A, b]), 9), axis=0)
    A, b = planes[:, :3], planes[:, 3]
    try:
        raw = HalfspaceIntersection(np.column_stack([A, -b]), np.asarray(interior, float))
    except (QhullError, ValueError):
        return np.zeros((0, 3)), np.zeros((0, 2), int), np.zeros((0, 3), int)
    v = np.unique(np.round(raw.intersections, 6), axis=0)
    active = (np.abs(v @ A.T - b) < ACTIVE_TOL).astype(np.int32)
    edges = np.argwhere(np.triu(active @ active.T, 1) >= 2)
    try:
        tris = ConvexHull(v).simplices
    except (QhullError, ValueError):
        tris = np.zeros((0, 3), int)
    return v, edges.reshape(-1, 2), tris


def corridor(A: np.ndarray, b: np.ndarray, interior: np.ndarray, t_ns: int) -> SceneUpdate:
    v, edges, tris = polytope_edges(A, b, interior)
    lines = LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.02,
                          points=_points(v[edges.ravel()]), color=_colour(GREEN),
                          pose=_pose((0, 0, 0)))
    mesh = TriangleListPrimitive(points=_points(v[tris.ravel()]),
                                 color=_colour((0.1, 0.8, 0.3, 0.12)), pose=_pose((0, 0, 0)))
    return SceneUpdate(entities=[SceneEntity(timestamp=stamp(t_ns), frame_id=NED, id="corridor",
                                             lines=[lines], triangles=[mesh])])
