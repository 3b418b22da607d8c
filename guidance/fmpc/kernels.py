"""Numba kernels of the infeasible-start primal barrier Newton method (thesis 2.23-2.33, 2.39-2.54).

Arguments are the named structures of ``layout`` (StageRows, CostRows, Dynamics, Workspace).

Layout. Every horizon quantity lives in one (T+1, n+m) stage array ``Y``: ``Y[t] = [x_t, u_t]``,
with ``Y[0, :n] = x_0`` (data, never moved) and ``Y[T, n:]`` unused (zero). Flattened,
``Y.ravel()[n : n + T (n+m)]`` is z of (2.13). Phi of (2.33)/(2.53) is block diagonal over the
rows of Y (blocks u_0, (x_1, u_1), ..., x_T), so it is held as ``Phi[t]`` (T+1, n+m, n+m).
Rows of P (2.18) and P~ (2.36) are grouped by stage and stored sparse, padded:
``idx[t, i, :nnz[t, i]]`` are columns of Y[t], ``val`` their coefficients; ``nnz = 0`` marks an
inactive row (padding, or a stage-0 row with no u part). ``G = [A B]`` is stored as triplets
(Gi, Gj, Gv) so that x_{t+1} = G Y[t] + w; ``nu[t]`` (T, n) multiplies that dynamics row.

Symbols: slack s = h - P z (so d = 1/s of (2.29)); for soft rows v = rho (p~ z - h~) = -rho s~,
d~ = sigma(v) (2.48), d^ = sigma(v)(1 - sigma(v)) (2.51). ``Hc`` is 2H and ``gc`` is g (2.20)
per stage, references folded in (4.1); the residuals read 2H through its nonzero rows.

Newton step: a Riccati recursion on the stage blocks (not the block Cholesky of
Y = C Phi^-1 C'): with V_{t+1}(dx) = 1/2 dx' P_{t+1} dx + p_{t+1}' dx and c_t = -r_p,t,
    Q_t = Phi_t + G' P_{t+1} G,   q_t = r_d,t + G' (P_{t+1} c_t + p_{t+1}),
    du_t = K_t dx_t + k_t,  K_t = -Quu^-1 Qux,  k_t = -Quu^-1 q_u,
    P_t = Qxx + Qux' K_t,  p_t = q_x + Qux' k_t,  P_T = Phi_T[x, x],  p_T = r_d,T[x],
    dx_{t+1} = G [dx_t; du_t] + c_t,  dnu_t = -(P_{t+1} dx_{t+1} + p_{t+1}).
It solves the same KKT system (2.32)/(2.52) in O(T (n+m)^3), with 2-3x fewer flops than forming
and factoring Y, and needs only the m x m Cholesky of Quu (positive definite since R > 0).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Status codes returned by ``newton_solve`` (mapped to SolveStatus by the solver).
CODE_OK = 0
CODE_CONVERGED = 1
CODE_FAILED = 2  # a factorisation failed or a residual went non-finite
CODE_POOR_START = 3  # the initial residual exceeded the caller's limit: no step was taken


@njit(cache=True)
def stage_slacks(Y, rows, s):
    """s = h - P z row by row (2.21); inactive rows get s = 1 (never read)."""
    idx, val, nnz, h = rows.idx, rows.val, rows.nnz, rows.h
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                s[t, i] = 1.0
                continue
            acc = h[t, i]
            for j in range(k):
                acc -= val[t, i, j] * Y[t, idx[t, i, j]]
            s[t, i] = acc


@njit(cache=True)
def stage_products(dY, rows, out):
    """out = P dz row by row (zero on inactive rows)."""
    idx, val, nnz = rows.idx, rows.val, rows.nnz
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            acc = 0.0
            for j in range(nnz[t, i]):
                acc += val[t, i, j] * dY[t, idx[t, i, j]]
            out[t, i] = acc


@njit(cache=True)
def linear_residual(Y, nu, cost, dyn, rd, rp, homogeneous):
    """rd = 2H z + g + C' nu and rp = C z - b (2.30)-(2.31), per stage.

    2H is read through the nonzeros of its rows (``cost``), as the constraint rows are.
    With ``homogeneous`` the constants g and w are left out (the change along a direction).
    """
    Hidx, Hval, Hnnz, gc = cost.idx, cost.val, cost.nnz, cost.gc
    Gi, Gj, Gv, w = dyn.Gi, dyn.Gj, dyn.Gv, dyn.w
    T = nu.shape[0]
    n = nu.shape[1]
    nz = Y.shape[1]
    for t in range(T + 1):
        for i in range(nz):
            acc = 0.0 if homogeneous else gc[t, i]
            for k in range(Hnnz[t, i]):
                acc += Hval[t, i, k] * Y[t, Hidx[t, i, k]]
            rd[t, i] = acc
    for t in range(T):
        for i in range(n):
            rp[t, i] = Y[t + 1, i] - (0.0 if homogeneous else w[i])
            rd[t + 1, i] += nu[t, i]
        for k in range(Gv.shape[0]):
            rp[t, Gi[k]] -= Gv[k] * Y[t, Gj[k]]
            rd[t, Gj[k]] -= Gv[k] * nu[t, Gi[k]]


@njit(cache=True)
def add_barrier_gradient(s, ds, step, rows, kappa, rd):
    """rd += kappa P' d (2.29) at the slacks s - step * ds."""
    idx, val, nnz = rows.idx, rows.val, rows.nnz
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                continue
            d = kappa / (s[t, i] - step * ds[t, i])
            for j in range(k):
                rd[t, idx[t, i, j]] += d * val[t, i, j]


