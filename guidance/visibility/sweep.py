"""Visibility from one observer on a voxel grid by a one-pass propagation sweep (compiled).

Symbols
    free (nx, ny, nz)   bool, the voxel is not occupied
    o = (oi, oj, ok)    the observer's voxel (its centre stands for the observer)
    V (nx, ny, nz)      float32 visibility in [0, 1]: 1 seen, 0 hidden, between near shadow edges

The rule (Tsai, Cheng, Osher, Burchard, Sapiro 2004, "visibility as a hyperbolic PDE"; Ibrahim
et al., ICRA 2024, in 3D): space splits into six pyramids by the dominant axis of the offset
d = (i, j, k) - o. In the +x pyramid (d_x = n >= |d_y|, |d_z|) the segment from voxel (i, j, k)
to the observer crosses the plane i - 1 at (j - d_y / n, k - d_z / n), between the four voxels
(i-1, j|j-s_y, k|k-s_z); V there is their bilinear interpolation, and

    V[i, j, k] = free[i, j, k] * sum of the four weights (1-a|a)(1-b|b) times V in plane i - 1,
    a = |d_y| / n, b = |d_z| / n, s = sign(d).

A voxel depends only on the plane one step nearer the observer, so sweeping the planes
n = 1, 2, ... away from it computes every voxel once: O(voxels). Where the pyramid slice of the
plane ends (|d_y| = n), the neighbour beyond it carries weight 1 - a = 0, so each closed pyramid
is self-contained and ties (|d_x| = |d_y|) get the same value from both pyramids.

Departures. The observer is snapped to its voxel centre (up to half a voxel of error in the
eye's position); an observer outside the grid is refused (the sweep needs its voxel). The
interpolation smears shadow edges with distance: the field is soft there, and "seen" is
V >= 0.5 (the level set Tsai et al. threshold).

Numba's on-disk cache keys on this file only (see guidance/planner/kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _sweep_pyramid(V, free, oi, oj, ok, s):
    """Fill the pyramid along axis 0 of the (possibly transposed) views, direction s = +-1."""
    nx, ny, nz = V.shape
    last = nx - 1 - oi if s > 0 else oi
    for n in range(1, last + 1):
        i = oi + s * n
        ip = i - s
        inv = 1.0 / n
        j0, j1 = max(0, oj - n), min(ny - 1, oj + n)
        k0, k1 = max(0, ok - n), min(nz - 1, ok + n)
        for j in range(j0, j1 + 1):
            dy = j - oj
            a = abs(dy) * inv
            jn = j - 1 if dy > 0 else (j + 1 if dy < 0 else j)
            for k in range(k0, k1 + 1):
                if not free[i, j, k]:
                    V[i, j, k] = 0.0
                    continue
                dz = k - ok
                b = abs(dz) * inv
                kn = k - 1 if dz > 0 else (k + 1 if dz < 0 else k)
                V[i, j, k] = (1.0 - a) * ((1.0 - b) * V[ip, j, k] + b * V[ip, j, kn]) + a * (
                    (1.0 - b) * V[ip, jn, k] + b * V[ip, jn, kn]
                )


@njit(cache=True)
def sweep_visibility(free, oi, oj, ok):
    """V (float32, shape of ``free``) seen from voxel (oi, oj, ok), which must be in the grid."""
    V = np.zeros(free.shape, dtype=np.float32)
    V[oi, oj, ok] = 1.0
    for s in (1, -1):
        _sweep_pyramid(V, free, oi, oj, ok, s)
        _sweep_pyramid(V.transpose(1, 0, 2), free.transpose(1, 0, 2), oj, oi, ok, s)
        _sweep_pyramid(V.transpose(2, 0, 1), free.transpose(2, 0, 1), ok, oi, oj, s)
    return V
