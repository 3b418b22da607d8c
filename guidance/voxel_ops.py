"""The three voxel-grid operations the map and the planner need, without scipy.ndimage.

    feature_transform(free, res) -> (d, idx)   exact Euclidean distance transform: d (float64,
                                    m) from each voxel centre to the nearest voxel where
                                    ``free`` is False, idx (3, *shape) int32 that voxel
                                    (scipy.ndimage.distance_transform_edt(free, sampling=res,
                                    return_indices=True); -1 and inf with no such voxel)
    label26(mask) -> labels         26-connected components of ``mask``, numbered 1.. in
                                    raster order of their first voxel (0 outside), as
                                    scipy.ndimage.label(mask, structure=ones((3, 3, 3)))[0]
    interpolate(field, u) -> values trilinear interpolation at voxel coordinates u (K, 3),
                                    the edges repeated (map_coordinates(order=1,
                                    mode="nearest")); the planner's compiled twin is
                                    guidance.planner.kernels.trilinear_in

Why our own: importing scipy.ndimage costs ~0.25 s (scipy 1.17 parses ~170 docstrings at
import), a quarter of a one-shot ``tacguide plan``; these three are all the plan path used
(docs/decisions.md, "One-shot start-up, second pass").

The transform is Felzenszwalb and Huttenlocher's separable one ("Distance transforms of
sampled functions", 2012): per axis, the lower envelope of parabolas f(q) + (p - q)^2 over the
sites q of a line, in integer squared voxel distances (exact), carrying the winning site's
feature index along; distances then come from the indices exactly as scipy forms them. Ties
(two features at one distance) may pick a different feature than scipy's; the distance is the
same.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_NONE = np.int64(1) << 62  # "no site on this line" (squared voxel distance)


@njit(cache=True, nogil=True)
def _envelope(f, n, v, z, arg) -> None:
    """arg[p] = the site q minimising f[q] + (p - q)^2 over q < n with f[q] < _NONE (-1: none).
    v (n,) int64 and z (n + 1,) float64 are workspace."""
    k = -1
    for q in range(n):
        if f[q] >= _NONE:
            continue
        if k < 0:
            k, v[0], z[0] = 0, q, -np.inf
            continue
        fq = f[q] + q * q
        while True:
            p = v[k]
            s = (fq - (f[p] + p * p)) / (2.0 * (q - p))
            if s <= z[k]:
                k -= 1  # z[0] = -inf: never below 0
            else:
                break
        k += 1
        v[k], z[k] = q, s
    if k < 0:
        for p in range(n):
            arg[p] = -1
        return
    z[k + 1] = np.inf
    j = 0
    for p in range(n):
        while z[j + 1] < p:
            j += 1
        arg[p] = v[j]


@njit(cache=True, nogil=True)
def _feature_transform(feature):
    """(3, *shape) int32 index of the nearest True voxel of ``feature`` (-1: none)."""
    nx, ny, nz = feature.shape
    n = max(nx, ny, nz)
    f = np.empty(n, np.int64)
    v = np.empty(n, np.int64)
    z = np.empty(n + 1, np.float64)
    arg = np.empty(n, np.int64)
    cost = np.empty((nx, ny, nz), np.int64)
    idx = np.full((3, nx, ny, nz), -1, np.int32)
    buf = np.empty((2, n), np.int64)
    for i in range(nx):  # axis 2: the nearest feature of each line
        for j in range(ny):
            for k in range(nz):
                f[k] = 0 if feature[i, j, k] else _NONE
            _envelope(f, nz, v, z, arg)
            for k in range(nz):
                a = arg[k]
                cost[i, j, k] = _NONE if a < 0 else (k - a) * (k - a)
                if a >= 0:
                    idx[0, i, j, k], idx[1, i, j, k], idx[2, i, j, k] = i, j, a
    for i in range(nx):  # axis 1: the sites are the lines' nearest features
        for k in range(nz):
            for j in range(ny):
                f[j] = cost[i, j, k]
                buf[0, j], buf[1, j] = cost[i, j, k], idx[2, i, j, k]
            _envelope(f, ny, v, z, arg)
            for j in range(ny):
                a = arg[j]
                if a < 0:
                    continue
                cost[i, j, k] = buf[0, a] + (j - a) * (j - a)
                idx[0, i, j, k], idx[1, i, j, k], idx[2, i, j, k] = i, a, buf[1, a]
    for j in range(ny):  # axis 0: the sites are the planes' nearest features
        for k in range(nz):
            for i in range(nx):
                f[i] = cost[i, j, k]
                buf[0, i], buf[1, i] = idx[1, i, j, k], idx[2, i, j, k]
            _envelope(f, nx, v, z, arg)
            for i in range(nx):
                a = arg[i]
                if a >= 0:
                    idx[0, i, j, k], idx[1, i, j, k], idx[2, i, j, k] = a, buf[0, a], buf[1, a]
    return idx


def feature_transform(free: np.ndarray, res: float) -> tuple[np.ndarray, np.ndarray]:
    """(d, idx): metres from each voxel centre to the nearest voxel where ``free`` is False
    (float64; inf where there is none), and that voxel (3, *shape) int32 (-1: none)."""
    free = np.asarray(free, bool)
    idx = _feature_transform(~free)
    dt = (idx - np.indices(free.shape, dtype=np.int32)).astype(np.float64)
    dt *= res
    d = np.sqrt(np.add.reduce(dt * dt, axis=0))
    d[idx[0] < 0] = np.inf
    return d, idx


@njit(cache=True, nogil=True)
def label26(mask):
    """26-connected components of ``mask`` (3-D bool), numbered 1.. in raster order (int32)."""
    nx, ny, nz = mask.shape
    labels = np.zeros((nx, ny, nz), np.int32)
    stack = np.empty(nx * ny * nz, np.int64)
    n = 0
    for s in range(nx * ny * nz):
        i0, j0, k0 = s // (ny * nz), (s // nz) % ny, s % nz
        if not mask[i0, j0, k0] or labels[i0, j0, k0]:
            continue
        n += 1
        labels[i0, j0, k0] = n
        stack[0], top = s, 1
        while top:
            top -= 1
            c = stack[top]
            i, j, k = c // (ny * nz), (c // nz) % ny, c % nz
            for a in range(max(i - 1, 0), min(i + 2, nx)):
                for b in range(max(j - 1, 0), min(j + 2, ny)):
                    for e in range(max(k - 1, 0), min(k + 2, nz)):
                        if mask[a, b, e] and not labels[a, b, e]:
                            labels[a, b, e] = n
                            stack[top] = (a * ny + b) * nz + e
                            top += 1
    return labels


def interpolate(field: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Trilinear interpolation of ``field`` (3-D) at voxel coordinates u (K, 3) (voxel i's
    centre at u = i), edge values repeated beyond the centres of the outer voxels."""
    u = np.asarray(u, np.float64)
    shape = np.array(field.shape)
    lo = np.floor(u).astype(np.int64)
    frac = u - lo
    a = np.clip(lo, 0, shape - 1)
    b = np.clip(lo + 1, 0, shape - 1)
    out = np.zeros(len(u))
    for corner in range(8):
        pick = [(corner >> ax) & 1 for ax in range(3)]
        w = np.ones(len(u))
        ix = []
        for ax in range(3):
            w *= frac[:, ax] if pick[ax] else 1 - frac[:, ax]
            ix.append(b[:, ax] if pick[ax] else a[:, ax])
        out += w * field[ix[0], ix[1], ix[2]]
    return out
