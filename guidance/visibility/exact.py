"""Exact line of sight on a voxel grid (Amanatides and Woo, "A fast voxel traversal algorithm
for ray tracing", 1987): the test oracle of the sweep (sweep.py), and the ball checks.

Coordinates are in voxel units: u = (p - origin) / resolution, voxel (i, j, k) spans
[i, i+1) x [j, j+1) x [k, k+1). A segment from a to b is clear when no occupied voxel other than
a's own is touched on the way to b's voxel. Voxels are closed cubes: where the segment crosses
an edge or a corner exactly (a tie between axes), every voxel sharing it is checked, so a
diagonal wall of voxels that touch only along edges does not leak.

Cost: one step per voxel boundary crossed, O(|b - a|) per segment; ``exact_visibility`` casts
one segment per free voxel (about 0.1-0.3 s on the L-wall cage grid).

Numba's on-disk cache keys on this file only (see guidance/planner/kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_TIE = 1e-12  # crossings closer than this (in segment parameter) are one crossing


@njit(cache=True)
def _occupied_at(occ, i, j, k):
    nx, ny, nz = occ.shape
    if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
        return False  # outside the grid nothing blocks
    return occ[i, j, k]


@njit(cache=True)
def segment_clear(occ, a0, a1, a2, b0, b1, b2):
    """True when the segment a -> b (voxel units) touches no occupied voxel but a's own."""
    c = np.array([np.floor(a0), np.floor(a1), np.floor(a2)], dtype=np.int64)
    end = np.array([np.floor(b0), np.floor(b1), np.floor(b2)], dtype=np.int64)
    d = np.array([b0 - a0, b1 - a1, b2 - a2])
    start = np.array([a0, a1, a2])
    step = np.zeros(3, dtype=np.int64)
    t_max = np.full(3, np.inf)
    t_delta = np.full(3, np.inf)
    for ax in range(3):
        if d[ax] > 0:
            step[ax] = 1
            t_max[ax] = (c[ax] + 1 - start[ax]) / d[ax]
            t_delta[ax] = 1.0 / d[ax]
        elif d[ax] < 0:
            step[ax] = -1
            t_max[ax] = (start[ax] - c[ax]) / -d[ax]
            t_delta[ax] = -1.0 / d[ax]
    budget = abs(end[0] - c[0]) + abs(end[1] - c[1]) + abs(end[2] - c[2]) + 3
    for _ in range(budget):
        if c[0] == end[0] and c[1] == end[1] and c[2] == end[2]:
            return True
        t = min(t_max[0], min(t_max[1], t_max[2]))
        if t > 1.0 + _TIE:
            return True  # b lies in the current voxel up to rounding
        tied0 = t_max[0] - t <= _TIE
        tied1 = t_max[1] - t <= _TIE
        tied2 = t_max[2] - t <= _TIE
        # every voxel sharing the crossed face, edge or corner, nearer ones first
        for m0 in range(2 if tied0 else 1):
            for m1 in range(2 if tied1 else 1):
                for m2 in range(2 if tied2 else 1):
                    if m0 + m1 + m2 == 0:
                        continue
                    i = c[0] + m0 * step[0]
                    j = c[1] + m1 * step[1]
                    k = c[2] + m2 * step[2]
                    if i == end[0] and j == end[1] and k == end[2]:
                        continue
                    if _occupied_at(occ, i, j, k):
                        return False
        if tied0:
            c[0] += step[0]
            t_max[0] += t_delta[0]
        if tied1:
            c[1] += step[1]
            t_max[1] += t_delta[1]
        if tied2:
            c[2] += step[2]
            t_max[2] += t_delta[2]
    return c[0] == end[0] and c[1] == end[1] and c[2] == end[2]


@njit(cache=True)
def exact_visibility(occ, o0, o1, o2):
    """Per voxel (float32): 1 when its centre is in sight of the point o (voxel units), 0 when
    it is occupied or hidden."""
    nx, ny, nz = occ.shape
    V = np.zeros(occ.shape, dtype=np.float32)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not occ[i, j, k] and segment_clear(occ, o0, o1, o2, i + 0.5, j + 0.5, k + 0.5):
                    V[i, j, k] = 1.0
    return V


@njit(cache=True)
def points_visible(occ, o0, o1, o2, pts):
    """Per point of pts (K, 3), voxel units: the segment from o to it is clear."""
    out = np.zeros(pts.shape[0], dtype=np.bool_)
    for n in range(pts.shape[0]):
        out[n] = segment_clear(occ, o0, o1, o2, pts[n, 0], pts[n, 1], pts[n, 2])
    return out


@njit(cache=True)
def refine_band(V, occ, o0, o1, o2, lo, hi):
    """V (float32, the sweep's field) with every free voxel whose value lies strictly between
    lo and hi replaced by the exact answer for its centre (1 seen, 0 hidden), in place; the
    number of voxels cast."""
    nx, ny, nz = V.shape
    cast = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                v = V[i, j, k]
                if lo < v < hi and not occ[i, j, k]:
                    seen = segment_clear(occ, o0, o1, o2, i + 0.5, j + 0.5, k + 0.5)
                    V[i, j, k] = 1.0 if seen else 0.0
                    cast += 1
    return cast
