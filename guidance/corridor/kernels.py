"""Numba kernels for the passes over every cropped point (one fused loop instead of several
numpy temporaries): the crop and the separation check. ``@njit(cache=True)``: the first call
in a fresh environment compiles them (about a second), later processes load the cache."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def crop_kernel(pts, p, lo, hi, out):
    """Write pts - p for the rows inside [lo, hi] into the columns of out (3, N); count them."""
    k = 0
    for i in range(pts.shape[0]):
        x = pts[i, 0] - p[0]
        y = pts[i, 1] - p[1]
        z = pts[i, 2] - p[2]
        if lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]:
            out[0, k] = x
            out[1, k] = y
            out[2, k] = z
            k += 1
    return k


@njit(cache=True)
def unseparated_kernel(A, b, T, threshold, out):
    """out[j] = no row i has A[i] . T[:, j] - b[i] >= threshold."""
    for j in range(T.shape[1]):
        x, y, z = T[0, j], T[1, j], T[2, j]
        inside = True
        for i in range(A.shape[0]):
            if A[i, 0] * x + A[i, 1] * y + A[i, 2] * z - b[i] >= threshold:
                inside = False
                break
        out[j] = inside


def unseparated_mask(A: np.ndarray, b: np.ndarray, T: np.ndarray, threshold: float) -> np.ndarray:
    out = np.empty(T.shape[1], dtype=np.bool_)
    unseparated_kernel(
        np.ascontiguousarray(A, dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(b, dtype=np.float64),
        np.ascontiguousarray(T),
        float(threshold),
        out,
    )
    return out


@njit(cache=True)
def _direction_bin(x, y, z, n_side):
    """Bin of the direction of (x, y, z): the cube face it points at (6) times an
    n_side x n_side grid on that face."""
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        face, u, v, m = (0 if x > 0 else 1), y, z, ax
    elif ay >= az:
        face, u, v, m = (2 if y > 0 else 3), x, z, ay
    else:
        face, u, v, m = (4 if z > 0 else 5), x, y, az
    if m == 0.0:
        return 0
    i = min(int((u / m + 1.0) * 0.5 * n_side), n_side - 1)
    j = min(int((v / m + 1.0) * 0.5 * n_side), n_side - 1)
    return (face * n_side + i) * n_side + j


@njit(cache=True)
def lowest_per_direction(T, key, mask, n_side):
    """Per direction bin of the columns of T (origin at the vehicle), the column with the
    lowest ``key`` among those with ``mask``; -1 for empty bins. Returns (6 n_side^2,) ints."""
    n_bins = 6 * n_side * n_side
    best = np.full(n_bins, -1, dtype=np.int64)
    for j in range(T.shape[1]):
        if not mask[j]:
            continue
        b = _direction_bin(T[0, j], T[1, j], T[2, j], n_side)
        if best[b] < 0 or key[j] < key[best[b]]:
            best[b] = j
    return best
