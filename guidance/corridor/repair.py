"""Make a polytope safe: no inflated obstacle point inside, the vehicle strictly inside.

Tangent planes sampled on an ellipsoid circumscribe it (thesis 5.2.2), so obstacle points
can lie inside the polytope (0.18 m deep with 14 samples). The region handed to the MPC
must exclude every obstacle ball of the vehicle radius, so, as IRIS and DecompUtil do, we
add a separating plane through the closest offending point in the ellipsoid's metric
(the ellipsoid's tangent direction there), moved toward the vehicle by the radius, or the
Euclidean plane through it (normal along y - p) when that keeps more points out; the
Euclidean one also serves when the tangent one would not leave the vehicle inside, which it
always does, because the nearest point is farther than the radius.

Convention: unit rows, coordinates relative to the vehicle (position = 0). A point y is
separated when some row has a . y - b >= radius: its whole ball lies beyond that plane.
"""

from __future__ import annotations

import numpy as np

from guidance.corridor.greedy import best_plane_through


def unseparated(A: np.ndarray, b: np.ndarray, Y: np.ndarray, radius: float, tol: float = 1e-9) -> np.ndarray:
    """Boolean per point of Y: no row keeps its ball of ``radius`` out."""
    if len(b) == 0:
        return np.ones(len(Y), dtype=bool)
    return np.max(Y @ A.T - b, axis=1) < radius - tol


def drop_rows_cutting_vehicle(A: np.ndarray, b: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Remove rows that leave the vehicle (the origin) less than ``margin`` inside."""
    keep = b >= margin
    return A[keep], b[keep]


def add_separating_planes(A: np.ndarray, b: np.ndarray, Y: np.ndarray, radius: float,
                          metric: np.ndarray | None = None, centre: np.ndarray | None = None,
                          margin: float = 0.02) -> tuple[np.ndarray, np.ndarray, int]:
    """Add planes until every point of Y is separated; return A, b and the number added.

    ``metric`` (3, 3) and ``centre`` (3,) define the ellipsoid metric that orders the points
    and gives the plane normals (identity about the vehicle when None). Every point of Y must
    be farther than ``radius`` from the vehicle.
    """
    M = np.eye(3) if metric is None else metric
    c = np.zeros(3) if centre is None else centre
    rows, offs = [A], [b]
    todo = Y[unseparated(A, b, Y, radius)]
    added = 0
    while len(todo):
        d = todo - c
        j = int(np.argmin(np.einsum("ki,ij,kj->k", d, M, d)))
        n, off, keep = best_plane_through(todo, todo[j], M @ (todo[j] - c), radius, margin)
        rows.append(n[None, :])
        offs.append(np.array([off]))
        added += 1
        todo = todo[keep]
    return np.vstack(rows), np.concatenate(offs), added


def prune_redundant(A: np.ndarray, b: np.ndarray, Y: np.ndarray, radius: float, n_fixed: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Keep the first ``n_fixed`` rows and a small subset of the rest that still separates every
    point of Y (greedy set cover); dropping rows only enlarges the region, so the vehicle stays
    inside and every point stays out."""
    fixed_A, fixed_b = A[:n_fixed], b[:n_fixed]
    rest_A, rest_b = A[n_fixed:], b[n_fixed:]
    need = unseparated(fixed_A, fixed_b, Y, radius)
    if len(rest_b) == 0:
        return A, b
    cover = (Y[need] @ rest_A.T - rest_b) >= radius - 1e-9  # (points, rows)
    chosen = []
    left = np.ones(len(cover), dtype=bool)
    while left.any():
        counts = cover[left].sum(axis=0)
        best = int(np.argmax(counts))
        if counts[best] == 0:  # cannot happen after add_separating_planes; keep everything
            return A, b
        chosen.append(best)
        left &= ~cover[:, best]
    chosen = np.sort(np.array(chosen, dtype=int))
    return np.vstack([fixed_A, rest_A[chosen]]), np.concatenate([fixed_b, rest_b[chosen]])
