"""The points a region is made from: the local crop, nearest first, and the fixed point sets.

Only obstacle points whose inflated ball can reach the local box matter: a point outside
the box grown by the radius cannot touch it, so cropping to that box loses nothing. Within
the crop the nearest K points are found in O(M) (``nearest_first``): the SDP and the greedy
method start from them and take the rest only as cuts, when a check over the whole crop
finds one inside.
(The crop is one fused numba pass, about 0.2 ms at 100k points; numpy's masks took 3 ms
and a KD-tree ball query returns a Python list, slower still at these sizes.)
"""

from __future__ import annotations

import numpy as np

from guidance.corridor.kernels import crop_kernel

# Directions of the 14 vehicle extreme points: the 6 axes and the 8 cube diagonals.
_DIRS14 = np.vstack(
    [
        np.eye(3),
        -np.eye(3),
        np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) / np.sqrt(3.0),
    ]
)
# The 26 points of a 3x3x3 lattice on the surface of the unit cube [-1, 1]^3.
_CUBE26 = np.array(
    [
        [a, b, c]
        for a in (-1, 0, 1)
        for b in (-1, 0, 1)
        for c in (-1, 0, 1)
        if (a, b, c) != (0, 0, 0)
    ],
    float,
)


def local_box(
    box_half: float,
    position: np.ndarray,
    radius: float,
    bounds: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The local box for the centre, relative to the vehicle: |u|_inf <= box_half, intersected
    with the flight volume ``bounds`` (lo, hi NED metres) shrunk by the radius when given."""
    lo, hi = np.full(3, -float(box_half)), np.full(3, float(box_half))
    if bounds is not None:
        lo = np.maximum(lo, np.asarray(bounds[0], float) + radius - position)
        hi = np.minimum(hi, np.asarray(bounds[1], float) - radius - position)
    return lo, hi


def crop(obstacles: np.ndarray, position: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Obstacle points in the box [lo, hi] relative to ``position`` (the local box grown by the
    radius), relative to it, as columns (3, K) (unsorted). One fused pass (numba)."""
    pts = np.ascontiguousarray(obstacles, dtype=np.float64)
    out = np.empty((3, len(pts)))
    k = crop_kernel(
        pts, np.asarray(position, float), np.asarray(lo, float), np.asarray(hi, float), out
    )
    return np.ascontiguousarray(out[:, :k])


def nearest_first(T: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` columns of T (3, M) nearest the origin, nearest first (O(M))."""
    d2 = (T * T).sum(axis=0)
    idx = np.argpartition(d2, k - 1)[:k] if k < len(d2) else np.arange(len(d2))
    return idx[np.argsort(d2[idx], kind="stable")]


def vehicle_points(rho: float) -> np.ndarray:
    """The vehicle's extreme points X of (5.2): 14 points on a sphere of radius rho (metres)."""
    return rho * _DIRS14


def box_points(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Virtual obstacle points on the surface of the box [lo, hi]: they bound the ellipsoid."""
    lo, hi = np.broadcast_to(lo, 3), np.broadcast_to(hi, 3)
    return 0.5 * (lo + hi) + 0.5 * (hi - lo) * _CUBE26


def box_planes(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The box lo <= u <= hi as 6 unit rows."""
    return np.vstack([np.eye(3), -np.eye(3)]), np.concatenate(
        [np.broadcast_to(hi, 3), -np.broadcast_to(lo, 3)]
    )
