"""Exact Euclidean distance transforms of 3D voxel grids, in numba kernels that release the GIL.

    d, ft = distance_transform(free, res)     d (nx, ny, nz) float64 m: from each voxel centre to
                                              the nearest voxel where ``free`` is False; ft
                                              (3, nx, ny, nz) int32 that voxel's index
    d = slice_distance_transform(free, res)   the same within each z slice k alone (a 2D
                                              transform per slice); -1 where a slice has no
                                              feature (the caller's cap)

Values, bit for bit, those of ``scipy.ndimage.distance_transform_edt(free, sampling=res,
return_indices=True)`` (per slice for the second): the same algorithm (Maurer, Qi and
Raghavan, "A linear time algorithm for computing exact Euclidean distance transforms of binary
images in arbitrary dimensions", IEEE PAMI 25, 2003: one pass per axis, each line's features'
Voronoi partition), with the same floating-point operations in the same order, so ties break
the same way and ``ft`` agrees too (tests/guidance/test_edt.py, on random grids).

Why. scipy's transform and its distances (a dozen whole-grid numpy temporaries) ran on the
daemon's site-window thread beside the tick; these kernels hold no interpreter lock and make
no temporaries (docs/decisions.md, "Site windows off the interpreter lock"). A slice transform
is the 3D one stopped after the x and y passes: every feature then lies in its voxel's own
slice, so the z terms are exact zeros.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guidance.errors import InvalidInputError


@njit(nogil=True, cache=True, inline="always")
def _at(d, c0, c1, c2, ii):
    if d == 0:
        return ii, c1, c2
    if d == 1:
        return c0, ii, c2
    return c0, c1, ii


@njit(nogil=True, cache=True)
def _line(ft, d, c0, c1, c2, n, s, f, g):  # noqa: PLR0913  (one line of axis d, in place)
    coor = (c0, c1, c2)
    for ii in range(n):
        i, j, k = _at(d, c0, c1, c2, ii)
        for jj in range(3):
            f[ii, jj] = ft[jj, i, j, k]
    last = -1
    for ii in range(n):
        if f[ii, 0] < 0:
            continue
        fd = np.float64(f[ii, d])
        w_r = 0.0
        for jj in range(3):
            if jj != d:
                tw = np.float64(f[ii, jj] - coor[jj]) * s[jj]
                w_r += tw * tw
        while last >= 1:
            i1 = g[last]
            f1 = np.float64(f[i1, d])
            i2 = g[last - 1]
            a = (f1 - np.float64(f[i2, d])) * s[d]
            b = (fd - f1) * s[d]
            c = a + b
            u_r = 0.0
            v_r = 0.0
            for jj in range(3):
                if jj != d:
                    cc = np.float64(coor[jj])
                    tu = (np.float64(f[i2, jj]) - cc) * s[jj]
                    tv = (np.float64(f[i1, jj]) - cc) * s[jj]
                    u_r += tu * tu
                    v_r += tv * tv
            if c * v_r - b * u_r - a * w_r - a * b * c <= 0.0:
                break
            last -= 1
        last += 1
        g[last] = ii
    if last < 0:
        return
    top, m = last, 0
    for ii in range(n):
        d1 = 0.0
        for jj in range(3):
            t = np.float64(f[g[m], jj] - (ii if jj == d else coor[jj])) * s[jj]
            d1 += t * t
        while m < top:
            d2 = 0.0
            for jj in range(3):
                t = np.float64(f[g[m + 1], jj] - (ii if jj == d else coor[jj])) * s[jj]
                d2 += t * t
            if d1 <= d2:
                break
            d1 = d2
            m += 1
        i, j, k = _at(d, c0, c1, c2, ii)
        for jj in range(3):
            ft[jj, i, j, k] = f[g[m], jj]


@njit(nogil=True, cache=True)
def _feature_transform(free, s, passes):
    nx, ny, nz = free.shape
    ft = np.zeros((3, nx, ny, nz), np.int32)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if free[i, j, k]:
                    ft[0, i, j, k] = -1
                else:
                    ft[0, i, j, k], ft[1, i, j, k], ft[2, i, j, k] = i, j, k
    big = max(nx, ny, nz)
    f = np.empty((big, 3), np.int64)
    g = np.empty(big, np.int64)
    for j in range(ny):
        for k in range(nz):
            _line(ft, 0, 0, j, k, nx, s, f, g)
    if passes > 1:
        for i in range(nx):
            for k in range(nz):
                _line(ft, 1, i, 0, k, ny, s, f, g)
    if passes > 2:
        for i in range(nx):
            for j in range(ny):
                _line(ft, 2, i, j, 0, nz, s, f, g)
    return ft


@njit(nogil=True, cache=True)
def _distances(ft, s):
    _, nx, ny, nz = ft.shape
    out = np.empty((nx, ny, nz), np.float64)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if ft[0, i, j, k] < 0:
                    out[i, j, k] = -1.0
                    continue
                t0 = np.float64(ft[0, i, j, k] - i) * s[0]
                t1 = np.float64(ft[1, i, j, k] - j) * s[1]
                t2 = np.float64(ft[2, i, j, k] - k) * s[2]
                out[i, j, k] = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    return out


def _inputs(free, res) -> tuple[np.ndarray, np.ndarray]:
    free = np.asarray(free)
    if free.ndim != 3 or free.size == 0:
        raise InvalidInputError(f"free: expected a non-empty 3D grid, got shape {free.shape}")
    s = np.broadcast_to(np.asarray(res, np.float64), (3,)).copy()
    if not np.all(np.isfinite(s) & (s > 0)):
        raise InvalidInputError(f"res: expected voxel sizes > 0, got {np.asarray(res).tolist()}")
    return np.ascontiguousarray(free, np.bool_), s


def distance_transform(free, res) -> tuple[np.ndarray, np.ndarray]:
    """(d, ft) of the module docstring; every voxel free: d is -1 and ft[0] is -1."""
    free, s = _inputs(free, res)
    ft = _feature_transform(free, s, 3)
    return _distances(ft, s), ft


def slice_distance_transform(free, res) -> np.ndarray:
    """Per z slice (of the module docstring); -1 throughout a slice with no feature."""
    free, s = _inputs(free, res)
    return _distances(_feature_transform(free, s, 2), s)
