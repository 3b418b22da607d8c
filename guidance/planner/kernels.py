"""Numba kernels of the planner: edge evaluation (collision, cost, keys, heuristic).

Everything done per primitive sample is here; the search loops that call it are compiled too
(search_kernel.py, lpastar_kernel.py). One call evaluates all edges out of a node (``expand``)
or into one (``predecessors``). Lattice nodes are packed into one int64 (``encode``).

``edge`` per primitive (state p0, v0, a0, held input u for tau):
    collision samples uniform in time, spaced below resolution / 2 along the path (thin walls
    cannot fall between them), skipped where the last interpolated clearance already covers
    them; cover samples t_i = i tau / (I - 1), i = 0..I-1 (I = COVER_SAMPLES);
    valid      every sample inside the flight box, clearance d(p_i) - d_min > 0, |v_i| <= v_max,
               and (JRK) |a| <= a_max per axis at the end (a is linear in t);
    j_q        |u|^2 tau                                              (6.8)
    far        sum_i w_i (F_max - F(d(p_i))), trapezoid weights      (6.12), cost.py (b);
               d read from ``cover`` (the side distance, cover_field.py) when ip.sides, else
               from ``dist`` (the 3D field the clearance uses)
    seen       sum_i w_i max(lambda(p_i), 0), lambda the detection-rate field (``rate``,
               guidance.visibility; same grid and interpolation as d), only when w_seen > 0
    cost       j_q + rho_time tau + rho_c far + w_seen seen           cost.py (c)
    keys       integer lattice keys of the end state (rounded; exact on the lattice)
    h          heuristic of the end state: max(rate (|p - goal| - tol) / v_max, (W(p) - slack) /
               ratio), W the cost-to-goal field (heuristic.py), or inf when W says the goal is
               unreachable from there; with ``ip.effort`` also max'd with the effort tables'
               bound D of the end keys (effort.py) and L: bound_kernels.py, re-exported here.

Numba's on-disk cache (cache=True) keys each function on its own source file only: after
editing this module or bound_kernels.py, delete guidance/planner/__pycache__/*.nbi and *.nbc,
or the compiled callers in search_kernel.py and lpastar_kernel.py keep the old inlined code.

Parameters come in three records (EDGE_PARAMS ``fp``, LATTICE_BITS ``ip``, GEOMETRY ``geo``),
built by LatticeGraph through common.structs.record and read by field name.

The trilinear interpolation matches ``ObstacleMap.distance_at`` (scipy map_coordinates,
order 1, mode "nearest", -inf outside the bounds).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guidance.planner.bound_kernels import (  # noqa: F401 (re-exported: the kernels' h)
    cell_value,
    effort_bound,
    heuristic_at,
    table_bound,
)


@njit(cache=True, nogil=True)
def trilinear(dist, origin, res, lo, hi, p0, p1, p2):
    """Distance field at (p0, p1, p2) (m); -inf outside [lo, hi]."""
    if p0 < lo[0] or p0 > hi[0] or p1 < lo[1] or p1 > hi[1] or p2 < lo[2] or p2 > hi[2]:
        return -np.inf
    return trilinear_in(dist, origin[0], origin[1], origin[2], res, p0, p1, p2)


@njit(cache=True, inline="always")
def trilinear_in(dist, o0, o1, o2, res, p0, p1, p2):
    """``trilinear`` for a point known to be inside the bounds."""
    nx, ny, nz = dist.shape
    u0 = (p0 - o0) / res - 0.5
    u1 = (p1 - o1) / res - 0.5
    u2 = (p2 - o2) / res - 0.5
    i0 = int(np.floor(u0))
    i1 = int(np.floor(u1))
    i2 = int(np.floor(u2))
    f0, f1, f2 = u0 - i0, u1 - i1, u2 - i2
    a0, b0 = min(max(i0, 0), nx - 1), min(max(i0 + 1, 0), nx - 1)
    a1, b1 = min(max(i1, 0), ny - 1), min(max(i1 + 1, 0), ny - 1)
    a2, b2 = min(max(i2, 0), nz - 1), min(max(i2 + 1, 0), nz - 1)
    c00 = dist[a0, a1, a2] * (1 - f0) + dist[b0, a1, a2] * f0
    c10 = dist[a0, b1, a2] * (1 - f0) + dist[b0, b1, a2] * f0
    c01 = dist[a0, a1, b2] * (1 - f0) + dist[b0, a1, b2] * f0
    c11 = dist[a0, b1, b2] * (1 - f0) + dist[b0, b1, b2] * f0
    c0 = c00 * (1 - f1) + c10 * f1
    c1 = c01 * (1 - f1) + c11 * f1
    return c0 * (1 - f2) + c1 * f2


# The kernels' parameters: three one-element structured arrays (common.structs.record), read
# by name (fp[0].tau); LatticeGraph builds them. Records, not NamedTuples: the same memory
# loads as the packed arrays they replace (NamedTuples made a search 13 % slower, passed into
# every edge call; docs/decisions.md).
EDGE_PARAMS = np.dtype([  # ``fp``
    ("tau", "f8"),  # primitive duration, s
    ("res", "f8"),  # map resolution, m
    ("d_min", "f8"),  # clearance limit: vehicle radius + voxel half diagonal, m
    ("v_max", "f8"),  # m/s
    ("a_max", "f8"),  # m/s^2
    ("f_max", "f8"),  # cover potential F_max (cost.py)
    ("d_thr", "f8"),  # its distance threshold, m
    ("k", "f8"),  # its exponent
    ("rho_c", "f8"),  # cover weight of the edge cost
    ("rho_time", "f8"),  # time weight
    ("w_seen", "f8"),  # exposure weight: per unit of integrated detection rate (cost.py)
    ("dp", "f8"),  # lattice steps of position, velocity and acceleration
    ("dv", "f8"),
    ("da", "f8"),
    ("tol_p", "f8"),  # goal region tolerances
    ("tol_v", "f8"),
    ("tol_a", "f8"),
    ("slack", "f8"),  # heuristic (heuristic.py): slack and ratio of the field term,
    ("ratio", "f8"),
    ("h_rate", "f8"),  # the rate of the distance term,
    ("h_res", "f8"),  # and the field's voxel size
    ("x_slack", "f8"),  # slack of the excess field (heuristic.py, W_x)
    ("lat_floor", "f8"),  # the lattice term (relaxed_lattice.py): its stop value F,
    ("lat_rate", "f8"),  # h_b's rate and reach,
    ("lat_reach", "f8"),
    ("lat_start", "f8", (3,)),  # and the start it aims at
])
LATTICE_BITS = np.dtype([  # ``ip``
    ("jerk", "i8"),  # 1: JRK control space (state p, v, a); 0: ACC (p, v)
    ("bp", "i8"),  # bits of each offset-binary key field: position, velocity, acceleration
    ("bv", "i8"),
    ("ba", "i8"),
    ("field", "i8"),  # 1: the heuristic reads the cost-to-goal field
    ("tube", "i8"),  # 1: every sample must lie in the tube (refine.py)
    ("effort", "i8"),  # 1: h also holds the effort tables' bound (effort.py, ``effort``)
    ("eff_kv", "i8"),  # their |k_v| range,
    ("eff_lo", "i8", (3,)),  # first k_p per axis
    ("eff_n", "i8", (3,)),  # and number of k_p per axis
    ("excess", "i8"),  # 1: ``effort[1]`` is the excess field W_x (heuristic.py)
    ("sides", "i8"),  # 1: the potential reads ``cover`` (cover_field.py), else ``dist``
    ("lattice", "i8"),  # 1: ``effort[2]`` is the lattice term L (relaxed_lattice.py)
])
GEOMETRY = np.dtype([  # ``geo``, each (3,) NED m
    ("origin", "f8", (3,)),  # the map grid's origin
    ("lo", "f8", (3,)),  # map bounds
    ("hi", "f8", (3,)),
    ("box_lo", "f8", (3,)),  # flight box
    ("box_hi", "f8", (3,)),
    ("anchor", "f8", (3,)),  # position of lattice key 0
    ("goal", "f8", (3,)),  # goal region centre
])
SQRT3 = np.sqrt(3.0)
COVER_SAMPLES = 5  # I of (6.12): samples of the cover integral per primitive


@njit(cache=True, nogil=True)
def encode(kp, kv, ka, ip):
    """Pack integer keys into one int64 (offset binary fields); -1 when a field overflows."""
    key = 0
    for ax in range(3):
        for val, bits in ((kp[ax], ip[0].bp), (kv[ax], ip[0].bv), (ka[ax], ip[0].ba)):
            half = 1 << (bits - 1)
            if val < -half or val >= half:
                return -1
            key = (key << bits) | (val + half)
    return key


@njit(cache=True, nogil=True)
def decode(key, ip):
    kp = np.empty(3, np.int64)
    kv = np.empty(3, np.int64)
    ka = np.empty(3, np.int64)
    for ax in range(2, -1, -1):
        for which in range(2, -1, -1):
            bits = ip[0].bp if which == 0 else (ip[0].bv if which == 1 else ip[0].ba)
            half = 1 << (bits - 1)
            val = (key & ((1 << bits) - 1)) - half
            key >>= bits
            if which == 0:
                kp[ax] = val
            elif which == 1:
                kv[ax] = val
            else:
                ka[ax] = val
    return kp, kv, ka


@njit(cache=True, nogil=True)
def key_position(key, fp, ip, geo):
    """Position of a packed lattice key as a tuple (x, y, z): ``key_state``'s first output
    without its arrays, for loops that only need where a node is (an allocation there cost
    more than the rest of the loop body)."""
    bp, bv, ba = ip[0].bp, ip[0].bv, ip[0].ba
    k = key >> (ba + bv)
    z = (k & ((1 << bp) - 1)) - (1 << (bp - 1))
    k >>= bp + ba + bv
    y = (k & ((1 << bp) - 1)) - (1 << (bp - 1))
    k >>= bp + ba + bv
    x = (k & ((1 << bp) - 1)) - (1 << (bp - 1))
    o, dp = geo[0].anchor, fp[0].dp
    return (o[0] + dp * x, o[1] + dp * y, o[2] + dp * z)


@njit(cache=True, nogil=True)
def key_state(key, fp, ip, geo):
    """Continuous (p, v, a) of a packed lattice key."""
    kp, kv, ka = decode(key, ip)
    p = geo[0].anchor + fp[0].dp * kp
    v = fp[0].dv * kv
    a = fp[0].da * ka if ip[0].jerk else np.zeros(3)
    return p, v, a


@njit(cache=True, nogil=True)
def edge(p0, v0, a0, u, fp, ip, geo, dist, cover, rate, tube, out_p, out_v, out_a):
    """One primitive from (p0, v0, a0) holding u for tau. Returns (valid, j_q, far, seen) and
    writes
    the end state. Collision samples are uniform in time, at most resolution / 2 apart along
    the path; a sample within (d - d_min) / sqrt(3) of path length of the last interpolated one
    (the interpolant's Lipschitz bound) is known free and not interpolated. Every m-th sample
    is one of the COVER_SAMPLES samples of the cover integral (6.12) and, when
    fp[0].w_seen > 0, of the exposure integral over ``rate`` (map-shaped; else (1, 1, 1)).
    With ip[0].tube set, every sample's voxel must also be set in ``tube`` (refine.py)."""
    jerk = ip[0].jerk == 1
    tau = fp[0].tau
    vmax = fp[0].v_max
    if jerk:
        j0, j1, j2 = u[0], u[1], u[2]
        b0, b1, b2 = a0[0], a0[1], a0[2]
    else:
        j0 = j1 = j2 = 0.0
        b0, b1, b2 = u[0], u[1], u[2]
    e0 = v0[0] + b0 * tau + j0 * tau * tau / 2
    e1 = v0[1] + b1 * tau + j1 * tau * tau / 2
    e2 = v0[2] + b2 * tau + j2 * tau * tau / 2
    if jerk:
        speed = vmax
    else:
        speed = max(
            np.sqrt(v0[0] ** 2 + v0[1] ** 2 + v0[2] ** 2), np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        )
        if speed > vmax * (1 + 1e-9):
            return False, 0.0, 0.0, 0.0
    # n = m (I - 1) + 1 collision samples, every m-th one also a cover sample of (6.12)
    n_cover = COVER_SAMPLES
    m = max(int(np.ceil(speed * tau / (0.5 * fp[0].res) / (n_cover - 1) - 1e-9)), 1)
    n = m * (n_cover - 1) + 1
    dt = tau / (n - 1)
    dt_c = tau / (n_cover - 1)
    step = speed * dt  # path length bound between samples
    # scalars once (the flight box is clipped to the map bounds: outside them d = -inf)
    bl0, bl1, bl2 = (
        max(geo[0].box_lo[0], geo[0].lo[0]),
        max(geo[0].box_lo[1], geo[0].lo[1]),
        max(geo[0].box_lo[2], geo[0].lo[2]),
    )
    bh0, bh1, bh2 = (
        min(geo[0].box_hi[0], geo[0].hi[0]),
        min(geo[0].box_hi[1], geo[0].hi[1]),
        min(geo[0].box_hi[2], geo[0].hi[2]),
    )
    o0, o1, o2 = geo[0].origin[0], geo[0].origin[1], geo[0].origin[2]
    res = fp[0].res
    pa0, pa1, pa2 = p0[0], p0[1], p0[2]
    va0, va1, va2 = v0[0], v0[1], v0[2]
    fmax, dthr, kpow, dmin = fp[0].f_max, fp[0].d_thr, fp[0].k, fp[0].d_min
    vmax2 = vmax * vmax * (1 + 1e-9)
    far = 0.0
    seen = 0.0
    sight = fp[0].w_seen > 0.0
    safe = -1.0  # path length from the last interpolated sample known collision-free
    since = 0.0
    simple = not jerk and not ip[0].tube  # only the clearance and the box to check
    for i in range(n):
        sample = i % m == 0
        since += step
        if simple and not sample and since < safe:
            continue  # within the clearance (and box margin) of the last interpolated sample
        t = i * dt
        t2 = t * t / 2
        t3 = t * t * t / 6
        x0 = pa0 + va0 * t + b0 * t2 + j0 * t3
        x1 = pa1 + va1 * t + b1 * t2 + j1 * t3
        x2 = pa2 + va2 * t + b2 * t2 + j2 * t3
        if x0 < bl0 or x0 > bh0 or x1 < bl1 or x1 > bh1 or x2 < bl2 or x2 > bh2:
            return False, 0.0, 0.0, 0.0
        if jerk:
            w0 = va0 + b0 * t + j0 * t * t / 2
            w1 = va1 + b1 * t + j1 * t * t / 2
            w2 = va2 + b2 * t + j2 * t * t / 2
            if w0 * w0 + w1 * w1 + w2 * w2 > vmax2:
                return False, 0.0, 0.0, 0.0
        if ip[0].tube:
            ix = min(max(int(np.floor((x0 - o0) / res)), 0), tube.shape[0] - 1)
            iy = min(max(int(np.floor((x1 - o1) / res)), 0), tube.shape[1] - 1)
            iz = min(max(int(np.floor((x2 - o2) / res)), 0), tube.shape[2] - 1)
            if not tube[ix, iy, iz]:
                return False, 0.0, 0.0, 0.0
        if not sample and since < safe:
            continue
        d = trilinear_in(dist, o0, o1, o2, res, x0, x1, x2)
        if d - dmin <= 0.0:
            return False, 0.0, 0.0, 0.0
        safe = (d - dmin) / SQRT3
        if simple:
            safe = min(safe, x0 - bl0, bh0 - x0, x1 - bl1, bh1 - x1, x2 - bl2, bh2 - x2)
        since = 0.0
        if sample:
            w = dt_c / 2 if (i == 0 or i == n - 1) else dt_c
            if ip[0].sides:
                d = trilinear_in(cover, o0, o1, o2, res, x0, x1, x2)
            if d >= dthr:
                far += w * fmax
            elif kpow == 1.0:
                far += w * fmax * d / dthr
            else:
                far += w * (fmax - fmax * (1.0 - d / dthr) ** kpow)
            if sight:
                seen += w * max(trilinear_in(rate, o0, o1, o2, res, x0, x1, x2), 0.0)
    out_p[0] = p0[0] + v0[0] * tau + b0 * tau * tau / 2 + j0 * tau**3 / 6
    out_p[1] = p0[1] + v0[1] * tau + b1 * tau * tau / 2 + j1 * tau**3 / 6
    out_p[2] = p0[2] + v0[2] * tau + b2 * tau * tau / 2 + j2 * tau**3 / 6
    out_v[0], out_v[1], out_v[2] = e0, e1, e2
    amax = fp[0].a_max * (1 + 1e-9)
    if jerk:
        out_a[0], out_a[1], out_a[2] = b0 + j0 * tau, b1 + j1 * tau, b2 + j2 * tau
        if abs(out_a[0]) > amax or abs(out_a[1]) > amax or abs(out_a[2]) > amax:
            return False, 0.0, 0.0, 0.0
    else:
        out_a[0] = out_a[1] = out_a[2] = 0.0
    jq = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * tau
    return True, jq, far, seen


@njit(cache=True, nogil=True)
def edge_cost(jq, far, seen, fp):
    """The searched cost of one edge from ``edge``'s terms (cost.py (c)); the exposure term
    is added only when weighted, so w_seen = 0 gives today's sums bit for bit."""
    c = jq + fp[0].rho_time * fp[0].tau + fp[0].rho_c * far
    if fp[0].w_seen > 0.0:
        c += fp[0].w_seen * seen
    return c


@njit(cache=True, nogil=True)
def in_goal(p, v, a, fp, geo):
    g = geo[0].goal
    dp2 = (p[0] - g[0]) ** 2 + (p[1] - g[1]) ** 2 + (p[2] - g[2]) ** 2
    v2 = v[0] ** 2 + v[1] ** 2 + v[2] ** 2
    a2 = a[0] ** 2 + a[1] ** 2 + a[2] ** 2
    return dp2 <= fp[0].tol_p ** 2 and v2 <= fp[0].tol_v ** 2 and a2 <= fp[0].tol_a ** 2


@njit(cache=True, nogil=True)
def expand(p, v, a, U, fp, ip, geo, dist, cover, rate, field, tube, effort):
    """All edges out of state (p, v, a) under inputs U (M, 3).

    Returns (valid, keys, cost, j_q, far, h, goal, seen) per input; ``keys`` are the packed end
    keys.
    """
    M = U.shape[0]
    valid = np.zeros(M, np.bool_)
    keys = np.full(M, -1, np.int64)
    cost = np.full(M, np.inf)
    jq = np.zeros(M)
    far = np.zeros(M)
    seen = np.zeros(M)
    h = np.full(M, np.inf)
    goal = np.zeros(M, np.bool_)
    p1 = np.empty(3)
    v1 = np.empty(3)
    a1 = np.empty(3)
    kp = np.empty(3, np.int64)
    kv = np.empty(3, np.int64)
    ka = np.empty(3, np.int64)
    anchor = geo[0].anchor
    for m in range(M):
        ok, q, f, e = edge(p, v, a, U[m], fp, ip, geo, dist, cover, rate, tube, p1, v1, a1)
        if not ok:
            continue
        hm = heuristic_at(p1, fp, ip, geo, field)
        if not np.isfinite(hm):
            continue  # the relaxed voxel graph cannot reach the goal from there: prune
        for ax in range(3):
            kp[ax] = int(np.rint((p1[ax] - anchor[ax]) / fp[0].dp))
            kv[ax] = int(np.rint(v1[ax] / fp[0].dv))
            ka[ax] = int(np.rint(a1[ax] / fp[0].da)) if ip[0].jerk else 0
        k = encode(kp, kv, ka, ip)
        if k < 0:
            continue
        if ip[0].effort:
            hm = max(hm, effort_bound(kp, kv, p1, fp, ip, geo, effort))
            if not np.isfinite(hm):
                continue  # the relaxed lattice cannot reach the goal from there: prune
        valid[m] = True
        keys[m] = k
        jq[m], far[m], seen[m], h[m] = q, f, e, hm
        cost[m] = edge_cost(q, f, e, fp)
        goal[m] = in_goal(p1, v1, a1, fp, geo)
    return valid, keys, cost, jq, far, h, goal, seen


@njit(cache=True, nogil=True)
def expand_key(key, U, fp, ip, geo, dist, cover, rate, field, tube, effort):
    """``expand`` from a packed lattice key."""
    p, v, a = key_state(key, fp, ip, geo)
    return expand(p, v, a, U, fp, ip, geo, dist, cover, rate, field, tube, effort)


@njit(cache=True, nogil=True)
def predecessors(key, KU, U, fp, ip, geo, dist, cover, rate, field, tube):
    """Lattice predecessors of ``key``: under input m, pred m reaches key (inverse step).

    Returns (valid (M,), pred keys (M,), cost (M,)) of the edges pred -> key."""
    M = U.shape[0]
    kp, kv, ka = decode(key, ip)
    valid = np.zeros(M, np.bool_)
    pk = np.full(M, -1, np.int64)
    cost = np.full(M, np.inf)
    p1 = np.empty(3)
    v1 = np.empty(3)
    a1 = np.empty(3)
    kp0 = np.empty(3, np.int64)
    kv0 = np.empty(3, np.int64)
    ka0 = np.empty(3, np.int64)
    if not np.isfinite(heuristic_at(key_state(key, fp, ip, geo)[0], fp, ip, geo, field)):
        return valid, pk, cost  # pruned node: no edges into it (as in ``expand``)
    for m in range(M):
        for ax in range(3):
            if ip[0].jerk:
                ka0[ax] = ka[ax] - KU[m, ax]
                kv0[ax] = kv[ax] - 2 * ka0[ax] - KU[m, ax]
                kp0[ax] = kp[ax] - 3 * kv0[ax] - 3 * ka0[ax] - KU[m, ax]
            else:
                ka0[ax] = 0
                kv0[ax] = kv[ax] - KU[m, ax]
                kp0[ax] = kp[ax] - 2 * kv0[ax] - KU[m, ax]
        k0 = encode(kp0, kv0, ka0, ip)
        if k0 < 0:
            continue
        p, v, a = key_state(k0, fp, ip, geo)
        ok, q, f, e = edge(p, v, a, U[m], fp, ip, geo, dist, cover, rate, tube, p1, v1, a1)
        if not ok:
            continue
        valid[m] = True
        pk[m] = k0
        cost[m] = edge_cost(q, f, e, fp)
    return valid, pk, cost