@njit(cache=True)
def sigmoid(v):
    """1 / (1 + e^-v) without overflow: the e+/e- split of (2.45)-(2.48)."""
    if v >= 0.0:
        return 1.0 / (1.0 + np.exp(-v))
    e = np.exp(v)
    return e / (1.0 + e)


@njit(cache=True)
def add_soft_gradient(s, ds, step, rows, weight, rho, rd):
    """rd += weight P~' d~ (2.47)-(2.49), at the soft slacks s - step * ds."""
    idx, val, nnz = rows.idx, rows.val, rows.nnz
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                continue
            dt = weight * sigmoid(-rho * (s[t, i] - step * ds[t, i]))
            for j in range(k):
                rd[t, idx[t, i, j]] += dt * val[t, i, j]


@njit(cache=True)
def mask_residual(rd, n):
    """x_0 and u_T are not variables: their entries of r_d are zero."""
    T = rd.shape[0] - 1
    for i in range(n):
        rd[0, i] = 0.0
    for i in range(n, rd.shape[1]):
        rd[T, i] = 0.0


@njit(cache=True)
def sum_squares(a):
    acc = 0.0
    for v in a.ravel():
        acc += v * v
    return acc


@njit(cache=True)
def barrier_weights(s, rows, kappa, out):
    """out = kappa d^2 = kappa / s^2 per hard row (2.33): the barrier's curvature on each row."""
    nnz = rows.nnz
    for t in range(s.shape[0]):
        for i in range(s.shape[1]):
            out[t, i] = kappa / (s[t, i] * s[t, i]) if nnz[t, i] > 0 else 0.0


@njit(cache=True)
def form_phi(Hc, wrow, hard, ss, soft, weight, rho, Phi):
    """Phi~ = 2H + P' diag(wrow) P + weight rho P~' diag(d^) P~ (2.33), (2.50)-(2.53).

    ``wrow`` is the curvature of each hard row: kappa / s^2 for the barrier (``barrier_weights``),
    lambda / s for the primal-dual step (``primal_dual``).
    """
    idx, val, nnz = hard.idx, hard.val, hard.nnz
    sidx, sval, snnz = soft.idx, soft.val, soft.nnz
    Phi[:] = Hc
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                continue
            d2 = wrow[t, i]
            for a in range(k):
                va = d2 * val[t, i, a]
                for b in range(k):
                    Phi[t, idx[t, i, a], idx[t, i, b]] += va * val[t, i, b]
    for t in range(sidx.shape[0]):
        for i in range(sidx.shape[1]):
            k = snnz[t, i]
            if k == 0:
                continue
            sg = sigmoid(-rho * ss[t, i])
            dhat = weight * rho * sg * (1.0 - sg)
            for a in range(k):
                va = dhat * sval[t, i, a]
                for b in range(k):
                    Phi[t, sidx[t, i, a], sidx[t, i, b]] += va * sval[t, i, b]


