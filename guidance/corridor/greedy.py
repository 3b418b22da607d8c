"""The plane-only method (DecompUtil-like, Liu et al. 2017): no SDP.

Not in the thesis; it is the alternative chapter 5 is compared against in the benchmark.

    1. Seed ellipsoid at the vehicle: its first axis reaches the nearest point y_1
       (a_1 = |y_1|, along u_1); the second and third axes grow until they touch a point
       (each capped at the local box's half-diagonal, and none shorter than a_1).
       This is the metric C^-T C^-1 = R diag(1/a^2) R^T.
    2. Repeat while points remain: take the closest remaining point in that metric, put the
       plane through it tangent to the ellipsoid scaled to touch it (normal C^-T C^-1 y),
       move it toward the vehicle by the radius, and drop every point whose ball is beyond it.
       Departure from DecompUtil: the Euclidean plane through the same point (normal along y)
       and the best-fit plane of the point's neighbourhood are tried too, and the one that
       drops the most points is kept (on a sampled flat wall the fit is the wall itself:
       6 planes in a box room instead of about 26). The Euclidean one is the fallback when
       no other leaves the vehicle inside; it always does.
       The first pass takes only the nearest K points; then one check over the whole crop
       finds the points still inside, and the same loop runs on them, until none is.
    3. The local box closes the region.

Every point of the crop is dropped only when a plane keeps its ball out, so the region
excludes every inflated obstacle point by construction. Coordinates relative to the vehicle;
point sets are (3, M) column arrays in the loops (numpy is several times faster on them
than on (M, 3) rows with an inner dimension of 3).
"""

from __future__ import annotations

import numpy as np

from guidance.corridor.kernels import unseparated_mask


def seed_metric(Y: np.ndarray, cap: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (columns u_1, u_2, u_3) and semi-axes a (3,) of the seed ellipsoid."""
    y1 = Y[0]  # nearest first
    a1 = float(np.linalg.norm(y1))
    u1 = y1 / a1
    t1 = Y @ u1
    lateral = Y - np.outer(t1, u1)
    w = np.linalg.norm(lateral, axis=1)
    inside1 = np.abs(t1) < a1 * (1.0 - 1e-9)
    limit = np.full(len(Y), np.inf)
    limit[inside1] = w[inside1] / np.sqrt(1.0 - (t1[inside1] / a1) ** 2)
    j = int(np.argmin(limit))
    a2 = max(a1, min(cap, float(limit[j])))
    if np.isfinite(limit[j]) and w[j] > 1e-12:
        u2 = lateral[j] / w[j]
    else:
        u2 = np.cross(u1, [1.0, 0.0, 0.0] if abs(u1[0]) < 0.9 else [0.0, 1.0, 0.0])
        u2 /= np.linalg.norm(u2)
    u3 = np.cross(u1, u2)
    t2, t3 = Y @ u2, Y @ u3
    depth = 1.0 - (t1 / a1) ** 2 - (t2 / a2) ** 2
    inside2 = depth > 0
    a3 = cap
    if inside2.any():
        a3 = min(cap, float(np.min(np.abs(t3[inside2]) / np.sqrt(depth[inside2]))))
    # No axis shorter than the nearest distance: that sphere is free, and a sampled wall
    # (whose points lie at |t1| just under a1) would otherwise flatten the seed to nothing.
    return np.column_stack([u1, u2, u3]), np.array([a1, max(a2, a1), max(a3, a1)])


PATCH_RADIUS = 0.3  # metres: the neighbourhood whose best-fit plane is a candidate


def metric_sq(M: np.ndarray, T: np.ndarray) -> np.ndarray:
    """y^T M y for the columns y of T (3, K)."""
    return ((M @ T) * T).sum(axis=0)


def best_plane_through(
    T: np.ndarray, y: np.ndarray, n_metric: np.ndarray, radius: float, margin: float
) -> tuple[np.ndarray, float, np.ndarray]:
    """A plane keeping the ball of ``radius`` around y out and the vehicle (the origin) in.

    T (3, K) holds the points still to keep out, as columns. Candidates: the metric normal
    through y, the Euclidean normal (along y), and the best-fit plane of the points within
    PATCH_RADIUS of y (normal: the patch's least principal direction, offset: so the whole
    patch is out). The candidate keeping the most balls out wins among those leaving the
    vehicle ``margin`` inside; the Euclidean one is used if none does (it always leaves the
    vehicle inside). Returns normal, offset and the mask of columns still not kept out.
    """
    cands = []
    for n in (n_metric, y):
        n = n / np.linalg.norm(n)
        cands.append((n, float(n @ y - radius)))
    d = T - y[:, None]
    patch = T[:, (d * d).sum(axis=0) <= PATCH_RADIUS**2]
    if patch.shape[1] >= 3:
        _, _, vt = np.linalg.svd((patch - patch.mean(axis=1, keepdims=True)).T, full_matrices=False)
        n = vt[-1] if vt[-1] @ y >= 0 else -vt[-1]
        cands.append((n, float(np.min(n @ patch) - radius)))
    best = None
    for n, off in cands:
        if off < margin:
            continue
        keep = n @ T - off < radius - 1e-9
        if best is None or keep.sum() < best[2].sum():
            best = (n, off, keep)
    if best is None:  # only the Euclidean plane is sure to leave the vehicle inside
        n = y / np.linalg.norm(y)
        off = float(n @ y - radius)
        best = (n, off, n @ T - off < radius - 1e-9)
    return best


def greedy_planes(
    T: np.ndarray, near: np.ndarray, radius: float, box_half: float, margin: float = 0.02
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Planes (unit rows A, b, relative to the vehicle) excluding every ball of ``radius``
    around the points T (3, M) (all farther than ``radius``). ``near`` indexes the nearest
    points, nearest first: the seed and the first pass use them; then every point still
    inside is handled the same way until none is. Also returns the seed's R and semi-axes."""
    R, a = seed_metric(T[:, near].T, cap=np.sqrt(3.0) * box_half)
    M = (R / a**2) @ R.T
    rows, offs = [], []
    todo = T[:, near]
    while todo.shape[1]:
        while todo.shape[1]:
            j = int(np.argmin(metric_sq(M, todo)))
            y = todo[:, j].copy()
            n, off, keep = best_plane_through(todo, y, M @ y, radius, margin)
            rows.append(n)
            offs.append(off)
            todo = todo[:, keep]
        todo = T[:, unseparated_mask(np.array(rows), np.array(offs), T, radius - 1e-9)]
    return np.array(rows).reshape(-1, 3), np.array(offs), R, a
