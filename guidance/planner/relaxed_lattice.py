"""The heuristic's lattice term: a search backward over the ACC lattice with relaxed edge costs.

Symbols
    s = (k_p, k_v)   a lattice state in the effort tables' key box (effort.py: lo, n_kp, kv_max),
                     numbered by ``state_index`` (the parity of k_p + k_v halves each axis)
    c'(s, u)         relaxed edge cost: |u|^2 tau + sum_i w_i r_c(cell(p_i)) v_max, p_i the
                     edge's COVER_SAMPLES samples (trapezoid weights w_i, kernels.edge), r_c the
                     heuristic's coarse rate per metre (heuristic.py ``cell_rate``: a lower
                     bound of the searched rate at any collision-free sample in the cell,
                     exposure included; inf where no voxel of the cell is traversable); edges
                     with a sample outside the flight box are left out
    L(s)             min over relaxed paths from s into the goal states (|p - goal| <= tol_p,
                     |v| <= tol_v) of the sum of c'
    h_b(s)           a consistent lower bound of the cost from the start to s: rate_min (|p -
                     start| - reach)+ / v_max (an edge costs >= rate_min tau and moves <= v_max
                     tau; reach = v_max tau off the lattice, whose targets are the first step's
                     states). The start's effort tables read at the reversed velocity (a path
                     reversed in time is a lattice path of the same cost) close 4 x fewer
                     states but leave F - h_b too weak: the search then expanded 893 nodes
                     against 21 (lwall_watched, sight), so h_b stays this simple
    F                the f = L + h_b at which the search stops: the start (or, off the lattice,
                     the first of its first-step states) taken from the open list

The search is A* from the goal states towards the start with h_b. With h_b consistent, every
closed state's L is exact, and every state not closed has L(s) + h_b(s) >= F (f does not
fall along a path), so the kernel reads L(s) where closed and F - h_b(s) elsewhere
(kernels.effort_bound).

Why it bounds the cost-to-go. Every searched edge costs j_q + sum_i w_i rate(p_i) (cost.py (c),
kernels.edge) with rate(p_i) >= r_c(cell(p_i)) v_max, and is a lattice edge whose samples lie
in the box: so c' <= c edge by edge, and a searched path is a relaxed path (the relaxed graph
drops the clearance test between samples, keeps every edge the search can take). L is thus
admissible, and consistent (L(s) <= c'(s, u) + L(s') <= c(s, u) + L(s')).

Why (docs/decisions.md, "Plan time with exposure under 1.25x"): the field's bounds (W, W_x + D)
let the relaxed path hug walls at d_min, turn corners at v_max and start and stop at once;
with both cover costs h(start) was 48 against a plan of 104 and A* expanded 16k nodes. L sees
the dynamics and the rate together: L(start) 93.2 there, 352 expansions.
"""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit

from guidance.planner.kernels import COVER_SAMPLES


@njit(cache=True, nogil=True)
def _cell_rate(rate_c, o, inv, x0, x1, x2):
    """r_c of the cell (size 1 / ``inv``) holding the point, clamped to the grid."""
    nx, ny, nz = rate_c.shape
    i = min(max(int(np.floor((x0 - o[0]) * inv)), 0), nx - 1)
    j = min(max(int(np.floor((x1 - o[1]) * inv)), 0), ny - 1)
    k = min(max(int(np.floor((x2 - o[2]) * inv)), 0), nz - 1)
    return rate_c[i, j, k]


