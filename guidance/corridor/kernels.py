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
