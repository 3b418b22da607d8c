"""Exact line of sight on a voxel grid (Amanatides and Woo, "A fast voxel traversal algorithm
for ray tracing", 1987): the test oracle of the sweep (sweep.py), and the ball checks.

Coordinates are in voxel units: u = (p - origin) / resolution, voxel (i, j, k) spans
[i, i+1) x [j, j+1) x [k, k+1). A segment from a to b is clear when no occupied voxel other than
a's own is touched on the way to b's voxel. Voxels are closed cubes: where the segment crosses
an edge or a corner exactly (a tie between axes), every voxel sharing it is checked, so a
diagonal wall of voxels that touch only along edges does not leak.

Cost: one step per voxel boundary crossed, O(|b - a|) per segment; ``exact_visibility`` casts
one segment per free voxel (about 0.1-0.3 s on the L-wall cage grid, on numba's threads).
``segment_clear_leaping`` gives the same answers in about a seventh of the steps, leaping over
free space by the map's distance field and over the last stretch before b by dist[b], the voxel
tracked by its flat index (``refine_bits``: the sweep's shadow edges as bits, 4-19 k segments,
about 70-150 ns each, 1-2 ms on the L-wall cage; docs/decisions.md "Visibility field with
margin").

Numba's on-disk cache keys on this file only (see guidance/planner/kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from guidance.errors import InvalidInputError

_TIE = 1e-12  # crossings closer than this (in segment parameter) are one crossing
_LEAP = 1.0  # voxels: shorter leaps are not taken (0.5-3 measured alike)
_LEAP_SLACK = 1e-3  # voxels kept short of reach: float32 distances, rounding of the leap
_SQRT3 = np.sqrt(3.0)
# a power of two's exponent: (2^n * _DEBRUIJN) >> 58 is distinct for n = 0..63 (a de Bruijn
# sequence), _DEBRUIJN_INDEX maps it back to n
_DEBRUIJN = np.uint64(0x03F79D71B4CB0A89)
_DEBRUIJN_INDEX = np.zeros(64, dtype=np.int64)
for _n in range(64):
    _DEBRUIJN_INDEX[((1 << _n) * 0x03F79D71B4CB0A89 % (1 << 64)) >> 58] = _n


@njit(cache=True, inline="always")
def _occupied_at(occ, i, j, k):
    nx, ny, nz = occ.shape
    if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
        return False  # outside the grid nothing blocks
    return occ[i, j, k]


@njit(cache=True, inline="always")
def _axis(a, b, c):
    """(step, t_max, t_delta) of one axis of the segment a -> b from voxel c."""
    d = b - a
    if d > 0:
        return 1, (c + 1 - a) / d, 1.0 / d
    if d < 0:
        return -1, (a - c) / -d, -1.0 / d
    return 0, np.inf, np.inf


@njit(cache=True, inline="always")
def _axis_once(a, b, c):
    """_axis with one division (the crossing by t_delta): equal up to rounding."""
    d = b - a
    if d > 0:
        inv = 1.0 / d
        return 1, (c + 1 - a) * inv, inv
    if d < 0:
        inv = -1.0 / d
        return -1, (a - c) * inv, inv
    return 0, np.inf, np.inf


@njit(cache=True, inline="always")
def _land(a, b, s, c, m, d, t):
    """(voxel, next crossing) of one axis after a leap to parameter t: stepped for a few
    crossings, from floor() for more."""
    if t - m > 4.0 * d:
        c = int(np.floor(a + t * (b - a)))
        return c, (c + 1 - a if s > 0 else a - c) * d  # _axis's crossing, d = 1 / |b - a|
    while m < t:
        c += s
        m += d
    return c, m


@njit(cache=True, inline="always")
def _edge_blocked(occ, c0, c1, c2, s0, s1, s2, q0, q1, q2, e0, e1, e2):
    """At an edge or corner crossing (two or three q): some voxel sharing it, other than the
    current one and b's, is occupied."""
    for n0 in range(2 if q0 else 1):
        for n1 in range(2 if q1 else 1):
            for n2 in range(2 if q2 else 1):
                if n0 + n1 + n2 == 0:
                    continue
                i, j, k = c0 + n0 * s0, c1 + n1 * s1, c2 + n2 * s2
                if i == e0 and j == e1 and k == e2:
                    continue
                if _occupied_at(occ, i, j, k):
                    return True
    return False


