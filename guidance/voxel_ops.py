"""Voxel-grid operations the map and the planner need, without scipy.ndimage (the distance
transform is guidance/edt.py's).

    label26(mask) -> labels         26-connected components of ``mask``, numbered 1.. in
                                    raster order of their first voxel (0 outside), as
                                    scipy.ndimage.label(mask, structure=ones((3, 3, 3)))[0]
    interpolate(field, u) -> values trilinear interpolation at voxel coordinates u (K, 3),
                                    the edges repeated (map_coordinates(order=1,
                                    mode="nearest")); the planner's compiled twin is
                                    guidance.planner.kernels.trilinear_in

Why our own: importing scipy.ndimage costs ~0.25 s (scipy 1.17 parses ~170 docstrings at
import), a quarter of a one-shot ``tacguide plan``; these and the transform are all the plan
path used (docs/decisions.md, "One-shot start-up, second pass"). The transform was a Felzenszwalb-
Huttenlocher one here; guidance/edt.py's (scipy's own algorithm, bit for bit, indices too)
replaced it when both landed.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
