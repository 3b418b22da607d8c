"""The Newton loop of the fast MPC (thesis 2.3-2.4), in numba, on the layout of ``kernels``.

    for each (kappa, budget) of the schedule:          continuation on a cold start, else one level
        repeat budget times:
            s, s~      slacks h - P z, h~ - P~ z
            r          [r~_d; r_p] (2.42)-(2.43), stop if ||r|| <= tol
            Phi~       (2.53)
            dz, dnu    Riccati recursion (kernels.riccati_direction) on (2.52)
            first step of the solve, if ||r_p|| > feas_tol:  restoration
                       dz from (2.52) with r~_d left out (the Phi~-weighted least change that
                       restores C z = b); z += min(1, 0.99 step_to_wall) dz; nu unchanged
            otherwise  step: shrink by beta until P (z + step dz) < h strictly, then by beta
                       until ||r(z + step dz, nu + step dnu)|| <= (1 - alpha step) ||r||;
                       z, nu += step (dz, dnu)

The line search evaluates r at trial points cheaply: the linear part of r and its change along
the direction are computed once, and the slacks along the direction are s - step P dz.
Why the restoration step exists is said in ``solver`` (departures).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guidance.fmpc.kernels import (
    CODE_CONVERGED,
    CODE_FAILED,
    CODE_OK,
    CODE_POOR_START,
    add_barrier_gradient,
    add_soft_gradient,
    form_phi,
    linear_residual,
    mask_residual,
    riccati_direction,
    stage_products,
    stage_slacks,
    sum_squares,
)

MAX_HALVINGS = 60  # the step never goes below beta^60 (about 1e-18 for beta = 0.5)
FRACTION_TO_BOUNDARY = 0.99  # restoration steps stop at 99 % of the way to the nearest wall


@njit(cache=True)
def residual_at(step, rd_lin, drd, rp_lin, drp, s, ds, ss, dss, fidx, fval, fnnz, sidx, sval,
                snnz, kappa, weight, rho, n, rd, rp):
    """r at (z + step dz, nu + step dnu) into rd, rp; returns (||r_d||^2, ||r_p||^2)."""
    rd[:] = rd_lin + step * drd
    rp[:] = rp_lin + step * drp
    add_barrier_gradient(s, ds, step, fidx, fval, fnnz, kappa, rd)
    add_soft_gradient(ss, dss, step, sidx, sval, snnz, weight, rho, rd)
    mask_residual(rd, n)
    return sum_squares(rd), sum_squares(rp)


@njit(cache=True)
def max_feasible_step(s, ds, fnnz):
    """sup of step with s - step ds > 0 on every active row (inf if no row tightens)."""
    best = np.inf
    for t in range(s.shape[0]):
        for i in range(s.shape[1]):
            if fnnz[t, i] > 0 and ds[t, i] > 0.0:
                best = min(best, s[t, i] / ds[t, i])
    return best


@njit(cache=True)
def newton_solve(Y, nu, Hc, Hidx, Hval, Hnnz, gc, G, Gi, Gj, Gv, w, fidx, fval, fnnz, fh, sidx,
                 sval, snnz, sh, weight, rho, kappas, budgets, tol, feas_tol, alpha, beta, ws,
                 stats, start_limit):
    """Run the schedule; stats <- [code, iterations, ||r_d||, ||r_p||, ||r_start||] at the end.

    The first step of a solve whose start misses the dynamics by more than ``feas_tol`` is a
    restoration step (module docstring); it counts as an iteration. A non-finite residual or a
    failed factorisation ends the solve with CODE_FAILED. ``||r_start||`` is ||r|| at the
    initial iterate (first kappa); when it exceeds ``start_limit`` the solve stops before any
    step with CODE_POOR_START (the caller restarts from a cold start; ``solver``).
    """
    (rd, rp, rd_lin, rp_lin, drd, drp, s, ds, ss, dss, Phi, Ps, ps, Ks, ks, Qw, Mw, Lw, qv, a, dY,
     dnu) = ws
    n = nu.shape[1]
    zero_s = np.zeros_like(s)
    zero_ss = np.zeros_like(ss)
    iterations = 0
    code = CODE_OK
    stats[4] = np.nan  # unknown until the first residual is evaluated
    for level in range(kappas.shape[0]):
        kappa = kappas[level]
        last = level == kappas.shape[0] - 1
        for _ in range(budgets[level]):
            stage_slacks(Y, fidx, fval, fnnz, fh, s)
            stage_slacks(Y, sidx, sval, snnz, sh, ss)
            linear_residual(Y, nu, Hidx, Hval, Hnnz, gc, Gi, Gj, Gv, w, rd_lin, rp_lin, False)
            nd, np_ = residual_at(0.0, rd_lin, drd, rp_lin, drp, s, zero_s, ss, zero_ss, fidx,
                                  fval, fnnz, sidx, sval, snnz, kappa, weight, rho, n, rd, rp)
            norm0 = np.sqrt(nd + np_)
            if not np.isfinite(norm0):
                break  # reported as a failure below
            if iterations == 0 and level == 0:
                stats[4] = norm0
                if norm0 > start_limit:
                    stats[0] = CODE_POOR_START
                    stats[1] = 0
                    stats[2] = np.sqrt(nd)
                    stats[3] = np.sqrt(np_)
                    return
            if norm0 <= tol:
                if last:
                    code = CODE_CONVERGED
                break
            form_phi(Hc, s, fidx, fval, fnnz, kappa, ss, sidx, sval, snnz, weight, rho, Phi)
            restore = iterations == 0 and np.sqrt(np_) > feas_tol
            if restore:
                drd[:] = 0.0  # r_d left out: the direction only restores C z = b
            if not riccati_direction(Phi, drd if restore else rd, rp, G, Gi, Gj, Gv, Ps, ps, Ks,
                                     ks, Qw, Mw, Lw, qv, a, dY, dnu):
                stats[0] = CODE_FAILED
                stats[1] = iterations
                stats[2] = np.nan
                stats[3] = np.nan
                return
            stage_products(dY, fidx, fval, fnnz, ds)
            if restore:
                Y += min(1.0, FRACTION_TO_BOUNDARY * max_feasible_step(s, ds, fnnz)) * dY
                iterations += 1
                continue
            stage_products(dY, sidx, sval, snnz, dss)
            linear_residual(dY, dnu, Hidx, Hval, Hnnz, gc, Gi, Gj, Gv, w, drd, drp, True)
            # Phase 1: shrink until strictly feasible.
            step = 1.0
            step_max = max_feasible_step(s, ds, fnnz)
            halvings = 0
            while step >= step_max and halvings < MAX_HALVINGS:
                step *= beta
                halvings += 1
            # Phase 2: backtrack on the residual norm (rd, rp are free: the step is computed).
            accepted = False
            while halvings < MAX_HALVINGS:
                nd, np_ = residual_at(step, rd_lin, drd, rp_lin, drp, s, ds, ss, dss, fidx, fval,
                                      fnnz, sidx, sval, snnz, kappa, weight, rho, n, rd, rp)
                if np.sqrt(nd + np_) <= (1.0 - alpha * step) * norm0:
                    accepted = True
                    break
                step *= beta
                halvings += 1
            if not accepted:
                break  # no progress is possible at this kappa: go to the next level
            Y += step * dY
            nu += step * dnu
            iterations += 1
    kappa = kappas[kappas.shape[0] - 1]
    stage_slacks(Y, fidx, fval, fnnz, fh, s)
    stage_slacks(Y, sidx, sval, snnz, sh, ss)
    linear_residual(Y, nu, Hidx, Hval, Hnnz, gc, Gi, Gj, Gv, w, rd_lin, rp_lin, False)
    nd, np_ = residual_at(0.0, rd_lin, drd, rp_lin, drp, s, zero_s, ss, zero_ss, fidx, fval, fnnz,
                          sidx, sval, snnz, kappa, weight, rho, n, rd, rp)
    if not np.isfinite(nd + np_):
        code = CODE_FAILED
    stats[0] = code
    stats[1] = iterations
    stats[2] = np.sqrt(nd)
    stats[3] = np.sqrt(np_)
