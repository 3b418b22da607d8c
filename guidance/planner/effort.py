"""The heuristic's dynamics term: per-axis effort tables of the ACC lattice (J_q and T together).

Symbols
    G_x(n, k_p, k_v)  the least sum of u_x^2 tau over at most n ACC steps taking axis x from
                      lattice keys (k_p, k_v) into its goal interval, |anchor_x + dp k_p - g_x|
                      <= tol_p and |dv k_v| <= tol_v, each step ending inside the flight box
                      with |dv k_v| <= v_max (keys step as primitives.lattice_step); value
                      iteration until G stops changing, at n = N
    n_low(p)          ceil((|p - goal| - tol_p) / (v_max tau)): a step moves at most v_max tau
                      (|v| <= v_max at both ends of a step and v is linear in t)
    D(p, k)           min over n_low <= n <= N of  rate_min tau n + sum_x G_x(min(n, N), k)
                      (kernels.effort_bound; rate_min = heuristic.py's ``rate``)

Why D bounds the cost-to-go. A path from node k that first enters the goal region after n*
steps has every axis inside its goal interval then, so its effort on axis x is >= G_x(n*),
and J_q = sum_x of those (|u|^2 = sum_x u_x^2); every edge costs at least rate_min tau on top
of its effort (cost.py: each cover sample lies beyond d_min, and seen >= 0). So the cost-to-go
is >= rate_min tau n* + sum_x G_x(n*) >= D (n* >= n_low). G_x does not grow with n (a key in
its goal interval costs 0 at every n) and is constant from N on, where the time term only
grows: so the min stops at max(N, n_low).

Why (docs/decisions.md, "Plan time with both cover costs"): the field's bound prices a second
at rate_min near walls (~2.5 with rho_c = 9) and knows nothing of accelerating from rest or
stopping at the goal; a path of the lattice pays 2 (a_max^2 tau) per axis-step of
acceleration, and its time is set by v_max *and* a_max. This term holds both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from guidance.planner.primitives import ControlSpace, PrimitiveSet

MAX_STEPS = 400  # value iterations at most (the tables converge within the box's crossing)


@dataclass(frozen=True)
class EffortTables:
    """G per axis: ``table`` (3, n_kp_max * n_kv, N + 1) with index (k_p - lo) n_kv + k_v +
    kv_max (inf past an axis's own n_kp; n last, so the kernel's loop over n reads in order);
    ``lo`` (3,) and ``n_kp`` (3,) the k_p range."""

    table: np.ndarray
    lo: np.ndarray
    n_kp: np.ndarray
    kv_max: int


def axis_levels(prims: PrimitiveSet) -> tuple[np.ndarray, np.ndarray]:
    """(k_u levels of one axis, their u_x^2 tau): the input set is a product over axes."""
    k = np.unique(prims.k_u[:, 0])
    unit = float(prims.limits.a_max) / int(k.max())
    return k, (k * unit) ** 2 * prims.tau


def axis_table(prims: PrimitiveSet, lo: int, hi: int, kv_max: int, goal_mask) -> np.ndarray:
    """G_x(n, k_p, k_v) for k_p in lo..hi, |k_v| <= kv_max: (N + 1, n_kp, n_kv)."""
    levels, cost = axis_levels(prims)
    return _value_iteration(np.ascontiguousarray(goal_mask), levels.astype(np.int64),
                            np.asarray(cost, float), int(lo), int(hi), int(kv_max), MAX_STEPS)


@njit(cache=True, nogil=True)
def _value_iteration(goal_mask, levels, cost, lo, hi, kv_max, max_steps):
    """G_x(0..N) of ``axis_table``: G_0 = 0 on the goal keys, inf elsewhere; G_{n+1} = the
    least cost[l] + G_n(successor by level l) over the successors inside the range (0 on the
    goal keys), until it stops changing. Compiled: the numpy loop took ~2 ms of every plan
    with the exposure term (docs/decisions.md, "fourth pass")."""
    nk, nv = goal_mask.shape
    out = np.empty((max_steps + 1, nk, nv))
    for a in range(nk):
        for b in range(nv):
            out[0, a, b] = 0.0 if goal_mask[a, b] else np.inf
    n = 0
    for _ in range(max_steps):
        changed = False
        for a in range(nk):
            for b in range(nv):
                best = 0.0
                if not goal_mask[a, b]:
                    best = np.inf
                    kv = b - kv_max
                    for lv in range(levels.shape[0]):
                        kp1, kv1 = lo + a + 2 * kv + levels[lv], kv + levels[lv]
                        if lo <= kp1 <= hi and abs(kv1) <= kv_max:
                            best = min(best, cost[lv] + out[n, kp1 - lo, kv1 + kv_max])
                out[n + 1, a, b] = best
                if best != out[n, a, b]:
                    changed = True
        if not changed:
            break
        n += 1
    return out[: n + 1].copy()


def effort_tables(prims: PrimitiveSet, anchor, goal_p, tol_p: float, tol_v: float,
                  box_lo, box_hi) -> EffortTables | None:
    """The tables of one problem (ACC only; None for JRK)."""
    if prims.control is not ControlSpace.ACC:
        return None
    anchor, goal_p = np.asarray(anchor, float), np.asarray(goal_p, float)
    dp, dv = prims.dp, prims.dv
    kv_max = int(np.floor(prims.limits.v_max / dv + 1e-9))
    # one key of margin each side: a superset of the keys the box admits keeps G a relaxation
    lo = np.floor((np.asarray(box_lo, float) - anchor) / dp).astype(np.int64) - 1
    hi = np.ceil((np.asarray(box_hi, float) - anchor) / dp).astype(np.int64) + 1
    kv = np.arange(-kv_max, kv_max + 1)
    tabs = []
    for ax in range(3):
        kp = np.arange(lo[ax], hi[ax] + 1)
        near = np.abs(anchor[ax] + dp * kp - goal_p[ax]) <= tol_p + 1e-9
        rest = np.abs(dv * kv) <= tol_v + 1e-9
        tabs.append(axis_table(prims, int(lo[ax]), int(hi[ax]), kv_max,
                               near[:, None] & rest[None, :]))
    n = max(len(t) for t in tabs)
    n_kp = hi - lo + 1
    width = int(n_kp.max()) * len(kv)
    table = np.full((3, width, n), np.inf)
    for ax, t in enumerate(tabs):
        t = np.concatenate([t, np.repeat(t[-1:], n - len(t), axis=0)])  # constant past its N
        table[ax, : t.shape[1] * t.shape[2], :] = t.reshape(n, -1).T
    return EffortTables(table=table, lo=lo, n_kp=n_kp, kv_max=kv_max)