@njit(cache=True, inline="always")
def _cross(c, m, s, d, q):
    """(voxel, next crossing) of one axis after a crossing that steps it when q."""
    return (c + s, m + d) if q else (c, m)


@njit(cache=True, inline="always")
def _clear(occ, a0, a1, a2, b0, b1, b2):
    """segment_clear: Amanatides-Woo, one step per voxel boundary crossed."""
    c0, c1, c2 = int(np.floor(a0)), int(np.floor(a1)), int(np.floor(a2))
    e0, e1, e2 = int(np.floor(b0)), int(np.floor(b1)), int(np.floor(b2))
    s0, m0, d0 = _axis(a0, b0, c0)
    s1, m1, d1 = _axis(a1, b1, c1)
    s2, m2, d2 = _axis(a2, b2, c2)
    budget = 2 * (abs(e0 - c0) + abs(e1 - c1) + abs(e2 - c2)) + 6
    for _ in range(budget):
        if c0 == e0 and c1 == e1 and c2 == e2:
            return True
        t = min(m0, min(m1, m2))
        if t > 1.0 + _TIE:
            return True  # b lies in the current voxel up to rounding
        q0, q1, q2 = m0 - t <= _TIE, m1 - t <= _TIE, m2 - t <= _TIE
        if q0 + q1 + q2 == 1:  # a face: the one voxel beyond it
            i, j, k = c0 + q0 * s0, c1 + q1 * s1, c2 + q2 * s2
            if not (i == e0 and j == e1 and k == e2) and _occupied_at(occ, i, j, k):
                return False
        elif _edge_blocked(occ, c0, c1, c2, s0, s1, s2, q0, q1, q2, e0, e1, e2):
            return False
        c0, m0 = _cross(c0, m0, s0, d0, q0)
        c1, m1 = _cross(c1, m1, s1, d1, q1)
        c2, m2 = _cross(c2, m2, s2, d2, q2)
    return c0 == e0 and c1 == e1 and c2 == e2


