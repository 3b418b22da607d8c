"""Visibility from one observer on a voxel grid by a one-pass propagation sweep (compiled).

Symbols (voxel units: u = (p - origin) / resolution; voxel (i, j, k) has its centre at
(i, j, k) + 0.5)
    free (nx, ny, nz)   bool, the voxel is not occupied
    u = (u0, u1, u2)    the observer's eye, anywhere inside its voxel o = floor(u)
    D = c - u           a voxel centre's offset from the eye
    V (nx, ny, nz)      float32 visibility in [0, 1]: 1 seen, 0 hidden, between near shadow edges

The rule (Tsai, Cheng, Osher, Burchard, Sapiro 2004, "visibility as a hyperbolic PDE"; Ibrahim
et al., ICRA 2024, in 3D): along the voxel's dominant axis a (|D_a| largest), the segment from
its centre to the eye crosses the plane of centres one step nearer at lateral offsets
t_b = D_b / |D_a| (|t_b| <= 1) toward the eye, between four voxels of that plane; V there is
their bilinear interpolation, and

    V[c] = free[c] * sum over the four of (1 - |t_b| | |t_b|) (1 - |t_c| | |t_c|) V[neighbour].

Order. Voxels are swept in Chebyshev shells n = max |c - o| around the eye's voxel: a voxel
with one axis at |c - o|_a = n (a face of the shell) depends only on shell n - 1; one with two
or three (an edge or a corner, where the dominant axis is chosen by the true offsets) also on
faces, resp. edges, of shell n. So each shell does faces, then edges, then corners; every
voxel is computed once, O(voxels). The 27 voxels around the eye are seen when free (their
crossings would fall on the eye's own plane, which has no values yet).

Departures. An observer outside the grid is refused (the sweep starts from its voxel). The
interpolation smears shadow edges with distance: the field is soft there, and "seen" is
V >= 0.5 (the level set Tsai et al. threshold).

Numba's on-disk cache keys on this file only (see guidance/planner/kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _lateral(D, inv):
    """(weight, step) of a lateral axis: the crossing lies |D inv| voxels toward the eye
    (inv = 1 / |D_a|)."""
    t = D * inv
    if t > 0.0:
        return min(t, 1.0), 1
    if t < 0.0:
        return min(-t, 1.0), -1
    return 0.0, 0


@njit(cache=True, inline="always")
def _cell(V, free, i, j, k, a, u0, u1, u2):
    """V at voxel (i, j, k) from the plane one step nearer the eye along axis a."""
    if not free[i, j, k]:
        V[i, j, k] = 0.0
        return
    D0, D1, D2 = i + 0.5 - u0, j + 0.5 - u1, k + 0.5 - u2
    if a == 0:
        inv = 1.0 / abs(D0)
        wb, sb = _lateral(D1, inv)
        wc, sc = _lateral(D2, inv)
        p = i - (1 if D0 > 0 else -1)
        lo = (1 - wc) * V[p, j, k] + wc * V[p, j, k - sc]
        hi = (1 - wc) * V[p, j - sb, k] + wc * V[p, j - sb, k - sc]
    elif a == 1:
        inv = 1.0 / abs(D1)
        wb, sb = _lateral(D0, inv)
        wc, sc = _lateral(D2, inv)
        p = j - (1 if D1 > 0 else -1)
        lo = (1 - wc) * V[i, p, k] + wc * V[i, p, k - sc]
        hi = (1 - wc) * V[i - sb, p, k] + wc * V[i - sb, p, k - sc]
    else:
        inv = 1.0 / abs(D2)
        wb, sb = _lateral(D0, inv)
        wc, sc = _lateral(D1, inv)
        p = k - (1 if D2 > 0 else -1)
        lo = (1 - wc) * V[i, j, p] + wc * V[i, j - sc, p]
        hi = (1 - wc) * V[i - sb, j, p] + wc * V[i - sb, j - sc, p]
    V[i, j, k] = (1 - wb) * lo + wb * hi


@njit(cache=True, inline="always")
def _weights(w, st, lo, hi, u, inv):
    """_lateral of every voxel lo..hi of one lateral axis of a face (inv = 1 / |D_a| is the
    face's): the weights depend on that axis's index only."""
    for c in range(lo, hi + 1):
        w[c], st[c] = _lateral(c + 0.5 - u, inv)


@njit(cache=True, inline="always")
def _face(V, free, f, p, a, b0, b1, c0, c1, wb, sb, wc, sc):
    """_cell over the face at index f of axis a (lateral axes b < c, ranges b0..b1, c0..c1),
    from the plane p one step nearer the eye; the same arithmetic, hoisted."""
    for b in range(b0, b1 + 1):
        w, t = wb[b], sb[b]
        for c in range(c0, c1 + 1):
            u, q = wc[c], sc[c]
            if a == 0:
                if not free[f, b, c]:
                    V[f, b, c] = 0.0
                    continue
                lo = (1 - u) * V[p, b, c] + u * V[p, b, c - q]
                hi = (1 - u) * V[p, b - t, c] + u * V[p, b - t, c - q]
                V[f, b, c] = (1 - w) * lo + w * hi
            elif a == 1:
                if not free[b, f, c]:
                    V[b, f, c] = 0.0
                    continue
                lo = (1 - u) * V[b, p, c] + u * V[b, p, c - q]
                hi = (1 - u) * V[b - t, p, c] + u * V[b - t, p, c - q]
                V[b, f, c] = (1 - w) * lo + w * hi
            else:
                if not free[b, c, f]:
                    V[b, c, f] = 0.0
                    continue
                lo = (1 - u) * V[b, c, p] + u * V[b, c - q, p]
                hi = (1 - u) * V[b - t, c, p] + u * V[b - t, c - q, p]
                V[b, c, f] = (1 - w) * lo + w * hi


@njit(cache=True, inline="always")
def _dominant(i, j, k, u0, u1, u2, t0, t1, t2):
    """Among the tied axes (t0, t1, t2), the one with the largest true offset."""
    best, a = -1.0, 0
    if t0 and abs(i + 0.5 - u0) > best:
        best, a = abs(i + 0.5 - u0), 0
    if t1 and abs(j + 0.5 - u1) > best:
        best, a = abs(j + 0.5 - u1), 1
    if t2 and abs(k + 0.5 - u2) > best:
        a = 2
    return a


@njit(cache=True, nogil=True)  # nogil: a plan worker computes fields beside the tick
def sweep_visibility(free, u0, u1, u2):
    """V (float32, shape of ``free``) seen from the eye u (voxel units), inside the grid."""
    nx, ny, nz = free.shape
    oi, oj, ok = int(np.floor(u0)), int(np.floor(u1)), int(np.floor(u2))
    V = np.zeros(free.shape, dtype=np.float32)
    for i in range(max(oi - 1, 0), min(oi + 2, nx)):
        for j in range(max(oj - 1, 0), min(oj + 2, ny)):
            for k in range(max(ok - 1, 0), min(ok + 2, nz)):
                V[i, j, k] = 1.0 if free[i, j, k] else 0.0
    V[oi, oj, ok] = 1.0
    m = max(nx, ny, nz)
    w0, w1, w2 = np.empty(m), np.empty(m), np.empty(m)  # a face's lateral weights and steps
    s0, s1, s2 = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64)
    last = max(oi, nx - 1 - oi, oj, ny - 1 - oj, ok, nz - 1 - ok)
    for n in range(2, last + 1):
        i0, i1 = max(oi - n + 1, 0), min(oi + n - 1, nx - 1)
        j0, j1 = max(oj - n + 1, 0), min(oj + n - 1, ny - 1)
        k0, k1 = max(ok - n + 1, 0), min(ok + n - 1, nz - 1)
        for s in (-1, 1):  # faces: one axis at distance n
            i, j, k = oi + s * n, oj + s * n, ok + s * n
            if 0 <= i < nx:
                inv = 1.0 / abs(i + 0.5 - u0)
                _weights(w1, s1, j0, j1, u1, inv)
                _weights(w2, s2, k0, k1, u2, inv)
                _face(V, free, i, i - s, 0, j0, j1, k0, k1, w1, s1, w2, s2)
            if 0 <= j < ny:
                inv = 1.0 / abs(j + 0.5 - u1)
                _weights(w0, s0, i0, i1, u0, inv)
                _weights(w2, s2, k0, k1, u2, inv)
                _face(V, free, j, j - s, 1, i0, i1, k0, k1, w0, s0, w2, s2)
            if 0 <= k < nz:
                inv = 1.0 / abs(k + 0.5 - u2)
                _weights(w0, s0, i0, i1, u0, inv)
                _weights(w1, s1, j0, j1, u1, inv)
                _face(V, free, k, k - s, 2, i0, i1, j0, j1, w0, s0, w1, s1)
        for s in (-1, 1):  # edges: two axes at distance n
            for r in (-1, 1):
                i, j, k = oi + s * n, oj + r * n, ok + r * n
                if 0 <= i < nx and 0 <= j < ny:
                    for kk in range(k0, k1 + 1):
                        a = _dominant(i, j, kk, u0, u1, u2, True, True, False)
                        _cell(V, free, i, j, kk, a, u0, u1, u2)
                if 0 <= i < nx and 0 <= k < nz:
                    for jj in range(j0, j1 + 1):
                        a = _dominant(i, jj, k, u0, u1, u2, True, False, True)
                        _cell(V, free, i, jj, k, a, u0, u1, u2)
                j, k = oj + s * n, ok + r * n
                if 0 <= j < ny and 0 <= k < nz:
                    for ii in range(i0, i1 + 1):
                        a = _dominant(ii, j, k, u0, u1, u2, False, True, True)
                        _cell(V, free, ii, j, k, a, u0, u1, u2)
        for s in (-1, 1):  # corners: three axes at distance n
            for r in (-1, 1):
                for q in (-1, 1):
                    i, j, k = oi + s * n, oj + r * n, ok + q * n
                    if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
                        a = _dominant(i, j, k, u0, u1, u2, True, True, True)
                        _cell(V, free, i, j, k, a, u0, u1, u2)
    return V
