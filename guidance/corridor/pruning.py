"""The points a region is made from: the local crop, nearest first, and the fixed point sets.

Only obstacle points whose inflated ball can reach the local box matter: a point farther
than ``box_half + radius`` (infinity norm) from the vehicle cannot touch the box
|p - position|_inf <= box_half, so cropping to that cube loses nothing. Within the crop the
points are sorted nearest first, so the SDP can start from the nearest K (5.2 with a pruned Y).
"""

from __future__ import annotations

import numpy as np

# Directions of the 14 vehicle extreme points: the 6 axes and the 8 cube diagonals.
_DIRS14 = np.vstack([np.eye(3), -np.eye(3),
                     np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) / np.sqrt(3.0)])
# The 26 points of a 3x3x3 lattice on the surface of the unit cube [-1, 1]^3.
_CUBE26 = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                    if (a, b, c) != (0, 0, 0)], float)


def crop(obstacles: np.ndarray, position: np.ndarray, reach: float, tree=None) -> np.ndarray:
    """Obstacle points within ``reach`` (infinity norm) of ``position``, relative to it, nearest first."""
    if tree is not None:
        idx = tree.query_ball_point(position, reach, p=np.inf)
        rel = obstacles[np.asarray(idx, dtype=np.int64)] - position if len(idx) else np.zeros((0, 3))
    else:
        rel = obstacles - position
        rel = rel[np.max(np.abs(rel), axis=1) <= reach]
    return rel[np.argsort(np.einsum("ki,ki->k", rel, rel), kind="stable")]


def vehicle_points(rho: float) -> np.ndarray:
    """The vehicle's extreme points X of (5.2): 14 points on a sphere of radius rho (metres)."""
    return rho * _DIRS14


def box_points(half: float) -> np.ndarray:
    """Virtual obstacle points on the cube |u|_inf = half: they bound the ellipsoid."""
    return half * _CUBE26


def box_planes(half: float) -> tuple[np.ndarray, np.ndarray]:
    """The local box |u|_inf <= half as 6 unit rows."""
    return np.vstack([np.eye(3), -np.eye(3)]), np.full(6, float(half))
