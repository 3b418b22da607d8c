"""The LPA* loop in numba (lpastar.py holds the contract, the map diff and the docs).

Search state lives in typed dicts created here and handed back to Python untouched between
calls: g, rhs, bp (node -> (predecessor, input index)), queued (node -> its current key),
goal (the goal-region nodes seen). The queue ``H`` (a ``Heap``) is search_kernel's array heap
holding (k1, k2, GOAL flag, node); an entry is live only while it equals ``queued[node]``
(lazy deletion). ``C`` is the edge cache (an ``EdgeCache``), ``D`` the deferred bounds
(lpastar_deferred.Deferred).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.typed import Dict

from guidance.planner.kernels import (
    decode,
    edge,
    edge_cost,
    encode,
    expand,
    expand_key,
    heuristic_at,
    key_position,
    key_state,
)
from guidance.planner.lpastar_deferred import clean, deferred_next, is_dirty
from guidance.planner.search_kernel import heap_pop, heap_push, heap_sift_down


class Heap(NamedTuple):
    """search_kernel's array heap: entry i is (f[i], g[i], tie[i], node[i], goal[i])."""

    f: np.ndarray  # (cap,) first key
    g: np.ndarray  # (cap,) second key
    tie: np.ndarray  # (cap,) int64 third key (LPA*: the GOAL flag)
    node: np.ndarray  # (cap,) int64
    goal: np.ndarray  # (cap,) int64 (unused by LPA*)
    LAYOUT = {"f": (np.float64, 1), "g": (np.float64, 1), "tie": (np.int64, 1),
              "node": (np.int64, 1), "goal": (np.int64, 1)}


class EdgeCache(NamedTuple):
    """The kernel output of every expanded lattice node, reused until the map changes near it."""

    rows: Dict  # node -> its row
    keys: np.ndarray  # (rows, M) int64 end nodes, -1: no edge
    cost: np.ndarray  # (rows, M)
    goal: np.ndarray  # (rows, M) bool goal flags
    used: np.ndarray  # (1,) int64 rows in use
    LAYOUT = {"keys": (np.int64, 2), "cost": (np.float64, 2), "goal": (np.bool_, 2),
              "used": (np.int64, 1)}


START, GOAL = -2, -3
RUNNING, DONE, GROW = 0, 1, 3
_BP = types.UniTuple(types.int64, 2)
_KEY = types.UniTuple(types.float64, 3)


@njit(cache=True, nogil=True)
def lpa_init(start_key):
    g = Dict.empty(key_type=types.int64, value_type=types.float64)
    rhs = Dict.empty(key_type=types.int64, value_type=types.float64)
    bp = Dict.empty(key_type=types.int64, value_type=_BP)
    queued = Dict.empty(key_type=types.int64, value_type=_KEY)
    goal = Dict.empty(key_type=types.int64, value_type=types.int64)
    dirty = Dict.empty(key_type=types.int64, value_type=types.int64)
    rhs[start_key] = 0.0
    return g, rhs, bp, queued, goal, dirty


@njit(cache=True, nogil=True)
def _h(s, start_p, fp, ip, geo, field):
    if s == GOAL:
        return 0.0
    if s == START:
        return heuristic_at(start_p, fp, ip, geo, field)
    return heuristic_at(key_position(s, fp, ip, geo), fp, ip, geo, field)


@njit(cache=True, nogil=True)
def _key(s, g, rhs, eps, start_p, fp, ip, geo, field):
    m = min(g.get(s, np.inf), rhs.get(s, np.inf))
    return (m + eps * _h(s, start_p, fp, ip, geo, field), m, 1.0 if s == GOAL else 0.0)


@njit(cache=True, nogil=True)
def _update(s, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field):
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    if g.get(s, np.inf) != rhs.get(s, np.inf):
        k = _key(s, g, rhs, eps, start_p, fp, ip, geo, field)
        queued[s] = k
        state[0] = heap_push(hf, hg, ht, hk, hq, state[0], k[0], k[1], np.int64(k[2]), s, 0)
    elif s in queued:
        del queued[s]


@njit(cache=True, nogil=True)
def _push_key(s, k, queued, H, state, sift=True):
    """Queue ``s`` under key ``k``; ``sift`` False appends without restoring the heap order
    (the caller heapifies once after a batch)."""
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    queued[s] = k
    if sift:
        state[0] = heap_push(hf, hg, ht, hk, hq, state[0], k[0], k[1], np.int64(k[2]), s, 0)
    else:
        n = state[0]
        hf[n], hg[n], ht[n], hk[n], hq[n] = k[0], k[1], k[2], s, 0
        state[0] = n + 1