@njit(cache=True)
def cholesky_uu(Qw, n, L):
    """L L' = Qw[n:, n:] (the Quu block, read in place); False unless every pivot is > 0."""
    m = Qw.shape[0] - n
    for j in range(m):
        acc = Qw[n + j, n + j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not (acc > 0.0) or not np.isfinite(acc):
            return False
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, m):
            acc = Qw[n + i, n + j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return True


@njit(cache=True)
def offset_to_go(P, p, rp_t, a):
    """a = P c + p with c = -r_p,t: the cost-to-go's gradient at the dynamics' offset (P is
    symmetric: a sum of its rows, so the inner loop runs along a row and vectorises)."""
    n = a.shape[0]
    for i in range(n):
        a[i] = p[i]
    for j in range(n):
        c = rp_t[j]
        for i in range(n):
            a[i] -= c * P[j, i]


@njit(cache=True)
def input_offset(Lw, qv, n, k):
    """k = -Quu^-1 q_u from the Cholesky factor Lw of Quu (forward, then back substitution)."""
    m = k.shape[0]
    for i in range(m):
        acc = -qv[n + i]
        for c in range(i):
            acc -= Lw[i, c] * k[c]
        k[i] = acc / Lw[i, i]
    for i in range(m - 1, -1, -1):
        acc = k[i]
        for c in range(i + 1, m):
            acc -= Lw[c, i] * k[c]
        k[i] = acc / Lw[i, i]


@njit(cache=True)
def riccati_direction(Phi, rd, rp, dyn, ws, duals=True):
    """The Newton step (dz, dnu) of (2.32)/(2.52) into ws.dY, ws.dnu by the Riccati recursion
    (module docstring); the other arrays of ``ws`` it uses are Ps, ps, Ks, ks, Qw, Mw, Lw (a
    factor per stage, kept for ``riccati_resolve``), qv, a. ``duals`` False: dz only (a
    predictor whose dnu the corrector replaces; half the forward pass).

    G = [A B] as triplets (Gi, Gj, Gv) of its nonzeros; inner loops run over contiguous rows
    where they can, so that they vectorise.
    Returns False when a Quu factorisation fails (the direction is then undefined).
    """
    Gi, Gj, Gv = dyn.Gi, dyn.Gj, dyn.Gv
    Ps, ps, Ks, ks, Qw, Mw = ws.Ps, ws.ps, ws.Ks, ws.ks, ws.Qw, ws.Mw
    qv, a = ws.qv, ws.a
    T = rp.shape[0]
    n = rp.shape[1]
    nz = Phi.shape[1]
    m = nz - n
    inv = np.empty(m)
    Ps[T] = Phi[T, :n, :n]
    ps[T] = rd[T, :n]
    for t in range(T - 1, -1, -1):
        P = Ps[t + 1]
        offset_to_go(P, ps[t + 1], rp[t], a)
        # Mw = P G (n, nz) over the nonzeros of G (P is symmetric: column gj += g P[gi, :]).
        Mw[:] = 0.0
        for k in range(Gv.shape[0]):
            gi, gj, gv = Gi[k], Gj[k], Gv[k]
            for r in range(n):
                Mw[r, gj] += gv * P[gi, r]
        # Qw = Phi_t + G' Mw, qv = rd_t + G' a (row gj += g Mw[gi, :]); of Qw only the blocks
        # read below: Qxx, and the rows of u (Qux, Quu).
        Pht = Phi[t]
        for i in range(n):
            for j in range(n):
                Qw[i, j] = Pht[i, j]
        for i in range(n, nz):
            for j in range(nz):
                Qw[i, j] = Pht[i, j]
        qv[:] = rd[t]
        for k in range(Gv.shape[0]):
            gi, gj, gv = Gi[k], Gj[k], Gv[k]
            qv[gj] += gv * a[gi]
            Mg = Mw[gi]
            Qg = Qw[gj]
            for j in range(n if gj < n else nz):
                Qg[j] += gv * Mg[j]
        Lw = ws.Lw[t]
        if not cholesky_uu(Qw, n, Lw):
            return False
        # [K_t k_t] = -Quu^-1 [Qux q_u]: forward then back substitution, row by row (the
        # inner loops run along the rows of K), on the pivots' reciprocals.
        for i in range(m):
            inv[i] = 1.0 / Lw[i, i]
        K, kk = Ks[t], ks[t]
        for i in range(m):
            kv = -qv[n + i]
            for j in range(n):
                K[i, j] = -Qw[n + i, j]
            for c in range(i):
                lic = Lw[i, c]
                kv -= lic * kk[c]
                for j in range(n):
                    K[i, j] -= lic * K[c, j]
            kk[i] = kv * inv[i]
            for j in range(n):
                K[i, j] *= inv[i]
        for i in range(m - 1, -1, -1):
            kv = kk[i]
            for c in range(i + 1, m):
                lci = Lw[c, i]
                kv -= lci * kk[c]
                for j in range(n):
                    K[i, j] -= lci * K[c, j]
            kk[i] = kv * inv[i]
            for j in range(n):
                K[i, j] *= inv[i]
        if t > 0:
            # P_t = Qxx + Qux' K_t, p_t = q_x + Qux' k_t
            Pt, pt = Ps[t], ps[t]
            for i in range(n):
                pt[i] = qv[i]
                for j in range(n):
                    Pt[i, j] = Qw[i, j]
            for c in range(m):
                kc = kk[c]
                Kc = K[c]
                for i in range(n):
                    qci = Qw[n + c, i]
                    pt[i] += qci * kc
                    for j in range(n):
                        Pt[i, j] += qci * Kc[j]
    return riccati_forward(rp, dyn, ws, duals)


@njit(cache=True)
def riccati_forward(rp, dyn, ws, duals=True):
    """The forward pass of the recursion from its gains (ws.Ks, ws.ks, ws.Ps, ws.ps): du_t =
    K_t dx_t + k_t, dx_{t+1} = G dy_t + c_t (over G's nonzeros), dnu_t = -(P dx + p)_{t+1}
    (P symmetric: a sum of its rows; only when ``duals``); False if not finite."""
    Gi, Gj, Gv, Ps, ps, Ks, ks = dyn.Gi, dyn.Gj, dyn.Gv, ws.Ps, ws.ps, ws.Ks, ws.ks
    dY, dnu = ws.dY, ws.dnu
    T = rp.shape[0]
    n = rp.shape[1]
    nz = dY.shape[1]
    m = nz - n
    for i in range(n):
        dY[0, i] = 0.0
    for t in range(T):
        y, yn, K = dY[t], dY[t + 1], Ks[t]
        for i in range(m):
            acc = ks[t, i]
            for j in range(n):
                acc += K[i, j] * y[j]
            y[n + i] = acc
        for i in range(n):
            yn[i] = -rp[t, i]
        for k in range(Gv.shape[0]):
            yn[Gi[k]] += Gv[k] * y[Gj[k]]
        if not duals:
            continue
        P = Ps[t + 1]
        for i in range(n):
            dnu[t, i] = -ps[t + 1, i]
        for j in range(n):
            c = yn[j]
            for i in range(n):
                dnu[t, i] -= c * P[j, i]
    for i in range(n, nz):
        dY[T, i] = 0.0
    for t in range(T + 1):
        for i in range(nz):
            if not np.isfinite(dY[t, i]):
                return False
    return True


@njit(cache=True)
def riccati_resolve(rd, rp, dyn, ws):
    """The direction of ``riccati_direction``'s system for another r_d (same Phi~, same r_p),
    from the factors it kept: only the vectors of the recursion (k_t = -Quu^-1 q_u with the
    kept Cholesky factor, p_t = q_x + K_t' q_u) and the forward pass, about a quarter of its
    flops. False when the direction is not finite."""
    Gi, Gj, Gv = dyn.Gi, dyn.Gj, dyn.Gv
    Ps, ps, Ks, ks, qv, a = ws.Ps, ws.ps, ws.Ks, ws.ks, ws.qv, ws.a
    T = rp.shape[0]
    n = rp.shape[1]
    m = rd.shape[1] - n
    ps[T] = rd[T, :n]
    for t in range(T - 1, -1, -1):
        offset_to_go(Ps[t + 1], ps[t + 1], rp[t], a)
        qv[:] = rd[t]
        for k in range(Gv.shape[0]):
            qv[Gj[k]] += Gv[k] * a[Gi[k]]
        input_offset(ws.Lw[t], qv, n, ks[t])
        if t > 0:
            for i in range(n):
                acc = qv[i]
                for c in range(m):
                    acc += Ks[t, c, i] * qv[n + c]
                ps[t, i] = acc
    return riccati_forward(rp, dyn, ws)