@njit(cache=True, inline="always")
def _leaping(occ, occf, distf, scale, r0, a0, a1, a2, b0, b1, b2):
    """segment_clear_leaping on occ and its flat views occf, distf (C order): _clear's
    crossings, the voxel tracked by its flat index f, leaping where dist allows."""
    nx, ny, nz = occ.shape
    st0, st1 = ny * nz, nz
    c0, c1, c2 = int(np.floor(a0)), int(np.floor(a1)), int(np.floor(a2))
    e0, e1, e2 = int(np.floor(b0)), int(np.floor(b1)), int(np.floor(b2))
    fe = e0 * st0 + e1 * st1 + e2
    s0, m0, d0 = _axis_once(a0, b0, c0)
    s1, m1, d1 = _axis_once(a1, b1, c1)
    s2, m2, d2 = _axis_once(a2, b2, c2)
    per = 1.0 / np.sqrt((b0 - a0) ** 2 + (b1 - a1) ** 2 + (b2 - a2) ** 2)  # t per voxel
    # the last stretch, within dist[b] - half a diagonal of b, touches no occupied cube
    t_end = 1.0 - (distf[fe] * scale - 0.5 * _SQRT3 - _LEAP_SLACK) * per
    t_now = 0.0  # the parameter where the segment entered voxel c
    budget = 2 * (abs(e0 - c0) + abs(e1 - c1) + abs(e2 - c2)) + 6
    if r0 > _LEAP:  # the open ball of radius r0 around a is free
        t_now = (r0 - _LEAP_SLACK) * per
        if t_now >= t_end:
            return True
        c0, m0 = _land(a0, b0, s0, c0, m0, d0, t_now)
        c1, m1 = _land(a1, b1, s1, c1, m1, d1, t_now)
        c2, m2 = _land(a2, b2, s2, c2, m2, d2, t_now)
    f = c0 * st0 + c1 * st1 + c2
    g0, g1, g2 = s0 * st0, s1 * st1, s2  # flat steps
    for _ in range(budget):
        if f == fe:
            return True
        reach = distf[f] * scale - _SQRT3
        if reach > _LEAP:
            # the open ball of radius reach around any point of voxel c is free: leap inside it
            t_now += (reach - _LEAP_SLACK) * per
            if t_now >= t_end:
                return True
            c0, m0 = _land(a0, b0, s0, c0, m0, d0, t_now)
            c1, m1 = _land(a1, b1, s1, c1, m1, d1, t_now)
            c2, m2 = _land(a2, b2, s2, c2, m2, d2, t_now)
            f = c0 * st0 + c1 * st1 + c2
            continue
        t = min(m0, min(m1, m2))
        if t > 1.0 + _TIE:
            return True  # b lies in the current voxel up to rounding
        q0, q1, q2 = m0 - t <= _TIE, m1 - t <= _TIE, m2 - t <= _TIE
        if q0 + q1 + q2 == 1:  # a face: the one voxel beyond it (inside: a and b are)
            if q0:
                c0 += s0
                m0 += d0
                f += g0
            elif q1:
                c1 += s1
                m1 += d1
                f += g1
            else:
                c2 += s2
                m2 += d2
                f += g2
            if f != fe and occf[f]:
                return False
        else:
            if _edge_blocked(occ, c0, c1, c2, s0, s1, s2, q0, q1, q2, e0, e1, e2):
                return False
            c0, m0 = _cross(c0, m0, s0, d0, q0)
            c1, m1 = _cross(c1, m1, s1, d1, q1)
            c2, m2 = _cross(c2, m2, s2, d2, q2)
            f = c0 * st0 + c1 * st1 + c2
        t_now = t
    return f == fe


@njit(cache=True, nogil=True)
def segment_clear(occ, a0, a1, a2, b0, b1, b2):
    """True when the segment a -> b (voxel units) touches no occupied voxel but a's own."""
    return _clear(occ, a0, a1, a2, b0, b1, b2)


@njit(cache=True, nogil=True)
def segment_clear_leaping(occ, dist, scale, r0, a0, a1, a2, b0, b1, b2):
    """segment_clear, the same answer in fewer steps. dist (float32, the map's distance field:
    voxel centre to the nearest occupied voxel centre, in units of 1 / scale): every point of
    voxel c is at least reach = dist[c] * scale - sqrt(3) voxels from every occupied voxel
    (half a diagonal for the point's place in c, half for the occupied voxel's extent), so
    where reach exceeds _LEAP the segment leaps reach ahead instead of stepping voxel by
    voxel: what it leaps over touches nothing occupied. It starts with a leap of r0 (voxels,
    ``clearance(occ, a)`` or less: no occupied voxel is nearer a), the same for every segment
    from one eye. a and b lie inside the grid (its voxels are indexed unchecked)."""
    nx, ny, nz = occ.shape
    for x, n in ((a0, nx), (a1, ny), (a2, nz), (b0, nx), (b1, ny), (b2, nz)):
        if not 0.0 <= x < n:
            raise InvalidInputError("segment_clear_leaping: a segment end lies outside the grid")
    return _leaping(occ, occ.ravel(), dist.ravel(), scale, r0, a0, a1, a2, b0, b1, b2)


