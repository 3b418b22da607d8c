"""The D* Lite loop in numba (dstar.py holds the contract, the map diff and the docs).

Search state lives in typed dicts created here and handed back to Python untouched between
calls: g and rhs (cost-to-goal), bp (node -> (successor, input index) of its rhs), queued
(node -> its current key), goal (the goal-region nodes, rhs = 0 for ever), dirty (nodes whose
rhs is stale after a map change and is only bounded from below). The queue is search_kernel's
array heap holding (k1, k2, 0, node); an entry is live only while it equals ``queued[node]``
(lazy deletion). ``S`` is the search's target (the vehicle's node, or START off the lattice),
``sp`` its position, ``km`` D* Lite's key modifier. The edge kernels run with the heuristic
field switched off (``ip[I_FIELD] = 0``): a backward search never needs the goal field's pruning.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.typed import Dict

from guidance.planner.kernels import (
    F_HRATE,
    F_RHOC,
    F_RHOT,
    F_TAU,
    G_ORIGIN,
    I_JERK,
    decode,
    edge,
    encode,
    key_state,
)
from guidance.planner.search_kernel import heap_pop, heap_push

START = -2
RUNNING, DONE, GROW = 0, 1, 3
_BP = types.UniTuple(types.int64, 2)
_KEY = types.UniTuple(types.float64, 2)
H_RATE, H_SLACK, H_RATIO, H_RES, H_FIELD = range(5)  # hz[2]: rate_min / v_max (per m), ...


@njit(cache=True)
def dstar_init(goal_keys):
    """Empty state with every goal-region node a root: rhs = 0."""
    g = Dict.empty(key_type=types.int64, value_type=types.float64)
    rhs = Dict.empty(key_type=types.int64, value_type=types.float64)
    bp = Dict.empty(key_type=types.int64, value_type=_BP)
    queued = Dict.empty(key_type=types.int64, value_type=_KEY)
    goal = Dict.empty(key_type=types.int64, value_type=types.int64)
    dirty = Dict.empty(key_type=types.int64, value_type=types.int64)
    for k in goal_keys:
        goal[k] = 1
        rhs[k] = 0.0
    return g, rhs, bp, queued, goal, dirty


@njit(cache=True, inline="always")
def _c_floor(fp):
    """No edge costs less than rate_min tau (heuristic.py)."""
    return fp[F_HRATE] * fp[F_TAU]


@njit(cache=True)
def h_at(p, hz, geo):
    """h at point p: max(rate_min |p - p_S| / v_max, (W_S(p) - slack) / ratio), W_S the
    target's cost field (heuristic.py, rooted at S); inf where W_S shows no path."""
    sp, field, hp = hz
    d = np.sqrt((p[0] - sp[0]) ** 2 + (p[1] - sp[1]) ** 2 + (p[2] - sp[2]) ** 2)
    h = hp[H_RATE] * d
    if hp[H_FIELD] > 0:
        nx, ny, nz = field.shape
        o = geo[G_ORIGIN]
        res = hp[H_RES]
        ix = min(max(int(np.floor((p[0] - o[0]) / res)), 0), nx - 1)
        iy = min(max(int(np.floor((p[1] - o[1]) / res)), 0), ny - 1)
        iz = min(max(int(np.floor((p[2] - o[2]) / res)), 0), nz - 1)
        W = field[ix, iy, iz]
        if not np.isfinite(W):
            return np.inf
        h = max(h, (W - hp[H_SLACK]) / hp[H_RATIO])
    return h


@njit(cache=True)
def _h(s, hz, fp, ip, geo):
    """h of node s (0 at an off-lattice start)."""
    if s == START:
        return 0.0
    p, _, _ = key_state(s, fp, ip, geo)
    return h_at(p, hz, geo)


@njit(cache=True)
def _key(s, g, rhs, hz, fp, ip, geo):
    m = min(g.get(s, np.inf), rhs.get(s, np.inf))
    return (m + _h(s, hz, fp, ip, geo), m)


@njit(cache=True)
def _push(s, k, queued, H, state):
    hf, hg, ht, hk, hq = H
    queued[s] = k
    state[0] = heap_push(hf, hg, ht, hk, hq, state[0], k[0], k[1], np.int64(0), s, 0)


@njit(cache=True)
def _update(s, g, rhs, queued, H, state, hz, fp, ip, geo):
    if g.get(s, np.inf) != rhs.get(s, np.inf):
        _push(s, _key(s, g, rhs, hz, fp, ip, geo), queued, H, state)
    elif s in queued:
        del queued[s]