@njit(cache=True, nogil=True)
def _unstep(kp, kv, ka, ku, ip, kp0, kv0, ka0):
    """Predecessor keys of (kp, kv, ka) under input ku (primitives.lattice_unstep)."""
    for ax in range(3):
        if ip[0].jerk:
            ka0[ax] = ka[ax] - ku[ax]
            kv0[ax] = kv[ax] - 2 * ka0[ax] - ku[ax]
            kp0[ax] = kp[ax] - 3 * kv0[ax] - 3 * ka0[ax] - ku[ax]
        else:
            ka0[ax] = 0
            kv0[ax] = kv[ax] - ku[ax]
            kp0[ax] = kp[ax] - 2 * kv0[ax] - ku[ax]


@njit(cache=True, nogil=True)
def _recompute(
    s, start_key, g, rhs, bp, goal, start_keys, start_cost, KU, U, fp, ip, geo, dist, cover, rate,
    field, tube, C,
):  # fmt: skip
    if s == start_key:
        return
    best = np.inf
    arg = (np.int64(-1), np.int64(-1))
    if s == GOAL:
        for n in goal:
            gn = g.get(n, np.inf)
            if gn < best:
                best = gn
                arg = (n, np.int64(-1))
    elif s != START:
        # only predecessors with a finite g can matter, and only if they could beat ``best``:
        # most of the 27 lattice predecessors are never reached, so most edges are skipped
        p_s = key_position(s, fp, ip, geo)
        if np.isfinite(heuristic_at(p_s, fp, ip, geo, field)):  # else pruned: no edges in
            kp, kv, ka = decode(s, ip)
            c_floor = fp[0].h_rate * fp[0].tau
            kp0 = np.empty(3, np.int64)
            kv0 = np.empty(3, np.int64)
            ka0 = np.empty(3, np.int64)
            p1 = np.empty(3)
            v1 = np.empty(3)
            a1 = np.empty(3)
            for m in range(KU.shape[0]):
                _unstep(kp, kv, ka, KU[m], ip, kp0, kv0, ka0)
                k0 = encode(kp0, kv0, ka0, ip)
                if k0 < 0:
                    continue
                gp = g.get(k0, np.inf)
                if not gp + c_floor < best:
                    continue
                crow, CK, CC = C.rows, C.keys, C.cost
                if k0 in crow:  # the predecessor's edges are cached (unchanged since)
                    r = crow[k0]
                    c = CC[r, m] if CK[r, m] >= 0 else np.inf
                else:
                    p, v, a = key_state(k0, fp, ip, geo)
                    ok, q, f, e = edge(p, v, a, U[m], fp, ip, geo, dist, cover, rate, tube,
                                       p1, v1, a1)
                    c = edge_cost(q, f, e, fp) if ok else np.inf
                if gp + c < best:
                    best = gp + c
                    arg = (k0, np.int64(m))
        for m in range(start_keys.shape[0]):  # the edges out of an off-lattice start
            if start_keys[m] == s and np.isfinite(start_cost[m]):
                v = g.get(START, np.inf) + start_cost[m]
                if v < best:
                    best = v
                    arg = (np.int64(START), np.int64(m))
    rhs[s] = best
    if arg[0] == -1 and s in bp:
        del bp[s]
    elif arg[0] != -1:
        bp[s] = arg


@njit(cache=True, nogil=True)
def _push_bound(s, lb, queued, H, state, eps, start_p, fp, ip, geo, field, sift=True):
    """Queue ``s`` under a lower bound ``lb`` of min(g, rhs) unless it is queued lower.
    ``sift`` False appends the entry without restoring the heap order: the caller heapifies
    once after a batch (``heapify``)."""
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    k = (lb + eps * _h(s, start_p, fp, ip, geo, field), lb, 0.0)
    if s in queued and not (k < queued[s]):
        return
    queued[s] = k
    if sift:
        state[0] = heap_push(hf, hg, ht, hk, hq, state[0], k[0], k[1], np.int64(0), s, 0)
    else:
        n = state[0]
        hf[n], hg[n], ht[n], hk[n], hq[n] = k[0], k[1], 0.0, s, 0
        state[0] = n + 1