@njit(cache=True, nogil=True)
def clearance(occ, dist, scale, a0, a1, a2):
    """Distance (voxels) from the point a to the nearest occupied voxel (closed cubes), exact
    up to 8 voxels (a scan around a), else the distance field's bound: the first leap of
    every segment cast from a."""
    nx, ny, nz = occ.shape
    i, j, k = int(np.floor(a0)), int(np.floor(a1)), int(np.floor(a2))
    D = dist[i, j, k] * scale
    if D > 8.0:
        return D - _SQRT3
    w = int(np.ceil(D)) + 2  # the nearest occupied centre is D from a's centre
    best = np.inf
    for p in range(max(i - w, 0), min(i + w + 1, nx)):
        g0 = max(p - a0, 0.0, a0 - p - 1.0)
        for q in range(max(j - w, 0), min(j + w + 1, ny)):
            g1 = max(q - a1, 0.0, a1 - q - 1.0)
            for r in range(max(k - w, 0), min(k + w + 1, nz)):
                if occ[p, q, r]:
                    g2 = max(r - a2, 0.0, a2 - r - 1.0)
                    best = min(best, np.sqrt(g0 * g0 + g1 * g1 + g2 * g2))
    return best


@njit(cache=True, nogil=True, parallel=True)
def exact_visibility(occ, o0, o1, o2):
    """Per voxel (float32): 1 when its centre is in sight of the point o (voxel units), 0 when
    it is occupied or hidden. Voxels are independent, so the threads do not change values."""
    nx, ny, nz = occ.shape
    V = np.zeros(occ.shape, dtype=np.float32)
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if not occ[i, j, k] and segment_clear(occ, o0, o1, o2, i + 0.5, j + 0.5, k + 0.5):
                    V[i, j, k] = 1.0
    return V


@njit(cache=True, nogil=True)
def points_visible(occ, o0, o1, o2, pts):
    """Per point of pts (K, 3), voxel units: the segment from o to it is clear."""
    out = np.zeros(pts.shape[0], dtype=np.bool_)
    for n in range(pts.shape[0]):
        out[n] = segment_clear(occ, o0, o1, o2, pts[n, 0], pts[n, 1], pts[n, 2])
    return out


@njit(cache=True, nogil=True)
def refine_bits(V, occ, dist, scale, o0, o1, o2, lo, hi, level):
    """The sweep's field V made 0 / 1, as bits (uint64 (nx, ny, words), ball.py's layout: bit
    k % 64 of word k // 64 of column (i, j) is voxel (i, j, k)): every free voxel whose value
    lies strictly between lo and hi gets the exact answer for its centre (by
    ``segment_clear_leaping`` over the map's distance field ``dist``, in units of 1 / scale),
    every other voxel V >= level; and the number of voxels cast."""
    nx, ny, nz = V.shape
    nw = (nz + 63) // 64
    bits = np.empty((nx, ny, nw), dtype=np.uint64)
    r0 = clearance(occ, dist, scale, o0, o1, o2)
    occf, distf = occ.ravel(), dist.ravel()
    cast = 0
    for i in range(nx):
        for j in range(ny):
            for w in range(nw):
                word = np.uint64(0)  # the sweep's "seen", then the band: branch-free loops
                for b in range(min(64, nz - 64 * w)):
                    word |= np.uint64(V[i, j, 64 * w + b] >= level) << np.uint64(b)
                band = np.uint64(0)
                for b in range(min(64, nz - 64 * w)):
                    v, k = V[i, j, 64 * w + b], 64 * w + b
                    band |= np.uint64((v > lo) & (v < hi) & (not occ[i, j, k])) << np.uint64(b)
                while band:  # then the exact answer there, lowest bit first
                    bit = band & (~band + np.uint64(1))
                    band ^= bit
                    k = 64 * w + _DEBRUIJN_INDEX[(bit * _DEBRUIJN) >> np.uint64(58)]
                    if _leaping(occ, occf, distf, scale, r0, o0, o1, o2, i + 0.5, j + 0.5, k + 0.5):
                        word |= bit
                    else:
                        word &= ~bit
                    cast += 1
                bits[i, j, w] = word
    return bits, cast
