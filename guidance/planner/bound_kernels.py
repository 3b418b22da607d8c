"""Numba kernels of the heuristic's per-node bounds: the field's h, the effort tables' D, L.

    heuristic_at(p)     the straight-line time bound, max'd with the cost-to-goal field W
                        (heuristic.py) read at p's voxel (``cell_value``)
    in_key_box(k)       keys (k_p, k_v) inside the effort tables' key box: lo <= k_p < lo +
                        n_kp and |k_v| <= kv_max per axis (effort.py); the one test of it
    state_index(k)      the compact index of keys in the box (-1 outside it): the lattice
                        term's numbering (relaxed_lattice.py), by the parity of k_p + k_v
    table_bound(k)      D of effort.py at keys k (0 outside the box)
    start_bound(p)      h_b of the lattice term: its backward search's bound from the start
    effort_bound(k, p)  the kernel's h beyond the field: D (+ W_x), max'd with L (or F - h_b)

Split out of kernels.py (the edge kernels) so that each bound is written once; kernels.py
re-exports them. Numba caches per source file: after editing this module delete
guidance/planner/__pycache__/*.nb[ic] (the callers in kernels.py, search_kernel.py and
lpastar_kernel.py inline it).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def cell_value(field, p, o, res):
    """The value of the heuristic's voxel (size ``res``, the field's own: it may be coarser
    than the map's) that holds p, clamped to the grid."""
    nx, ny, nz = field.shape
    ix = min(max(int(np.floor((p[0] - o[0]) / res)), 0), nx - 1)
    iy = min(max(int(np.floor((p[1] - o[1]) / res)), 0), ny - 1)
    iz = min(max(int(np.floor((p[2] - o[2]) / res)), 0), nz - 1)
    return field[ix, iy, iz]


@njit(cache=True, nogil=True)
def heuristic_at(p, fp, ip, geo, field):
    """h(p) (heuristic.py): inf when the cost-to-goal field says unreachable."""
    g = geo[0].goal
    lb = max(
        np.sqrt((p[0] - g[0]) ** 2 + (p[1] - g[1]) ** 2 + (p[2] - g[2]) ** 2) - fp[0].tol_p, 0.0
    )
    h = fp[0].h_rate * lb / fp[0].v_max
    if ip[0].field:
        D = cell_value(field, p, geo[0].origin, fp[0].h_res)
        if not np.isfinite(D):
            return np.inf
        h = max(h, (D - fp[0].slack) / fp[0].ratio)
    return h


@njit(cache=True, inline="always")
def in_key_box(k0, k1, k2, v0, v1, v2, lo, n_kp, kv_max):
    """Keys (k_p, k_v) inside the tables' key box (module docstring)."""
    i0, i1, i2 = k0 - lo[0], k1 - lo[1], k2 - lo[2]
    return not (i0 < 0 or i1 < 0 or i2 < 0 or i0 >= n_kp[0] or i1 >= n_kp[1] or i2 >= n_kp[2]
                or abs(v0) > kv_max or abs(v1) > kv_max or abs(v2) > kv_max)