@njit(cache=True)
def _push_bound(s, lb, queued, H, state, hz, fp, ip, geo):
    """Queue ``s`` under a lower bound ``lb`` of min(g, rhs) unless it is queued lower."""
    k = (lb + _h(s, hz, fp, ip, geo), lb)
    if s in queued and not (k < queued[s]):
        return
    _push(s, k, queued, H, state)


@njit(cache=True, inline="always")
def _step(kp, kv, ka, ku, ip, kp1, kv1, ka1):
    """Successor keys of (kp, kv, ka) under input ku (primitives.lattice_step)."""
    for ax in range(3):
        if ip[I_JERK]:
            kp1[ax] = kp[ax] + 3 * kv[ax] + 3 * ka[ax] + ku[ax]
            kv1[ax] = kv[ax] + 2 * ka[ax] + ku[ax]
            ka1[ax] = ka[ax] + ku[ax]
        else:
            kp1[ax] = kp[ax] + 2 * kv[ax] + ku[ax]
            kv1[ax] = kv[ax] + ku[ax]
            ka1[ax] = 0


@njit(cache=True, inline="always")
def _unstep(kp, kv, ka, ku, ip, kp0, kv0, ka0):
    """Predecessor keys of (kp, kv, ka) under input ku (primitives.lattice_unstep)."""
    for ax in range(3):
        if ip[I_JERK]:
            ka0[ax] = ka[ax] - ku[ax]
            kv0[ax] = kv[ax] - 2 * ka0[ax] - ku[ax]
            kp0[ax] = kp[ax] - 3 * kv0[ax] - 3 * ka0[ax] - ku[ax]
        else:
            ka0[ax] = 0
            kv0[ax] = kv[ax] - ku[ax]
            kp0[ax] = kp[ax] - 2 * kv0[ax] - ku[ax]


@njit(cache=True)
def _edge_cost(k0, m, U, fp, ip, geo, dist, tube):
    """Cost of the edge out of lattice node k0 under input m (inf when it is not flyable)."""
    p, v, a = key_state(k0, fp, ip, geo)
    p1, v1, a1 = np.empty(3), np.empty(3), np.empty(3)
    ok, q, f = edge(p, v, a, U[m], fp, ip, geo, dist, tube, p1, v1, a1)
    if not ok:
        return np.inf
    return q + fp[F_RHOT] * fp[F_TAU] + fp[F_RHOC] * f


@njit(cache=True)
def _recompute(s, g, rhs, bp, goal, start_keys, start_cost, KU, U, fp, ip, geo, dist, tube):
    """rhs(s) = min over edges s -> s' of k(s, s') + g(s'); only edges whose g(s') is finite
    and could still win are evaluated (most of the 27 successors are never reached)."""
    if s in goal:
        return
    best = np.inf
    arg = (np.int64(-1), np.int64(-1))
    if s == START:
        for m in range(start_keys.shape[0]):
            if start_keys[m] >= 0:
                v = start_cost[m] + g.get(start_keys[m], np.inf)
                if v < best:
                    best = v
                    arg = (start_keys[m], np.int64(m))
    else:
        c_floor = _c_floor(fp)
        kp, kv, ka = decode(s, ip)
        kp1, kv1, ka1 = np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3, np.int64)
        for m in range(KU.shape[0]):
            _step(kp, kv, ka, KU[m], ip, kp1, kv1, ka1)
            k1 = encode(kp1, kv1, ka1, ip)
            if k1 < 0:
                continue
            g1 = g.get(k1, np.inf)
            if not g1 + c_floor < best:
                continue
            c = _edge_cost(s, m, U, fp, ip, geo, dist, tube)
            if g1 + c < best:
                best = g1 + c
                arg = (k1, np.int64(m))
    rhs[s] = best
    if arg[0] == -1:
        if s in bp:
            del bp[s]
    else:
        bp[s] = arg


@njit(cache=True)
def _succ_bound(s, g, start_keys, fp, ip, KU):
    """min over the successors s' of s of g(s') + rate_min tau: a lower bound of rhs(s)."""
    c_floor = _c_floor(fp)
    lb = np.inf
    if s == START:
        for m in range(start_keys.shape[0]):
            if start_keys[m] >= 0:
                lb = min(lb, g.get(start_keys[m], np.inf) + c_floor)
        return lb
    kp, kv, ka = decode(s, ip)
    kp1, kv1, ka1 = np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3, np.int64)
    for m in range(KU.shape[0]):
        _step(kp, kv, ka, KU[m], ip, kp1, kv1, ka1)
        k1 = encode(kp1, kv1, ka1, ip)
        if k1 >= 0:
            lb = min(lb, g.get(k1, np.inf) + c_floor)
    return lb


