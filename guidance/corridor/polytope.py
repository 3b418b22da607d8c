"""Small geometry on H-polytopes {p : A p <= b}: volume, a planar slice, inflated-point checks.

Used by the tests, the benchmark (region volume) and ``tacguide corridor`` (the slice drawn).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError


def vertices(A: np.ndarray, b: np.ndarray, interior: np.ndarray) -> np.ndarray:
    """Vertices of {A p <= b} given a strictly interior point (bounded polytopes only)."""
    hs = HalfspaceIntersection(np.column_stack([A, -b]), np.asarray(interior, float))
    return hs.intersections


def volume(A: np.ndarray, b: np.ndarray, interior: np.ndarray) -> float:
    """Volume (m^3) of the bounded polytope {A p <= b}; 0 when degenerate."""
    try:
        return float(ConvexHull(vertices(A, b, interior)).volume)
    except (QhullError, ValueError):
        return 0.0


def slice_polygon(
    A: np.ndarray, b: np.ndarray, point: np.ndarray, axes: tuple[int, int]
) -> np.ndarray:
    """The polygon (K, 2), counter-clockwise, where the plane through ``point`` spanned by the
    two coordinate ``axes`` cuts the polytope; ``point`` must be strictly inside."""
    point = np.asarray(point, float)
    fixed = [a for a in range(3) if a not in axes][0]
    A2 = A[:, list(axes)]
    b2 = b - A[:, fixed] * point[fixed]
    keep = np.linalg.norm(A2, axis=1) > 1e-12
    try:
        v = vertices(A2[keep], b2[keep], point[list(axes)])
    except (QhullError, ValueError):
        return np.zeros((0, 2))
    c = v.mean(axis=0)
    return v[np.argsort(np.arctan2(v[:, 1] - c[1], v[:, 0] - c[0]))]


def depth_inside(A: np.ndarray, b: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """Per point: how far (metres) its ball of ``radius`` reaches past the best separating row
    (<= 0: separated; unit rows). This is what "no inflated obstacle point inside" checks."""
    points = np.atleast_2d(points)
    if len(points) == 0:
        return np.zeros(0)
    return radius - np.max(points @ A.T - b, axis=1)
