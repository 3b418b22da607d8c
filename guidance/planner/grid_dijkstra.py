"""The cost-to-goal field's grid Dijkstra (numba): fresh, and repaired after costs only fell.

    grid_dijkstra(traversable, sources, res, rate) -> W    W per cell, inf where unreachable
    grid_dijkstra_decrease(W, traversable, rate, lo, hi, res)   W repaired in place in a box

26-connected steps of length res |(di, dj, dk)|, each costing its length times the mean of the
two cells' ``rate`` (heuristic.py builds the field; lpastar_update.py repairs it). Cached like
kernels.py: after editing, delete this folder's *.nbi and *.nbc.
"""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _neighbour_lengths(res):
    """Length of the step to each of the 27 neighbours (index n = 9 di + 3 dj + dk + 13)."""
    w = np.empty(27)
    for n in range(27):
        di, dj, dk = n // 9 - 1, (n // 3) % 3 - 1, n % 3 - 1
        w[n] = res * np.sqrt(di * di + dj * dj + dk * dk)
    return w


@njit(cache=True, nogil=True)
def _dijkstra_propagate(out, heap, traversable, rate, w):
    """Dijkstra's main loop over the 26-connected grid from the heapified ``heap`` of
    (cost, flat index); lowers ``out`` in place and returns it. Runs on copies padded by one
    untraversable voxel, so a neighbour is a fixed flat offset with no bounds test."""
    nx, ny, nz = traversable.shape
    T = np.zeros((nx + 2, ny + 2, nz + 2), np.bool_)
    T[1:-1, 1:-1, 1:-1] = traversable
    R = np.full((nx + 2, ny + 2, nz + 2), np.inf)
    R[1:-1, 1:-1, 1:-1] = rate
    O = np.full((nx + 2, ny + 2, nz + 2), np.inf)
    O[1:-1, 1:-1, 1:-1] = out
    sy, sz = (ny + 2) * (nz + 2), nz + 2
    off = np.empty(26, np.int64)
    wn = np.empty(26)
    m = 0
    for n in range(27):
        if n != 13:
            off[m] = (n // 9 - 1) * sy + ((n // 3) % 3 - 1) * sz + (n % 3 - 1)
            wn[m] = w[n]
            m += 1
    Tf, Rf, Of = T.ravel(), R.ravel(), O.ravel()
    pq = [(0.0, 0)]
    pq.pop()
    for d, flat in heap:
        i, j, k = flat // (ny * nz), (flat // nz) % ny, flat % nz
        pq.append((d, (i + 1) * sy + (j + 1) * sz + k + 1))
    heapq.heapify(pq)
    while len(pq) > 0:
        d, f = heapq.heappop(pq)
        if d > Of[f]:
            continue
        rf = Rf[f]
        for n in range(26):
            g = f + off[n]
            if not Tf[g]:
                continue
            nd = d + wn[n] * min(rf, Rf[g])
            if nd < Of[g]:
                Of[g] = nd
                heapq.heappush(pq, (nd, g))
    out[:, :, :] = O[1:-1, 1:-1, 1:-1]
    return out


@njit(cache=True, nogil=True)
def grid_dijkstra(traversable, sources, res, rate):
    """Cheapest 26-connected path from any source voxel over traversable voxels.

    traversable (nx, ny, nz) bool; sources (S, 3) int64; rate (nx, ny, nz) cost per metre of
    each voxel (ones: path length in m). A step between neighbours a, b costs
    |b - a| min(rate[a], rate[b]). Unreached voxels stay +inf.
    """
    nx, ny, nz = traversable.shape
    out = np.full((nx, ny, nz), np.inf)
    heap = [(0.0, 0)]
    heap.pop()
    for s in range(sources.shape[0]):
        i, j, k = sources[s, 0], sources[s, 1], sources[s, 2]
        if traversable[i, j, k] and out[i, j, k] > 0.0:
            out[i, j, k] = 0.0
            heap.append((0.0, (i * ny + j) * nz + k))
    heapq.heapify(heap)
    w = _neighbour_lengths(res)
    return _dijkstra_propagate(out, heap, traversable, rate, w)


@njit(cache=True, nogil=True)
def grid_dijkstra_decrease(out, traversable, rate, lo, hi, res):
    """Repair ``out`` (a ``grid_dijkstra`` result, in place) after the voxels in [lo, hi)
    became traversable or cheaper (never the reverse): relax every edge touching the box, then
    propagate the decreases. Equals a fresh ``grid_dijkstra`` on the new (traversable, rate)."""
    nx, ny, nz = traversable.shape
    heap = [(0.0, 0)]
    heap.pop()
    w = _neighbour_lengths(res)
    for i in range(max(lo[0] - 1, 0), min(hi[0] + 1, nx)):
        for j in range(max(lo[1] - 1, 0), min(hi[1] + 1, ny)):
            for k in range(max(lo[2] - 1, 0), min(hi[2] + 1, nz)):
                if not traversable[i, j, k]:
                    continue
                best = out[i, j, k]
                for n in range(27):
                    if n == 13:
                        continue
                    a, b, c = i + n // 9 - 1, j + (n // 3) % 3 - 1, k + n % 3 - 1
                    if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                        continue
                    if traversable[a, b, c]:
                        best = min(best, out[a, b, c] + w[n] * min(rate[i, j, k], rate[a, b, c]))
                if best < out[i, j, k]:
                    out[i, j, k] = best
                    heap.append((best, (i * ny + j) * nz + k))
    heapq.heapify(heap)
    return _dijkstra_propagate(out, heap, traversable, rate, w)
