"""Collisions between the vehicle (a sphere of collision_radius about A) and a world's boxes.

The test is the one of common.world.World.collides (distance from the centre to each
box <= radius; outside the bounds shrunk by the radius when the room is walled), compiled
so it can run inside every 1 ms physics step. The floor is not a wall here: the ground
contact (sitl/environment.py) owns it, so a vehicle resting on the floor of a walled room
does not count as colliding.

Response: obstacles are solid. The centre is pushed back to the radius along the
outward normal of the nearest face (or the direction to the nearest point) and the
velocity component into the obstacle is removed (an inelastic hit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

NO_HIT = -1


@dataclass
class CollisionLog:
    """What the vehicle hit: count of distinct hits (rising edges), last obstacle, when."""

    count: int = 0
    last_obstacle: str | None = None
    last_time: float | None = None  # s
    last_pos_ned: np.ndarray | None = None  # m
    in_contact: bool = False


@dataclass(frozen=True, eq=False)
class ObstacleSet:
    """A world's obstacles as arrays: boxes (K, 2, 3) [min, max], the bounds, their names.

    Index K (one past the boxes) names the walls of a walled room.
    """

    boxes: np.ndarray
    bounds: np.ndarray  # (2, 3)
    walls: bool
    names: tuple[str, ...]

    @classmethod
    def from_world(cls, world) -> ObstacleSet:
        if world is None:
            return cls(np.zeros((0, 2, 3)), np.array([[-np.inf] * 3, [np.inf] * 3]), False, ())
        boxes = np.array([[b.min, b.max] for b in world.obstacles], float).reshape(-1, 2, 3)
        bounds = np.array([world.bounds.min, world.bounds.max], float)
        names = tuple(b.name for b in world.obstacles) + ("walls",)
        return cls(boxes, bounds, bool(world.walls), names)

    def name(self, index: int) -> str:
        return self.names[index]


@njit(cache=True)
def first_hit(
    p: np.ndarray, radius: float, boxes: np.ndarray, bounds: np.ndarray, walls: bool
) -> int:
    """Index of the first box the sphere (p, radius) touches, len(boxes) for the walls, or -1."""
    for k in range(boxes.shape[0]):
        d2 = 0.0
        for a in range(3):
            d = max(boxes[k, 0, a] - p[a], p[a] - boxes[k, 1, a], 0.0)
            d2 += d * d
        if d2 <= radius * radius:
            return k
    if walls:
        for a in range(3):
            if p[a] - radius < bounds[0, a]:
                return boxes.shape[0]
            if a < 2 and p[a] + radius > bounds[1, a]:  # +z is the floor: ground contact's
                return boxes.shape[0]
    return NO_HIT


@njit(cache=True)
def _push_out(x: np.ndarray, n: np.ndarray, depth: float) -> None:
    """Move A by depth along unit n and remove the velocity component against n."""
    for a in range(3):
        x[a] += depth * n[a]
    vn = x[3] * n[0] + x[4] * n[1] + x[5] * n[2]
    if vn < 0.0:
        for a in range(3):
            x[3 + a] -= vn * n[a]


@njit(cache=True)
def resolve(
    x: np.ndarray, radius: float, boxes: np.ndarray, bounds: np.ndarray, walls: bool
) -> int:
    """Push the state (in place) out of every obstacle it penetrates; return the first hit."""
    hit = NO_HIT
    n = np.zeros(3)
    for k in range(boxes.shape[0]):
        lo, hi = boxes[k, 0], boxes[k, 1]
        closest = np.minimum(np.maximum(x[0:3], lo), hi)
        d = x[0:3] - closest
        dist = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if dist > radius:
            continue
        if hit == NO_HIT:
            hit = k
        if dist > 1e-12:
            _push_out(x, d / dist, radius - dist)
        else:  # centre inside the box: leave through the nearest face
            best, axis, sign = np.inf, 0, 1.0
            for a in range(3):
                if x[a] - lo[a] < best:
                    best, axis, sign = x[a] - lo[a], a, -1.0
                if hi[a] - x[a] < best:
                    best, axis, sign = hi[a] - x[a], a, 1.0
            n[:] = 0.0
            n[axis] = sign
            _push_out(x, n, best + radius)
    if walls:
        for a in range(3):
            if x[a] - radius < bounds[0, a]:
                n[:] = 0.0
                n[a] = 1.0
                _push_out(x, n, bounds[0, a] - (x[a] - radius))
                hit = boxes.shape[0] if hit == NO_HIT else hit
            if a < 2 and x[a] + radius > bounds[1, a]:
                n[:] = 0.0
                n[a] = -1.0
                _push_out(x, n, (x[a] + radius) - bounds[1, a])
                hit = boxes.shape[0] if hit == NO_HIT else hit
    return hit
