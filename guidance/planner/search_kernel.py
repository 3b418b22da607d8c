"""The A* loop in numba: open list (heapq), g and parent maps, expansions through kernels.expand.

Python overhead per expansion (a heap pop, 27 dict look-ups and pushes, list building) was
about as large as the edge kernel itself, so the whole loop runs compiled. It runs in chunks of
``n_max`` expansions and returns to the caller in between: the caller (astar.py) owns the
clock and the time cap, and the typed containers carry the search state across chunks.

The open list is a binary heap on parallel arrays (f = g + epsilon h, -g, tie, node, goal
flag), so nothing is converted between Python and numba between chunks. With the effort tables
(``ip.effort``) f = g + h + (epsilon - 1) h_field: h = max(h_field, W_x + D)
(kernels.effort_bound) is not inflated beyond the field's h_field, and the result stays within
epsilon of the optimum (h_field <= h <= h*; astar.py caps epsilon there). Status codes: RUNNING
(chunk done), FOUND (goal popped; ``out[0]`` is the goal node), EMPTY (open list exhausted),
GROW (the heap arrays are full).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.typed import Dict

from guidance.planner.kernels import expand, expand_key, heuristic_at, key_position

RUNNING, FOUND, EMPTY, GROW = 0, 1, 2, 3
START = -2
_PARENT = types.UniTuple(types.int64, 2)


@njit(cache=True, nogil=True)
def _less(hf, hg, ht, a, b):
    if hf[a] != hf[b]:
        return hf[a] < hf[b]
    if hg[a] != hg[b]:
        return hg[a] < hg[b]
    return ht[a] < ht[b]


@njit(cache=True, nogil=True)
def _swap(arrs_f, arrs_i, a, b):
    for x in arrs_f:
        x[a], x[b] = x[b], x[a]
    for y in arrs_i:
        y[a], y[b] = y[b], y[a]


@njit(cache=True, nogil=True)
def heap_push(hf, hg, ht, hk, hq, size, f, negg, tie, key, goal):
    """Push onto the array heap of ``size`` entries (capacity checked by the caller)."""
    i = size
    hf[i], hg[i], ht[i], hk[i], hq[i] = f, negg, tie, key, goal
    while i > 0:
        p = (i - 1) // 2
        if _less(hf, hg, ht, i, p):
            _swap((hf, hg), (ht, hk, hq), i, p)
            i = p
        else:
            break
    return size + 1


@njit(cache=True, nogil=True)
def heap_sift_down(hf, hg, ht, hk, hq, i, size):
    """Move entry i down the array heap of ``size`` entries until both children are larger."""
    while True:
        a, b = 2 * i + 1, 2 * i + 2
        m = i
        if a < size and _less(hf, hg, ht, a, m):
            m = a
        if b < size and _less(hf, hg, ht, b, m):
            m = b
        if m == i:
            return
        _swap((hf, hg), (ht, hk, hq), i, m)
        i = m


@njit(cache=True, nogil=True)
def heap_pop(hf, hg, ht, hk, hq, size):
    """Move the smallest entry to index size - 1 and restore the heap on the rest."""
    last = size - 1
    _swap((hf, hg), (ht, hk, hq), 0, last)
    heap_sift_down(hf, hg, ht, hk, hq, 0, last)
    return last


@njit(cache=True, nogil=True)
def astar_init(start_key):
    g = Dict.empty(key_type=types.int64, value_type=types.float64)
    parent = Dict.empty(key_type=types.int64, value_type=_PARENT)
    g[start_key] = 0.0
    return g, parent


@njit(cache=True, nogil=True)
def astar_run(
    g,
    parent,
    hf,
    hg,
    ht,
    hk,
    hq,
    state,
    out,
    n_max,
    eps,
    start_p,
    start_v,
    start_a,
    start_u,
    U,
    fp,
    ip,
    geo,
    dist,
    cover,
    rate,
    field,
    tube,
    effort,
):
    """Run up to ``n_max`` expansions on the array heap (hf f, hg -g, ht tie, hk node, hq goal
    flag). state = [heap size, expansions, generated, tie]. Returns a status code, or GROW when
    the heap arrays need more room (nothing is lost: call again with larger arrays)."""
    done = 0
    M = max(start_u.shape[0], U.shape[0])
    while state[0] > 0:
        if state[0] + M > hf.shape[0]:
            return GROW
        size = heap_pop(hf, hg, ht, hk, hq, state[0])
        state[0] = size
        f, neg_g, key, is_goal = hf[size], hg[size], hk[size], hq[size]
        gk = g[key]
        if -neg_g > gk:
            continue  # stale entry
        if is_goal:
            out[0] = key
            return FOUND
        if done >= n_max:
            state[0] = heap_push(hf, hg, ht, hk, hq, size, f, neg_g, ht[size], key, is_goal)
            return RUNNING
        done += 1
        state[1] += 1
        if key == START:
            valid, keys, cost, _, _, h, goal, _ = expand(
                start_p, start_v, start_a, start_u, fp, ip, geo, dist, cover, rate, field, tube,
                effort,
            )
        else:
            valid, keys, cost, _, _, h, goal, _ = expand_key(
                key, U, fp, ip, geo, dist, cover, rate, field, tube, effort
            )
        for m in range(valid.shape[0]):
            if not valid[m]:
                continue
            s = keys[m]
            ng = gk + cost[m]
            if s in g and ng >= g[s]:
                continue
            g[s] = ng
            parent[s] = (key, np.int64(m))
            state[2] += 1
            state[3] += 1
            if ip[0].effort and eps != 1.0:  # D not inflated (module docstring)
                hb = heuristic_at(key_position(s, fp, ip, geo), fp, ip, geo, field)
                f = ng + h[m] + (eps - 1.0) * hb
            else:
                f = ng + eps * h[m]
            state[0] = heap_push(
                hf, hg, ht, hk, hq, state[0], f, -ng, state[3], s, np.int64(goal[m])
            )
    return EMPTY


@njit(cache=True, nogil=True)
def astar_path(g, parent, goal, start):
    """(g[goal], nodes, primitive indices) from ``start`` to ``goal`` along ``parent``; the last
    index is -1. Compiled because reading a typed dict from Python compiles (uncached) a getter
    per value type on first use: ~0.9 s each in a fresh process."""
    n = 1
    key = goal
    while key != start:
        key = parent[key][0]
        n += 1
    nodes = np.empty(n, np.int64)
    idx = np.empty(n, np.int64)
    key, i = goal, np.int64(-1)
    for j in range(n - 1, -1, -1):
        nodes[j], idx[j] = key, i
        if j > 0:
            key, i = parent[key]
    return g[goal], nodes, idx