@njit(cache=True)
def _box_dist(p, lo, hi):
    d2 = 0.0
    for ax in range(3):
        e = max(lo[ax] - p[ax], 0.0, p[ax] - hi[ax])
        d2 += e * e
    return np.sqrt(d2)


@njit(cache=True)
def dstar_touch(
    lo, hi, grow, with_preds, g, rhs, bp, queued, goal, dirty, H, state, hz, KU, fp, ip, geo
):
    """After a map change inside the box [lo, hi] (m): every node with an edge that may sample
    it (within ``grow`` of the box) gets a stale rhs. Known nodes are marked dirty and queued
    under a lower bound of their key; with ``with_preds`` (edges may have become flyable) the
    lattice predecessors of known nodes are included, since they may not be known yet.
    Returns the number of nodes touched."""
    touched = Dict.empty(key_type=types.int64, value_type=types.int64)
    for d in (g, rhs):
        for s in d:
            if s < 0 or s in touched:
                continue
            p, _, _ = key_state(s, fp, ip, geo)
            if _box_dist(p, lo, hi) <= grow:
                touched[s] = 1
    if with_preds:
        kp0, kv0, ka0 = np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3, np.int64)
        known = [s for s in touched if np.isfinite(g.get(s, np.inf))]
        for s in known:
            kp, kv, ka = decode(s, ip)
            for m in range(KU.shape[0]):
                _unstep(kp, kv, ka, KU[m], ip, kp0, kv0, ka0)
                k0 = encode(kp0, kv0, ka0, ip)
                if k0 >= 0 and k0 not in touched:
                    p, _, _ = key_state(k0, fp, ip, geo)
                    if _box_dist(p, lo, hi) <= grow:
                        touched[k0] = 1
    empty = np.zeros(0, np.int64)
    for s in touched:
        if s in goal:
            continue
        lb = min(g.get(s, np.inf), _succ_bound(s, g, empty, fp, ip, KU))
        if np.isfinite(lb):
            dirty[s] = 1
            _push_bound(s, lb, queued, H, state, hz, fp, ip, geo)
        else:  # no successor has a path: the exact rhs is inf, settle it now
            if s in dirty:
                del dirty[s]
            rhs[s] = np.inf
            if s in bp:
                del bp[s]
            _update(s, g, rhs, queued, H, state, hz, fp, ip, geo)
    return len(touched)


@njit(cache=True)
def dstar_rekey(queued, H, state, hz, fp, ip, geo):
    """Rebuild the heap from ``queued`` under a new heuristic: each entry keeps its second
    key (min(g, rhs), or a dirty node's bound of it) and gets a fresh first one."""
    state[0] = 0
    for s in list(queued.keys()):
        lb = queued[s][1]
        _push(s, (lb + _h(s, hz, fp, ip, geo), lb), queued, H, state)


@njit(cache=True)
def _top(queued, H, state):
    """The live top of the queue: (key, node), node -1 when empty."""
    hf, hg, ht, hk, hq = H
    while state[0] > 0:
        s = hk[0]
        if s in queued:
            k = queued[s]
            if k[0] == hf[0] and k[1] == hg[0]:
                return k, s
        state[0] = heap_pop(hf, hg, ht, hk, hq, state[0])
    return (np.inf, np.inf), np.int64(-1)


