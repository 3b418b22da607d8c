"""Make a polytope safe: no inflated obstacle point inside, the vehicle strictly inside.

Tangent planes sampled on an ellipsoid circumscribe it (thesis 5.2.2), so obstacle points
can lie inside the polytope (0.18 m deep with 14 samples). The region handed to the MPC
must exclude every obstacle ball of the vehicle radius, so, as IRIS and DecompUtil do, we
add a separating plane through the closest offending point in the ellipsoid's metric
(the ellipsoid's tangent direction there), moved toward the vehicle by the radius, or the
Euclidean or patch-fitted plane through it when that keeps more points out
(``greedy.best_plane_through``); the Euclidean one serves when the others would not leave
the vehicle inside, which it always does, because the nearest point is farther than the radius.

Convention: unit rows, coordinates relative to the vehicle (position = 0), point sets as
(3, M) columns T. A point y is separated when some row has a . y - b >= radius: its whole
ball lies beyond that plane.
"""

from __future__ import annotations

import numpy as np

from guidance.corridor.greedy import best_plane_through, metric_sq
from guidance.corridor.kernels import unseparated_mask

TOL = 1e-9


def kept_out(a: np.ndarray, b: float, T: np.ndarray, radius: float) -> np.ndarray:
    """Boolean per column of T: the row a . y <= b keeps the ball of ``radius`` out."""
    return a @ T - b >= radius - TOL


def unseparated(A: np.ndarray, b: np.ndarray, T: np.ndarray, radius: float) -> np.ndarray:
    """Boolean per column of T: no row keeps its ball of ``radius`` out.

    One fused pass (numba): a (rows, M) numpy temporary is several megabytes at 20k points
    and costs more in page faults than the arithmetic."""
    return unseparated_mask(A, b, T, radius - TOL)


def drop_rows_cutting_vehicle(
    A: np.ndarray, b: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Remove rows that leave the vehicle (the origin) less than ``margin`` inside."""
    keep = b >= margin
    return A[keep], b[keep]


def add_separating_planes(
    A: np.ndarray,
    b: np.ndarray,
    T: np.ndarray,
    radius: float,
    metric: np.ndarray | None = None,
    centre: np.ndarray | None = None,
    margin: float = 0.02,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Add planes until every column of T is separated; return A, b and the number added.

    ``metric`` (3, 3) and ``centre`` (3,) define the ellipsoid metric that orders the points
    and gives the plane normals (identity about the vehicle when None). Every point must be
    farther than ``radius`` from the vehicle.
    """
    M = np.eye(3) if metric is None else metric
    c = np.zeros(3) if centre is None else centre
    rows, offs = [A], [b]
    todo = T[:, unseparated(A, b, T, radius)]
    added = 0
    while todo.shape[1]:
        j = int(np.argmin(metric_sq(M, todo - c[:, None])))
        y = todo[:, j].copy()
        n, off, keep = best_plane_through(todo, y, M @ (y - c), radius, margin)
        rows.append(n[None, :])
        offs.append(np.array([off]))
        added += 1
        todo = todo[:, keep]
    return np.vstack(rows), np.concatenate(offs), added


def prune_redundant(
    A: np.ndarray, b: np.ndarray, T: np.ndarray, radius: float, n_fixed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Keep the first ``n_fixed`` rows and a small subset of the rest that still separates every
    column of T (greedy set cover); dropping rows only enlarges the region, so the vehicle
    stays inside and every point stays out."""
    if len(b) <= n_fixed:
        return A, b
    need = T[:, unseparated(A[:n_fixed], b[:n_fixed], T, radius)]
    cover = [
        kept_out(a_i, b_i, need, radius) for a_i, b_i in zip(A[n_fixed:], b[n_fixed:], strict=True)
    ]
    left = np.ones(need.shape[1], dtype=bool)
    chosen = []
    while left.any():
        counts = [int(np.count_nonzero(c & left)) for c in cover]
        best = int(np.argmax(counts))
        if counts[best] == 0:  # cannot happen after add_separating_planes; keep everything
            return A, b
        chosen.append(best)
        left &= ~cover[best]
    keep = np.concatenate([np.arange(n_fixed), n_fixed + np.sort(np.array(chosen, dtype=int))])
    return A[keep], b[keep]