@njit(cache=True, inline="always")
def state_index(k0, k1, k2, v0, v1, v2, lo, n_kp, kv_max):
    """The compact index of keys (k_p, k_v), or -1 outside the key box. Per axis a = (k_p - lo)
    nv + k_v + kv_max; every step keeps the parity of k_p + k_v (primitives.py), and nv is
    odd, so one problem's states share the parity of a per axis and a // 2 numbers them."""
    if not in_key_box(k0, k1, k2, v0, v1, v2, lo, n_kp, kv_max):
        return -1
    nv = 2 * kv_max + 1
    m1, m2 = (n_kp[1] * nv + 1) // 2, (n_kp[2] * nv + 1) // 2
    a0 = (k0 - lo[0]) * nv + v0 + kv_max
    a1 = (k1 - lo[1]) * nv + v1 + kv_max
    a2 = (k2 - lo[2]) * nv + v2 + kv_max
    return ((a0 // 2) * m1 + a1 // 2) * m2 + a2 // 2


@njit(cache=True, nogil=True)
def table_bound(table, kp0, kp1, kp2, kv0, kv1, kv2, gap, step, per_s, lo, n_kp, kv_max):
    """D of effort.py from ``table`` at keys (kp, kv): min over n >= n_low = ceil(gap / step)
    of per_s max(n, n_low) + sum_x G_x(n); 0 for keys outside the table."""
    if not in_key_box(kp0, kp1, kp2, kv0, kv1, kv2, lo, n_kp, kv_max):
        return 0.0
    nkv = 2 * kv_max + 1
    g0 = table[0, (kp0 - lo[0]) * nkv + kv0 + kv_max]
    g1 = table[1, (kp1 - lo[1]) * nkv + kv1 + kv_max]
    g2 = table[2, (kp2 - lo[2]) * nkv + kv2 + kv_max]
    n_low = max(int(np.ceil(gap / step - 1e-9)), 0)
    last = table.shape[2] - 1
    best = np.inf
    for n in range(min(n_low, last), last + 1):
        t = per_s * max(n, n_low)
        if t >= best:
            break  # the time term alone only grows from here
        d = t + g0[n] + g1[n] + g2[n]
        if d < best:
            best = d
    return best


@njit(cache=True, inline="always")
def start_bound(x0, x1, x2, rate, reach):
    """h_b of the lattice term (relaxed_lattice.py), at x = p - start: rate (|x| - reach)+, a
    consistent lower bound of the cost from the start; the backward search orders its open
    list by it, and ``effort_bound`` reads F - h_b where that search left a state open."""
    return rate * max(np.sqrt(x0 * x0 + x1 * x1 + x2 * x2) - reach, 0.0)


@njit(cache=True, nogil=True)
def effort_bound(kp, kv, p, fp, ip, geo, effort):
    """(W_x(p) - x_slack) / ratio (0 at least, and without the excess field) + D (effort.py:
    min over n >= n_low of rate_min tau n + sum_x G_x(n) at keys (kp, kv)), max'd with the
    lattice term L (relaxed_lattice.py) when ip.lattice; ``effort`` = (the tables, W_x, L).
    0 without the tables or for keys outside them. A closed L (finite) is returned alone: L
    >= D there (a relaxed path's samples cost >= rate_min tau an edge and its effort per axis
    >= G_x; tests/guidance/test_relaxed_lattice_kernel.py), so the tables' loop is skipped."""
    if not ip[0].effort:
        return 0.0
    kv_max, lo, n_kp = ip[0].eff_kv, ip[0].eff_lo, ip[0].eff_n
    s = state_index(kp[0], kp[1], kp[2], kv[0], kv[1], kv[2], lo, n_kp, kv_max)
    if s < 0:
        return 0.0
    lv = effort[2][s, 0, 0] if ip[0].lattice else np.inf
    if lv < np.inf and not ip[0].excess:
        return lv  # closed: L >= D (docstring)
    g = geo[0].goal
    dist = np.sqrt((p[0] - g[0]) ** 2 + (p[1] - g[1]) ** 2 + (p[2] - g[2]) ** 2)
    step = fp[0].v_max * fp[0].tau
    per_s = fp[0].h_rate * fp[0].tau
    best = table_bound(effort[0], kp[0], kp[1], kp[2], kv[0], kv[1], kv[2], dist - fp[0].tol_p,
                       step, per_s, lo, n_kp, kv_max)
    if ip[0].excess:
        wx = cell_value(effort[1], p, geo[0].origin, fp[0].h_res)
        best += max((wx - fp[0].x_slack) / fp[0].ratio, 0.0)
    if ip[0].lattice:  # L at the keys; F - h_b where left open (relaxed_lattice.py)
        if lv == np.inf:
            st = fp[0].lat_start
            lv = fp[0].lat_floor - start_bound(p[0] - st[0], p[1] - st[1], p[2] - st[2],
                                               fp[0].lat_rate, fp[0].lat_reach)
        best = max(best, lv)
    return best