@njit(cache=True, inline="always")
def state_index(k0, k1, k2, v0, v1, v2, lo, n_kp, kv_max):
    """The compact index of keys (k_p, k_v), or -1 outside the key box. Per axis a = (k_p - lo)
    nv + k_v + kv_max; every step keeps the parity of k_p + k_v (primitives.py), and nv is
    odd, so one problem's states share the parity of a per axis and a // 2 numbers them."""
    nv = 2 * kv_max + 1
    i0, i1, i2 = k0 - lo[0], k1 - lo[1], k2 - lo[2]
    if (i0 < 0 or i1 < 0 or i2 < 0 or i0 >= n_kp[0] or i1 >= n_kp[1] or i2 >= n_kp[2]
            or abs(v0) > kv_max or abs(v1) > kv_max or abs(v2) > kv_max):
        return -1
    m1, m2 = (n_kp[1] * nv + 1) // 2, (n_kp[2] * nv + 1) // 2
    a0, a1, a2 = i0 * nv + v0 + kv_max, i1 * nv + v1 + kv_max, i2 * nv + v2 + kv_max
    return ((a0 // 2) * m1 + a1 // 2) * m2 + a2 // 2


@njit(cache=True, nogil=True)
def relaxed_dijkstra(rate_c, c_origin, c_res, v_max, anchor, dp, dv, tau, KU, unit, lo, n_kp,
                     kv_max, goal, tol_p, tol_v, box_lo, box_hi, targets, cap, hb_rate, start,
                     reach):
    """(L over ``state_index``, inf where unsettled; B). The states share the parity of the
    first target (the start). Stops at the first of the ``targets`` ((T, 6) int64 keys (k_p,
    k_v)) settled, or past ``cap``; B = inf when the search ran out (every reachable state
    settled: inf is then unreachable). With ``hb_rate`` > 0 it is A* towards ``start`` (h_b
    below) and the stop value F bounds the states left open by L >= F - h_b."""
    nv = 2 * kv_max + 1
    m0, m1, m2 = (n_kp[0] * nv + 1) // 2, (n_kp[1] * nv + 1) // 2, (n_kp[2] * nv + 1) // 2

    def hb(k0, k1, k2):
        """h_b: a consistent lower bound of the cost from the start (module docstring)."""
        if hb_rate <= 0.0:
            return 0.0
        x0 = anchor[0] + dp * k0 - start[0]
        x1 = anchor[1] + dp * k1 - start[1]
        x2 = anchor[2] + dp * k2 - start[2]
        return hb_rate * max(np.sqrt(x0 * x0 + x1 * x1 + x2 * x2) - reach, 0.0)

    L = np.full(m0 * m1 * m2, np.inf)
    want = np.zeros(L.shape[0], np.bool_)
    par = np.zeros(3, np.int64)  # the parity of a per axis (state_index)
    for ax in range(3):
        par[ax] = ((targets[0, ax] - lo[ax]) * nv + targets[0, 3 + ax] + kv_max) % 2
    for t in range(targets.shape[0]):
        s = state_index(targets[t, 0], targets[t, 1], targets[t, 2], targets[t, 3],
                        targets[t, 4], targets[t, 5], lo, n_kp, kv_max)
        if s >= 0:
            want[s] = True
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for i0 in range(n_kp[0]):
        for i1 in range(n_kp[1]):
            for i2 in range(n_kp[2]):
                x0 = anchor[0] + dp * (lo[0] + i0) - goal[0]
                x1 = anchor[1] + dp * (lo[1] + i1) - goal[1]
                x2 = anchor[2] + dp * (lo[2] + i2) - goal[2]
                if x0 * x0 + x1 * x1 + x2 * x2 > tol_p * tol_p:
                    continue
                for w0 in range(-kv_max, kv_max + 1):  # the resting keys (kernels.in_goal)
                    for w1 in range(-kv_max, kv_max + 1):
                        for w2 in range(-kv_max, kv_max + 1):
                            if dv * dv * (w0 * w0 + w1 * w1 + w2 * w2) > tol_v * tol_v:
                                continue
                            if ((i0 * nv + w0 + kv_max) % 2 != par[0]
                                    or (i1 * nv + w1 + kv_max) % 2 != par[1]
                                    or (i2 * nv + w2 + kv_max) % 2 != par[2]):
                                continue  # another parity: no path to it from the start
                            s = state_index(lo[0] + i0, lo[1] + i1, lo[2] + i2, w0, w1, w2,
                                            lo, n_kp, kv_max)
                            L[s] = 0.0
                            heap.append((hb(lo[0] + i0, lo[1] + i1, lo[2] + i2), np.int64(s)))
    heapq.heapify(heap)
    n_c = COVER_SAMPLES
    dt_c = tau / (n_c - 1)
    inv = 1.0 / c_res
    vmax2 = v_max * v_max * (1 + 1e-9)
    M = KU.shape[0]
    closed = np.zeros(L.shape[0], np.bool_)
    stop = np.inf
    while len(heap) > 0:
        f, s = heapq.heappop(heap)
        if closed[s]:
            continue
        a2 = 2 * (s % m2) + par[2]
        a1 = 2 * ((s // m2) % m1) + par[1]
        a0 = 2 * (s // (m1 * m2)) + par[0]
        i0, i1, i2 = a0 // nv, a1 // nv, a2 // nv
        kv0, kv1, kv2 = a0 % nv - kv_max, a1 % nv - kv_max, a2 % nv - kv_max
        d = L[s]
        if f > d + hb(lo[0] + i0, lo[1] + i1, lo[2] + i2) + 1e-9:
            continue  # stale
        if want[s] or f > cap:
            stop = f  # every state still open has L + h_b >= f
            break
        closed[s] = True
        for m in range(M):
            u0, u1, u2 = KU[m, 0], KU[m, 1], KU[m, 2]
            w0, w1, w2 = kv0 - u0, kv1 - u1, kv2 - u2  # the predecessor's k_v
            if abs(w0) > kv_max or abs(w1) > kv_max or abs(w2) > kv_max:
                continue
            if dv * dv * (w0 * w0 + w1 * w1 + w2 * w2) > vmax2:
                continue
            j0, j1, j2 = i0 - 2 * w0 - u0, i1 - 2 * w1 - u1, i2 - 2 * w2 - u2
            if j0 < 0 or j1 < 0 or j2 < 0 or j0 >= n_kp[0] or j1 >= n_kp[1] or j2 >= n_kp[2]:
                continue
            q = state_index(lo[0] + j0, lo[1] + j1, lo[2] + j2, w0, w1, w2, lo, n_kp, kv_max)
            if closed[q]:
                continue  # h_b consistent: a closed state's L is final
            p0 = anchor[0] + dp * (lo[0] + j0)
            p1 = anchor[1] + dp * (lo[1] + j1)
            p2 = anchor[2] + dp * (lo[2] + j2)
            b0, b1, b2 = unit * u0, unit * u1, unit * u2
            c = (b0 * b0 + b1 * b1 + b2 * b2) * tau
            for i in range(n_c):
                t = i * dt_c
                x0 = p0 + dv * w0 * t + b0 * t * t / 2
                x1 = p1 + dv * w1 * t + b1 * t * t / 2
                x2 = p2 + dv * w2 * t + b2 * t * t / 2
                if (x0 < box_lo[0] or x0 > box_hi[0] or x1 < box_lo[1] or x1 > box_hi[1]
                        or x2 < box_lo[2] or x2 > box_hi[2]):
                    c = np.inf
                    break
                w = dt_c / 2 if (i == 0 or i == n_c - 1) else dt_c
                c += w * v_max * _cell_rate(rate_c, c_origin, inv, x0, x1, x2)
            if not c < np.inf:
                continue
            nd = d + c
            if nd < L[q]:
                L[q] = nd
                heapq.heappush(heap, (nd + hb(lo[0] + j0, lo[1] + j1, lo[2] + j2),
                                      np.int64(q)))
    for s in range(L.shape[0]):
        if not closed[s]:
            L[s] = np.inf  # an open label is an upper bound, not a lower one
    return L, stop


def lattice_term(prims, cell_rate: np.ndarray, origin, res: float, anchor, goal, tol_p: float,
                 tol_v: float, box_lo, box_hi, lo, n_kp, kv_max: int, targets, start,
                 reach: float, hb_rate: float, cap: float = np.inf) -> tuple[np.ndarray, float]:
    """(L as an (N, 1, 1) array for kernels.effort_bound, B) of one problem (module
    docstring); ``cell_rate`` the heuristic's r(c) / v_max, ``targets`` (T, 6) keys."""
    k = np.ascontiguousarray(prims.k_u, np.int64)
    unit = float(prims.limits.a_max) / int(np.abs(k).max())
    L, B = relaxed_dijkstra(
        np.ascontiguousarray(cell_rate, float), np.asarray(origin, float), float(res),
        float(prims.limits.v_max), np.asarray(anchor, float), float(prims.dp), float(prims.dv),
        float(prims.tau), k, unit, np.asarray(lo, np.int64), np.asarray(n_kp, np.int64),
        int(kv_max), np.asarray(goal, float), float(tol_p), float(tol_v),
        np.asarray(box_lo, float), np.asarray(box_hi, float),
        np.ascontiguousarray(targets, np.int64).reshape(-1, 6), float(cap), float(hb_rate),
        np.asarray(start, float), float(reach))
    return L.reshape(-1, 1, 1), float(B)




def graph_lattice_term(graph, heuristic) -> tuple | None:
    """The lattice term of a LatticeGraph (with the effort tables and the heuristic's cell
    rates, i.e. the exposure cost in force), or None."""
    eff = graph._effort
    if eff is None or heuristic.cell_rate is None:
        return None
    step = graph.step
    if step.on_lattice:
        kv0 = np.round(graph.start_v / graph.prims.dv).astype(np.int64)
        targets = np.concatenate([np.zeros(3, np.int64), kv0])[None, :]
        reach = 0.0
    else:
        targets = np.concatenate([step.k_p, step.k_v], axis=1)
        reach = graph.prims.limits.v_max * graph.prims.tau
    (bmin, bmax), (lo_b, hi_b) = graph._box, graph._bounds
    box_lo = np.maximum(lo_b, lo_b if bmin is None else bmin)
    box_hi = np.minimum(hi_b, hi_b if bmax is None else bmax)
    g, pr = graph.goal, graph.prims
    hb_rate = heuristic.rate / heuristic.v_max
    L, stop = lattice_term(pr, heuristic.cell_rate, heuristic.origin, heuristic.resolution,
                           graph.anchor, g.p, g.tol_p, g.tol_v, box_lo, box_hi, eff.lo,
                           eff.n_kp, eff.kv_max, targets, graph.start_p, reach, hb_rate)
    return L, stop, hb_rate, reach


def lattice_params(term, start_p) -> dict:
    """The EDGE_PARAMS fields of the lattice term (kernels.py): F, h_b's rate, reach, start."""
    if term is None:
        return {"lat_floor": 0.0, "lat_rate": 0.0, "lat_reach": 0.0, "lat_start": np.zeros(3)}
    _, stop, rate, reach = term
    return {"lat_floor": stop, "lat_rate": rate, "lat_reach": reach, "lat_start": start_p}