@njit(cache=True)
def dstar_run(
    S,
    g,
    rhs,
    bp,
    queued,
    goal,
    dirty,
    H,
    state,
    n_max,
    hz,
    start_keys,
    start_cost,
    KU,
    U,
    fp,
    ip,
    geo,
    dist,
    tube,
):
    """Up to ``n_max`` expansions; state = [heap size, expansions]. DONE when S is consistent
    and no live key is below S's key (cost g[S], inf when there is no path)."""
    hf, hg, ht, hk, hq = H
    c_floor = _c_floor(fp)
    M = KU.shape[0]
    kp0, kv0, ka0 = np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3, np.int64)
    done = 0
    while True:
        if state[0] + 2 * M + 2 > hf.shape[0]:
            return GROW
        top, u = _top(queued, H, state)
        kS = _key(S, g, rhs, hz, fp, ip, geo)
        if u == -1 or not (top < kS or rhs.get(S, np.inf) != g.get(S, np.inf)):
            return DONE
        if done >= n_max:
            return RUNNING
        state[0] = heap_pop(hf, hg, ht, hk, hq, state[0])
        del queued[u]
        if u in dirty:  # queued under a bound: settle its rhs now
            del dirty[u]
            _recompute(u, g, rhs, bp, goal, start_keys, start_cost, KU, U, fp, ip, geo, dist, tube)
            if g.get(u, np.inf) == rhs.get(u, np.inf):
                continue
        k = _key(u, g, rhs, hz, fp, ip, geo)
        if top < k:  # queued under an older key (km grew, or a bound): put back
            _push(u, k, queued, H, state)
            continue
        done += 1
        state[1] += 1
        gu, ru = g.get(u, np.inf), rhs.get(u, np.inf)
        if u == START:  # nothing leads into an off-lattice start
            g[u] = ru
            continue
        kp, kv, ka = decode(u, ip)
        if gu > ru:  # over-consistent: settle g and offer it to the predecessors
            g[u] = ru
            for m in range(M):
                _unstep(kp, kv, ka, KU[m], ip, kp0, kv0, ka0)
                p = encode(kp0, kv0, ka0, ip)
                if p < 0 or p in goal:
                    continue
                if p in dirty:  # its rhs is stale: only lower its bound
                    if ru + c_floor < queued[p][1]:
                        c = _edge_cost(p, m, U, fp, ip, geo, dist, tube)
                        lb = min(g.get(p, np.inf), ru + c)
                        if np.isfinite(lb):
                            _push_bound(p, lb, queued, H, state, hz, fp, ip, geo)
                    continue
                if not ru + c_floor < rhs.get(p, np.inf):
                    continue  # no edge is cheap enough to improve it
                c = _edge_cost(p, m, U, fp, ip, geo, dist, tube)
                if ru + c < rhs.get(p, np.inf):
                    rhs[p] = ru + c
                    bp[p] = (u, np.int64(m))
                    _update(p, g, rhs, queued, H, state, hz, fp, ip, geo)
            for m in range(start_keys.shape[0]):  # the edges out of an off-lattice start
                if start_keys[m] == u and ru + start_cost[m] < rhs.get(START, np.inf):
                    rhs[START] = ru + start_cost[m]
                    bp[START] = (u, np.int64(m))
                    _update(START, g, rhs, queued, H, state, hz, fp, ip, geo)
        else:  # under-consistent: raise g, re-derive every node whose rhs came through u
            g[u] = np.inf
            for m in range(M):
                _unstep(kp, kv, ka, KU[m], ip, kp0, kv0, ka0)
                p = encode(kp0, kv0, ka0, ip)
                if p >= 0 and p in bp and bp[p][0] == u:
                    if p in dirty:
                        del dirty[p]
                    _recompute(
                        p, g, rhs, bp, goal, start_keys, start_cost, KU, U, fp, ip, geo, dist, tube
                    )
                    _update(p, g, rhs, queued, H, state, hz, fp, ip, geo)
            if START in bp and bp[START][0] == u:
                _recompute(
                    START, g, rhs, bp, goal, start_keys, start_cost, KU, U, fp, ip, geo, dist, tube
                )
                _update(START, g, rhs, queued, H, state, hz, fp, ip, geo)
            _recompute(u, g, rhs, bp, goal, start_keys, start_cost, KU, U, fp, ip, geo, dist, tube)
            _update(u, g, rhs, queued, H, state, hz, fp, ip, geo)


@njit(cache=True)
def dstar_next(s, g, start_keys, start_cost, U, KU, fp, ip, geo, dist, tube):
    """The edge out of s minimising k(s, s') + g(s'): (s', input index, that value)."""
    best = np.inf
    arg, am = np.int64(-1), np.int64(-1)
    if s == START:
        for m in range(start_keys.shape[0]):
            if start_keys[m] >= 0:
                v = start_cost[m] + g.get(start_keys[m], np.inf)
                if v < best:
                    best, arg, am = v, start_keys[m], np.int64(m)
        return arg, am, best
    kp, kv, ka = decode(s, ip)
    kp1, kv1, ka1 = np.empty(3, np.int64), np.empty(3, np.int64), np.empty(3, np.int64)
    for m in range(KU.shape[0]):
        _step(kp, kv, ka, KU[m], ip, kp1, kv1, ka1)
        k1 = encode(kp1, kv1, ka1, ip)
        if k1 < 0:
            continue
        g1 = g.get(k1, np.inf)
        if not np.isfinite(g1):
            continue
        v = g1 + _edge_cost(s, m, U, fp, ip, geo, dist, tube)
        if v < best:
            best, arg, am = v, k1, np.int64(m)
    return arg, am, best
