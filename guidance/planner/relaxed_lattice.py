"""The heuristic's lattice term: a search backward over the ACC lattice with relaxed edge costs.

Symbols
    s = (k_p, k_v)   a lattice state in the effort tables' key box (effort.py: lo, n_kp, kv_max),
                     numbered by bound_kernels.state_index (the parity of k_p + k_v halves
                     each axis)
    c'(s, u)         relaxed edge cost: |u|^2 tau + sum_i w_i r_c(cell(p_i)) v_max, p_i the
                     edge's COVER_SAMPLES samples (trapezoid weights w_i, kernels.edge), r_c the
                     heuristic's rate per metre on the map's voxels (heuristic.py
                     ``cell_rate``: a lower bound of the searched rate at any collision-free
                     sample in the voxel, exposure included; inf where it is not traversable);
                     edges with a sample outside the flight box are left out
    L(s)             min over relaxed paths from s into the goal states (|p - goal| <= tol_p,
                     |v| <= tol_v) of the sum of c'
    h_b(s)           a consistent lower bound of the cost from the start to s: rate_min (|p -
                     start| - reach)+ / v_max (an edge costs >= rate_min tau and moves <= v_max
                     tau; reach = v_max tau off the lattice, whose targets are the first step's
                     states; bound_kernels.start_bound). The start's effort tables read at the
                     reversed velocity (a path reversed in time is a lattice path of the same
                     cost), or a weight of them, close up to 4 x fewer states but leave F - h_b
                     too weak and cost a table read per push: no weight paid (docs/decisions.md,
                     "third pass"), so h_b stays this simple
    F                the f = L + h_b at which the search stops: the start (or, off the lattice,
                     the first of its first-step states) taken from the open list

The search is A* from the goal states towards the start with h_b. With h_b consistent, every
closed state's L is exact, and every state not closed has L(s) + h_b(s) >= F (f does not
fall along a path), so the kernel reads L(s) where closed and F - h_b(s) elsewhere
(bound_kernels.effort_bound).

How it runs (docs/decisions.md, "second pass (plantime2 branch)" and "third pass (plantime3
branch)"): an indexed binary heap (one entry per state, its key lowered in place), a bit per
state for closed, the edges into a state tabulated by its k_v (``_predecessors``: the
predecessor's index is the state's less a constant), the cover samples' cells read from
per-axis integer tables of flat offsets (``_sample_cells``: every sample of a lattice edge lies
on a dp / 16 grid; one sign test for the box), and an edge dropped as soon as its samples so
far and the least the rest can cost cannot lower its end's label. Against plain Dijkstra on
keys: tests/guidance/test_relaxed_lattice_kernel.py.

Why it bounds the cost-to-go. Every searched edge costs j_q + sum_i w_i rate(p_i) (cost.py (c),
kernels.edge) with rate(p_i) >= r_c(cell(p_i)) v_max, and is a lattice edge whose samples lie
in the box: so c' <= c edge by edge, and a searched path is a relaxed path (the relaxed graph
drops the clearance test between samples, keeps every edge the search can take). L is thus
admissible, and consistent (L(s) <= c'(s, u) + L(s') <= c(s, u) + L(s')).

Why (docs/decisions.md, "Plan time with exposure under 1.25x"): the field's bounds (W, W_x + D)
let the relaxed path hug walls at d_min, turn corners at v_max and start and stop at once;
with both cover costs h(start) was 48 against a plan of 104 and A* expanded 16k nodes. L sees
the dynamics and the rate together: L(start) 93.2 there, 352 expansions; on the map's own
voxels (not the field's 2^3 blocks) L(start) 94.4 and 285 expansions (third pass).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guidance.planner.bound_kernels import start_bound, state_index
from guidance.planner.kernels import COVER_SAMPLES


@njit(cache=True, inline="always")
def _place(hk, hv, pos, i, key, s):
    """Entry i of the heap := (key, s)."""
    hk[i], hv[i] = key, s
    pos[s] = i


@njit(cache=True, nogil=True)
def _heap_set(hk, hv, pos, size, s, key):
    """Queue s under ``key`` or lower its key (an indexed binary heap: one entry per state,
    no stale entries); returns the new size."""
    i = pos[s]
    if i < 0:
        i = size
        size += 1
        hv[i] = s
    elif key >= hk[i]:
        return size
    hk[i] = key
    while i > 0:
        j = (i - 1) >> 1
        if hk[j] <= key:
            break
        _place(hk, hv, pos, i, hk[j], hv[j])
        i = j
    _place(hk, hv, pos, i, key, s)
    return size


@njit(cache=True, nogil=True)
def _heap_pop(hk, hv, pos, size):
    """Drop the least entry (hk[0], hv[0]); returns the new size."""
    pos[hv[0]] = -1
    size -= 1
    if size == 0:
        return 0
    key, s = hk[size], hv[size]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= size:
            break
        if a + 1 < size and hk[a + 1] < hk[a]:
            a += 1
        if hk[a] >= key:
            break
        _place(hk, hv, pos, i, hk[a], hv[a])
        i = a
    _place(hk, hv, pos, i, key, s)
    return size


@njit(cache=True, nogil=True)
def _predecessors(KU, kv_max, dv, vmax2, q_unit, m1, m2):
    """The edges into a state, by its k_v (code ((k_v0 + kv_max) nv + k_v1 + kv_max) nv +
    k_v2 + kv_max): edges first[c] .. first[c + 1] - 1, each with the predecessor's k_p less
    the state's (-dj: k_p' = k_p - 2 w - u for the predecessor's k_v w = k_v - u), its
    state_index less the state's (-dq: per axis a = (k_p - lo) nv + k_v + kv_max drops by
    (2 w + u) nv + u, even, so a // 2 by half that), the effort |u|^2 tau (cq) and the cover
    samples' offsets in dp / S from S k_p' (off: 2 w i (I - 1) + u i^2, ``_sample_cells``).
    The predecessors keep |w| <= kv_max per axis and |dv w| <= v_max."""
    nv = 2 * kv_max + 1
    n1 = COVER_SAMPLES - 1
    M = KU.shape[0]
    nc = nv * nv * nv
    first = np.zeros(nc + 1, np.int64)
    dj = np.empty((nc * M, 3), np.int64)
    dq = np.empty(nc * M, np.int64)
    cq = np.empty(nc * M)
    off = np.empty((nc * M, COVER_SAMPLES, 3), np.int64)
    n = 0
    for c in range(nc):
        kv = (c // (nv * nv) - kv_max, (c // nv) % nv - kv_max, c % nv - kv_max)
        for m in range(M):
            u = (KU[m, 0], KU[m, 1], KU[m, 2])
            w = (kv[0] - u[0], kv[1] - u[1], kv[2] - u[2])
            if abs(w[0]) > kv_max or abs(w[1]) > kv_max or abs(w[2]) > kv_max:
                continue
            if dv * dv * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) > vmax2:
                continue
            da = np.empty(3, np.int64)
            for ax in range(3):
                dj[n, ax] = 2 * w[ax] + u[ax]
                da[ax] = ((2 * w[ax] + u[ax]) * nv + u[ax]) // 2
                for i in range(COVER_SAMPLES):
                    off[n, i, ax] = 2 * w[ax] * i * n1 + u[ax] * i * i
            dq[n] = (da[0] * m1 + da[1]) * m2 + da[2]
            cq[n] = q_unit * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            n += 1
        first[c + 1] = n
    return first, dj, dq, cq, off


@njit(cache=True, nogil=True)
def finite_min(a):
    """The least finite value of ``a`` (0 when there is none)."""
    m = np.inf
    for x in a.ravel():
        if x < m:
            m = x
    return m if m < np.inf else 0.0


OUT = -(1 << 40)  # ``_sample_cells``' entry outside the flight box: any sum with it is < 0


@njit(cache=True, nogil=True)
def _sample_cells(shape, o, inv, anchor, dp, lo, n_kp, kv_max, ku_max, box_lo, box_hi):
    """(tab, m_lo): per axis, the cell (clamped to the grid) of the coordinate anchor + dp m /
    S, S = (I - 1)^2, times the axis's stride in the flattened rate array, at tab[axis, m -
    m_lo[axis]]; OUT outside the flight box (so a sample's flat index t0 + t1 + t2 is < 0
    outside it). Every cover sample of a lattice edge lies on these points (sample i of the
    edge from (k_p, k_v) with input k_u: m = S k_p + 2 k_v i (I - 1) + k_u i^2, since dv = 2
    dp / tau and unit tau^2 = 2 dp): the kernel reads its cell with three integer look-ups."""
    n1 = COVER_SAMPLES - 1
    S = n1 * n1
    span = 2 * kv_max * n1 * n1 + ku_max * n1 * n1  # the most a sample lies off S k_p
    stride = (shape[1] * shape[2], shape[2], 1)
    m_lo = np.empty(3, np.int64)
    width = 0
    for ax in range(3):
        m_lo[ax] = S * lo[ax] - span
        width = max(width, S * (n_kp[ax] - 1) + 2 * span + 1)
    tab = np.full((3, width), OUT, np.int64)
    for ax in range(3):
        for m in range(S * (n_kp[ax] - 1) + 2 * span + 1):
            x = anchor[ax] + dp * (m + m_lo[ax]) / S
            if x < box_lo[ax] - 1e-9 or x > box_hi[ax] + 1e-9:
                continue  # (the margin keeps every sample the search's own test admits)
            c = min(max(int(np.floor((x - o[ax]) * inv)), 0), shape[ax] - 1)
            tab[ax, m] = c * stride[ax]
    return tab, m_lo


@njit(cache=True, nogil=True)
def relaxed_dijkstra(rate_c, c_origin, c_res, v_max, anchor, dp, dv, tau, KU, unit, lo, n_kp,
                     kv_max, goal, tol_p, tol_v, box_lo, box_hi, targets, cap, hb_rate, start,
                     reach, r_min=-1.0):
    """(L over ``state_index``, inf where unsettled; B). The states share the parity of the
    first target (the start). Stops at the first of the ``targets`` ((T, 6) int64 keys (k_p,
    k_v)) settled, or past ``cap``; B = inf when the search ran out (every reachable state
    settled: inf is then unreachable). With ``hb_rate`` > 0 it is A* towards ``start`` (h_b
    below) and the stop value F bounds the states left open by L >= F - h_b. ``r_min``: the
    least finite rate of ``rate_c`` when known (heuristic.py keeps it with the rates; the scan
    is ~0.3 ms a plan), else < 0."""
    nv = 2 * kv_max + 1
    m0, m1, m2 = (n_kp[0] * nv + 1) // 2, (n_kp[1] * nv + 1) // 2, (n_kp[2] * nv + 1) // 2

    def hb(k0, k1, k2):
        """h_b: a consistent lower bound of the cost from the start (module docstring)."""
        return start_bound(anchor[0] + dp * k0 - start[0], anchor[1] + dp * k1 - start[1],
                           anchor[2] + dp * k2 - start[2], hb_rate, reach)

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
    N = L.shape[0]
    hk, hv = np.empty(N), np.empty(N, np.int64)  # the open list: an indexed heap
    pos = np.full(N, -1, np.int32)  # s's place in it, -1 when not queued
    closed = np.zeros((N >> 6) + 1, np.uint64)  # a bit per state (fits the cache)
    size = 0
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
                            size = _heap_set(hk, hv, pos, size, s,
                                             hb(lo[0] + i0, lo[1] + i1, lo[2] + i2))
    n_c = COVER_SAMPLES
    dt_c = tau / (n_c - 1)
    wts = np.full(n_c, dt_c * v_max)  # the trapezoid's weights, per metre of rate
    wts[0] = wts[n_c - 1] = dt_c * v_max / 2
    rate = rate_c.ravel()
    tab, m_lo = _sample_cells(rate_c.shape, c_origin, 1.0 / c_res, anchor, dp, lo, n_kp,
                              kv_max, np.abs(KU).max(), box_lo, box_hi)
    S = (n_c - 1) * (n_c - 1)
    if r_min < 0.0:
        r_min = finite_min(rate_c)
    rest = np.zeros(n_c)  # rest[i]: the least samples i..I-2 cost (the last is s's own cell)
    for i in range(n_c - 2, -1, -1):
        rest[i] = rest[i + 1] + wts[i] * r_min
    first, dj, dq, cq, off = _predecessors(KU, kv_max, dv, v_max * v_max * (1 + 1e-9),
                                           unit * unit * tau, m1, m2)
    stop = np.inf
    while size > 0:
        f, s = hk[0], hv[0]
        size = _heap_pop(hk, hv, pos, size)
        if want[s] or f > cap:
            stop = f  # every state still open has L + h_b >= f
            break
        d = L[s]
        closed[s >> 6] |= np.uint64(1) << np.uint64(s & 63)
        a2 = 2 * (s % m2) + par[2]
        a1 = 2 * ((s // m2) % m1) + par[1]
        a0 = 2 * (s // (m1 * m2)) + par[0]
        i0, i1, i2 = a0 // nv, a1 // nv, a2 // nv
        kv0, kv1, kv2 = a0 % nv - kv_max, a1 % nv - kv_max, a2 % nv - kv_max
        # every edge into s ends at s: its last sample's cell is s's own
        t = (tab[0, S * (lo[0] + i0) - m_lo[0]] + tab[1, S * (lo[1] + i1) - m_lo[1]]
             + tab[2, S * (lo[2] + i2) - m_lo[2]])
        if t < 0:
            continue  # s outside the flight box: no edge ends there
        c_last = wts[n_c - 1] * rate[t]
        vc = ((kv0 + kv_max) * nv + kv1 + kv_max) * nv + kv2 + kv_max
        for e in range(first[vc], first[vc + 1]):
            j0, j1, j2 = i0 - dj[e, 0], i1 - dj[e, 1], i2 - dj[e, 2]
            if j0 < 0 or j1 < 0 or j2 < 0 or j0 >= n_kp[0] or j1 >= n_kp[1] or j2 >= n_kp[2]:
                continue
            q = s - dq[e]  # state_index of the predecessor
            if (closed[q >> 6] >> np.uint64(q & 63)) & np.uint64(1):
                continue  # closed (h_b consistent: its L is final)
            lq = L[q]
            c = cq[e]
            if d + c + c_last + rest[0] >= lq:
                continue  # cannot improve q: its other samples cost at least rest[0]
            e0 = S * (lo[0] + j0) - m_lo[0]
            e1 = S * (lo[1] + j1) - m_lo[1]
            e2 = S * (lo[2] + j2) - m_lo[2]
            for i in range(n_c - 1):
                t = tab[0, e0 + off[e, i, 0]] + tab[1, e1 + off[e, i, 1]] \
                    + tab[2, e2 + off[e, i, 2]]
                if t < 0:  # outside the flight box
                    c = np.inf
                    break
                c += wts[i] * rate[t]
                if d + c + c_last + rest[i + 1] >= lq:
                    c = np.inf  # cannot improve q any more
                    break
            if not c < np.inf:
                continue
            nd = d + (c + c_last)
            if nd < lq:
                L[q] = nd
                size = _heap_set(hk, hv, pos, size, q,
                                 nd + hb(lo[0] + j0, lo[1] + j1, lo[2] + j2))
    # an open label is an upper bound, not a lower one: the open states are the heap's and
    # the one taken last (stopped at), the rest of L is inf or closed
    for i in range(size):
        L[hv[i]] = np.inf
    if stop < np.inf:
        L[s] = np.inf
    return L, stop


def lattice_term(prims, cell_rate: np.ndarray, origin, res: float, anchor, goal, tol_p: float,
                 tol_v: float, box_lo, box_hi, lo, n_kp, kv_max: int, targets, start,
                 reach: float, hb_rate: float, cap: float = np.inf,
                 r_min: float = -1.0) -> tuple[np.ndarray, float]:
    """(L as an (N, 1, 1) array for kernels.effort_bound, B) of one problem (module
    docstring); ``cell_rate`` the heuristic's r(c) / v_max on voxels of size ``res``,
    ``targets`` (T, 6) keys."""
    k = np.ascontiguousarray(prims.k_u, np.int64)
    unit = float(prims.limits.a_max) / int(np.abs(k).max())
    L, B = relaxed_dijkstra(
        np.ascontiguousarray(cell_rate), np.asarray(origin, float), float(res),
        float(prims.limits.v_max), np.asarray(anchor, float), float(prims.dp), float(prims.dv),
        float(prims.tau), k, unit, np.asarray(lo, np.int64), np.asarray(n_kp, np.int64),
        int(kv_max), np.asarray(goal, float), float(tol_p), float(tol_v),
        np.asarray(box_lo, float), np.asarray(box_hi, float),
        np.ascontiguousarray(targets, np.int64).reshape(-1, 6), float(cap), float(hb_rate),
        np.asarray(start, float), float(reach), float(r_min))
    return L.reshape(-1, 1, 1), float(B)


def graph_lattice_term(graph, heuristic) -> tuple | None:
    """The lattice term of a LatticeGraph (with the effort tables and the heuristic's cell
    rates, i.e. the exposure cost in force), or None: (L, F, h_b's rate, reach)."""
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
    box_lo, box_hi = graph.flight_box()
    g, pr = graph.goal, graph.prims
    hb_rate = heuristic.rate / heuristic.v_max
    L, stop = lattice_term(pr, heuristic.cell_rate, heuristic.origin, heuristic.cell_res,
                           graph.anchor, g.p, g.tol_p, g.tol_v, box_lo, box_hi, eff.lo,
                           eff.n_kp, eff.kv_max, targets, graph.start_p, reach, hb_rate,
                           r_min=heuristic.cell_rate_min)
    return L, stop, hb_rate, reach


def lattice_params(term, start_p) -> dict:
    """The EDGE_PARAMS fields of the lattice term (kernels.py): F, h_b's rate, reach, start."""
    if term is None:
        return {"lat_floor": 0.0, "lat_rate": 0.0, "lat_reach": 0.0, "lat_start": np.zeros(3)}
    _, stop, rate, reach = term
    return {"lat_floor": stop, "lat_rate": rate, "lat_reach": reach, "lat_start": start_p}
