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
    kp = np.arange(lo, hi + 1)[:, None]
    kv = np.arange(-kv_max, kv_max + 1)[None, :]
    levels, cost = axis_levels(prims)
    nxt = []  # per level: (valid, k_p index, k_v index) of the successor
    for ku in levels:
        kp1, kv1 = kp + 2 * kv + ku, kv + ku
        ok = (kp1 >= lo) & (kp1 <= hi) & (np.abs(kv1) <= kv_max)
        nxt.append((ok, np.clip(kp1 - lo, 0, hi - lo), np.clip(kv1 + kv_max, 0, 2 * kv_max)))
    G = np.where(goal_mask, 0.0, np.inf)
    out = [G]
    for _ in range(MAX_STEPS):
        step = np.full(G.shape, np.inf)
        for (ok, i, j), c in zip(nxt, cost, strict=True):
            step = np.minimum(step, np.where(ok, c + G[i, j], np.inf))
        new = np.where(goal_mask, 0.0, step)
        if np.array_equal(new, G):
            break
        G = new
        out.append(G)
    return np.stack(out)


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
