"""Visibility of the vehicle's whole body: a ball of radius r, hidden only if all of it is.

    V_ball(x) = max over voxels y with |y - x| <= r + h of V(y),   h = half a voxel diagonal

The margin h makes the footprint hold every voxel that any point of the ball at x's centre
falls in, so a voxel is called hidden only if every voxel the ball touches is (the hidden set
eroded by the ball, on the soft field a grey dilation). Computed for occupied voxels too, so
that interpolating V_ball next to a wall does not fall toward the wall's zeros.

Cost: the ball as z-columns (dx, dy, half height h): running maxima along z for each h, then
one max over the (dx, dy) shifts, skipping the columns seen all through (out >= V).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def ball_columns(radius: float, resolution: float) -> np.ndarray:
    """The footprint as z-columns: rows (dx, dy, h), the offsets (dx, dy, -h..h) within
    radius + half a voxel diagonal (in voxels)."""
    reach = radius / resolution + 0.5 * np.sqrt(3.0)
    n = int(np.floor(reach))
    rows = []
    for dx in range(-n, n + 1):
        for dy in range(-n, n + 1):
            left = reach * reach + 1e-9 - dx * dx - dy * dy
            if left >= 0.0:
                rows.append((dx, dy, int(np.floor(np.sqrt(left)))))
    return np.array(rows, dtype=np.int64)


@njit(cache=True, fastmath=True)
def _dilate(V, cols):
    """out[i, j, k] = max over columns (dx, dy, h) of max_{|dz| <= h} V[i+dx, j+dy, k+dz]
    (outside the grid counts as 0)."""
    nx, ny, nz = V.shape
    H = 0
    for n in range(cols.shape[0]):
        H = max(H, cols[n, 2])
    # M[h, i, j, k] = max of V over k-h..k+h, built from M[h-1]
    M = np.empty((H + 1, nx, ny, nz), dtype=V.dtype)
    M[0] = V
    for h in range(1, H + 1):
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    m = M[h - 1, i, j, k]
                    if k - h >= 0:
                        m = max(m, V[i, j, k - h])
                    if k + h < nz:
                        m = max(m, V[i, j, k + h])
                    M[h, i, j, k] = m
    # out >= V, so a column (i, j) seen all through (V = 1) stays 1: skip it
    ones = np.ones((nx, ny), dtype=np.bool_)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if V[i, j, k] < 1.0:
                    ones[i, j] = False
                    break
    out = np.zeros_like(V)
    for i in range(nx):
        for j in range(ny):
            if ones[i, j]:
                out[i, j] = 1.0
    for n in range(cols.shape[0]):
        dx, dy, h = cols[n, 0], cols[n, 1], cols[n, 2]
        for i in range(max(0, -dx), min(nx, nx - dx)):
            for j in range(max(0, -dy), min(ny, ny - dy)):
                if ones[i, j]:
                    continue
                for k in range(nz):
                    a = M[h, i + dx, j + dy, k]
                    if a > out[i, j, k]:
                        out[i, j, k] = a
    return out


def ball_visibility(V: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """V_ball of the field V (float32) for a body of ``radius`` m; V itself when radius = 0."""
    if radius <= 0.0:
        return V.copy()
    return _dilate(V, ball_columns(radius, resolution))
