"""The initial iterate of the barrier method: warm start shift, cold start, and the pull inside.

The infeasible-start method (2.26)-(2.33) lets C z = b fail but needs P z < h strictly.

Warm start: the previous plan moved one stage earlier; the last stage repeats u_{T-1} and
pads x_T <- A x_{T-1} + B u_{T-1} + w (the dynamics), never zeros. nu is shifted the same way.
Cold start: u_t = u_ref_t and every state held at x_0 (``cold_start`` says why not a rollout).

Pull inside: on each stage, every hard row with s = h - p z <= 0 is projected onto
p z = h - margin |p| by moving the stage's own variables (u_0 only at t = 0, x_T only at T),
sweeping the rows cyclically (Agmon-Motzkin relaxation) until none is violated. Rows still
violated after ``sweeps`` sweeps (an empty stage polytope, or a stage-0 row that no u_0 can meet
because of x_0) get their right-hand side moved to p z + margin |p| for this solve: they are
"relaxed", counted, and the solve reports SolveStatus.INFEASIBLE.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def shift_plan(Y, nu, dyn, x0):
    """Warm start in place: stage t <- stage t+1, last stage padded with the dynamics
    (``dyn``: layout.Dynamics)."""
    Gi, Gj, Gv, w = dyn.Gi, dyn.Gj, dyn.Gv, dyn.w
    T = nu.shape[0]
    n = nu.shape[1]
    nz = Y.shape[1]
    u_last = Y[T - 1, n:].copy()
    for t in range(T):
        for i in range(nz):
            Y[t, i] = Y[t + 1, i]
    for i in range(n, nz):
        Y[T - 1, i] = u_last[i - n]
        Y[T, i] = 0.0
    for i in range(n):
        Y[T, i] = w[i]
    for k in range(Gv.shape[0]):
        Y[T, Gi[k]] += Gv[k] * Y[T - 1, Gj[k]]
    for i in range(n):
        Y[0, i] = x0[i]
    for t in range(T - 1):
        for i in range(n):
            nu[t, i] = nu[t + 1, i]


@njit(cache=True)
def shift_duals(lam):
    """The hard rows' multipliers moved one stage earlier, as ``shift_plan`` moves the plan:
    stage T-1 keeps its own (its rows repeat, as u_{T-1} does), the terminal rows theirs."""
    T = lam.shape[0] - 1
    for t in range(T - 1):
        for i in range(lam.shape[1]):
            lam[t, i] = lam[t + 1, i]


@njit(cache=True)
def pull_inside(Y, rows, n, margin, sweeps):
    """Make every active hard row strictly satisfied (module docstring); returns rows relaxed.

    ``rows`` (layout.StageRows) holds the solve's working copy of the right-hand sides in
    ``rows.h``: relaxed rows are changed in it.
    """
    idx, val, nnz, h = rows.idx, rows.val, rows.nnz, rows.h
    T = Y.shape[0] - 1
    nz = Y.shape[1]
    relaxed = 0
    for t in range(T + 1):
        lo = n if t == 0 else 0
        hi = n if t == T else nz
        for _ in range(sweeps):
            moved = False
            for i in range(idx.shape[1]):
                k = nnz[t, i]
                if k == 0:
                    continue
                s = h[t, i]
                norm2 = 0.0
                for j in range(k):
                    c = idx[t, i, j]
                    s -= val[t, i, j] * Y[t, c]
                    if lo <= c < hi:
                        norm2 += val[t, i, j] * val[t, i, j]
                if s > 0.0 or norm2 == 0.0:
                    continue
                step = (s - margin * np.sqrt(norm2)) / norm2
                for j in range(k):
                    c = idx[t, i, j]
                    if lo <= c < hi:
                        Y[t, c] += step * val[t, i, j]
                moved = True
            if not moved:
                break
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                continue
            pz = 0.0
            norm2 = 0.0
            for j in range(k):
                pz += val[t, i, j] * Y[t, idx[t, i, j]]
                norm2 += val[t, i, j] * val[t, i, j]
            if h[t, i] - pz <= 0.0:
                h[t, i] = pz + margin * max(np.sqrt(norm2), 1.0)
                relaxed += 1
    return relaxed


@njit(cache=True)
def cold_start(Y, nu, x0, u_ref):
    """Y <- [x_0, u_ref_t] at every stage (the state held at x_0); nu <- 0 (in place).

    Not a rollout: the open-loop hover model drifts (x_0's rates integrate into tilt, tilt into
    velocity), and over a long horizon a rollout leaves every limit by metres, which the pull
    inside turns into a large r_p on every stage. Holding x_0 keeps r_p at one step of drift.
    """
    n = x0.shape[0]
    T = nu.shape[0]
    for t in range(T + 1):
        for i in range(Y.shape[1]):
            if i < n:
                Y[t, i] = x0[i]
            elif t < T:
                Y[t, i] = u_ref[t, i - n]
            else:
                Y[t, i] = 0.0
    nu[:] = 0.0