@njit(cache=True, nogil=True)
def heapify(H, state):
    """Restore the heap order over all ``state[0]`` entries (O(n))."""
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    for i in range(state[0] // 2 - 1, -1, -1):
        heap_sift_down(hf, hg, ht, hk, hq, i, state[0])


@njit(cache=True, nogil=True)
def lpa_compact(queued, H, state):
    """Rebuild the heap from the live entries (``queued``) alone, dropping the stale ones lazy
    deletion left behind (O(n) heapify, keys unchanged)."""
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    n = 0
    for s in queued:
        k = queued[s]
        hf[n], hg[n], ht[n], hk[n], hq[n] = k[0], k[1], k[2], s, 0
        n += 1
    state[0] = n
    heapify(H, state)


@njit(cache=True, nogil=True)
def cache_init(rows, M):
    """An empty edge cache of ``rows`` rows for M inputs."""
    return EdgeCache(rows=Dict.empty(key_type=types.int64, value_type=types.int64),
                     keys=np.full((rows, M), -1, np.int64), cost=np.zeros((rows, M)),
                     goal=np.zeros((rows, M), np.bool_), used=np.zeros(1, np.int64))


@njit(cache=True, nogil=True)
def _expand_cached(u, C, U, fp, ip, geo, dist, cover, rate, field, tube, effort):
    """(valid, keys, cost, goal flags) of the edges out of lattice node u, from the cache."""
    crow, CK, CC, CG, cn = C.rows, C.keys, C.cost, C.goal, C.used
    if u in crow:
        r = crow[u]
        return CK[r] >= 0, CK[r], CC[r], CG[r]
    valid, keys, cost, _, _, _, isg, _ = expand_key(u, U, fp, ip, geo, dist, cover, rate, field,
                                                    tube, effort)
    r = cn[0]
    if r < CK.shape[0]:
        cn[0] += 1
        crow[u] = r
        for m in range(valid.shape[0]):
            CK[r, m] = keys[m] if valid[m] else -1
            CC[r, m] = cost[m]
            CG[r, m] = isg[m]
    return valid, keys, cost, isg


@njit(cache=True, nogil=True)
def lpa_live_top(queued, H, state):
    """The first key of the live top of the queue (inf when empty); stale entries on top are
    dropped on the way (lazy deletion)."""
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    while state[0] > 0:
        if hk[0] in queued:
            k = queued[hk[0]]
            if k[0] == hf[0] and k[1] == hg[0] and k[2] == ht[0]:
                return k[0]
        state[0] = heap_pop(hf, hg, ht, hk, hq, state[0])
    return np.inf


@njit(cache=True, nogil=True)
def lpa_chain_cost(start_key, bp, start_cost, U, fp, ip, geo, dist, cover, rate, tube, C,
                   max_steps):
    """Cost, on the current map, of the path the back pointers give from GOAL to the start
    (inf when the chain is broken, loops, or an edge on it is no longer flyable), and its
    number of edges."""
    if GOAL not in bp:
        return np.inf, 0
    node = bp[GOAL][0]
    total = 0.0
    steps = 0
    p1 = np.empty(3)
    v1 = np.empty(3)
    a1 = np.empty(3)
    crow, CK, CC = C.rows, C.keys, C.cost
    while node != start_key:
        if node not in bp or steps >= max_steps:
            return np.inf, steps
        pred, m = bp[node]
        if pred == START:
            c = start_cost[m]
        elif pred in crow:
            r = crow[pred]
            c = CC[r, m] if CK[r, m] == node else np.inf
        else:
            p, v, a = key_state(pred, fp, ip, geo)
            ok, q, f, e = edge(p, v, a, U[m], fp, ip, geo, dist, cover, rate, tube, p1, v1, a1)
            c = edge_cost(q, f, e, fp) if ok else np.inf
        if not np.isfinite(c):
            return np.inf, steps
        total += c
        node = pred
        steps += 1
    return total, steps


@njit(cache=True, nogil=True)
def lpa_run(
    start_key, g, rhs, bp, queued, goal, dirty, H, state, n_max, eps, start_keys, start_cost,
    start_p, start_v, start_a, start_u, KU, U, fp, ip, geo, dist, cover, rate, field, tube, effort,
    C, D,
):  # fmt: skip
    """Up to ``n_max`` expansions; state = [heap size, expansions, dirty nodes settled].
    DONE when the goal is consistent and no live key is below its key (cost g[GOAL], inf
    when there is no path). Deferred bounds (D) are pushed as the queue reaches them, so the
    heap's top is never above one."""
    hf, hg, ht, hk, hq = H.f, H.g, H.tie, H.node, H.goal
    M = max(start_u.shape[0], U.shape[0])
    done = 0
    while True:
        if state[0] + M + 2 > hf.shape[0] or C.used[0] + 2 > C.keys.shape[0]:
            return GROW
        # live top of the queue
        top = (np.inf, np.inf, 2.0)
        u = np.int64(-1)
        while state[0] > 0:
            if hk[0] in queued:
                k = queued[hk[0]]
                if k[0] == hf[0] and k[1] == hg[0] and k[2] == ht[0]:
                    top = k
                    u = hk[0]
                    break
            state[0] = heap_pop(hf, hg, ht, hk, hq, state[0])
        dnext = deferred_next(D)
        j = D.cursor[0]
        if j < D.k1.shape[0] and dnext <= top[0]:  # a deferred bound is due: push it, look again
            _push_bound(D.node[j], D.bound[j], queued, H, state, eps, start_p, fp, ip, geo, field)
            D.cursor[0] = j + 1
            continue
        kg = _key(GOAL, g, rhs, eps, start_p, fp, ip, geo, field)
        if not (top < kg or rhs.get(GOAL, np.inf) != g.get(GOAL, np.inf)) or u == -1:
            return DONE
        if done >= n_max:
            return RUNNING
        state[0] = heap_pop(hf, hg, ht, hk, hq, state[0])
        del queued[u]
        if is_dirty(u, dirty, D):  # queued under a bound: settle its rhs, re-queue or expand
            clean(u, dirty, D)
            state[2] += 1
            _recompute(u, start_key, g, rhs, bp, goal, start_keys, start_cost, KU, U,
                       fp, ip, geo, dist, cover, rate, field, tube, C)  # fmt: skip
            if g.get(u, np.inf) == rhs.get(u, np.inf):
                continue
            k = _key(u, g, rhs, eps, start_p, fp, ip, geo, field)
            if top < k:
                queued[u] = k
                state[0] = heap_push(hf, hg, ht, hk, hq, state[0], k[0], k[1], np.int64(k[2]), u, 0)
                continue
        done += 1
        state[1] += 1
        gu, ru = g.get(u, np.inf), rhs.get(u, np.inf)
        if u == GOAL:
            if gu > ru:
                g[GOAL] = ru
            else:
                g[GOAL] = np.inf
                _recompute(GOAL, start_key, g, rhs, bp, goal, start_keys, start_cost, KU, U,
                           fp, ip, geo, dist, cover, rate, field, tube, C)  # fmt: skip
            _update(GOAL, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
            continue
        if u == START:
            valid, keys, cost, _, _, _, isg, _ = expand(
                start_p, start_v, start_a, start_u, fp, ip, geo, dist, cover, rate, field, tube,
                effort,
            )
        else:
            valid, keys, cost, isg = _expand_cached(u, C, U, fp, ip, geo, dist, cover, rate, field,
                                                    tube, effort)
        if gu > ru:
            g[u] = ru
            for m in range(valid.shape[0]):
                if not valid[m]:
                    continue
                s = keys[m]
                if isg[m]:
                    goal[s] = 1
                if is_dirty(s, dirty, D):  # its rhs is stale: only lower its bound
                    _push_bound(
                        s,
                        min(g.get(s, np.inf), ru + cost[m]),
                        queued,
                        H,
                        state,
                        eps,
                        start_p,
                        fp,
                        ip,
                        geo,
                        field,
                    )
                    continue
                if ru + cost[m] < rhs.get(s, np.inf):
                    rhs[s] = ru + cost[m]
                    bp[s] = (u, np.int64(m))
                    _update(s, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
            if u in goal and ru < rhs.get(GOAL, np.inf):
                rhs[GOAL] = ru
                bp[GOAL] = (u, np.int64(-1))
                _update(GOAL, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
        else:
            g[u] = np.inf
            for m in range(valid.shape[0]):
                if not valid[m]:
                    continue
                s = keys[m]
                if isg[m]:
                    goal[s] = 1
                if s in bp and bp[s][0] == u:
                    clean(s, dirty, D)
                    _recompute(s, start_key, g, rhs, bp, goal, start_keys, start_cost, KU, U,
                               fp, ip, geo, dist, cover, rate, field, tube, C)  # fmt: skip
                    _update(s, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
            _recompute(u, start_key, g, rhs, bp, goal, start_keys, start_cost, KU, U,
                       fp, ip, geo, dist, cover, rate, field, tube, C)  # fmt: skip
            _update(u, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
            if u in goal and GOAL in bp and bp[GOAL][0] == u:
                _recompute(GOAL, start_key, g, rhs, bp, goal, start_keys, start_cost, KU, U,
                           fp, ip, geo, dist, cover, rate, field, tube, C)  # fmt: skip
                _update(GOAL, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
