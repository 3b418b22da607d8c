"""The primal-dual Newton loop of the fast MPC: the barrier problem (2.23)-(2.24) at a fixed
kappa solved through its perturbed KKT conditions, with slack variables sv and multipliers
lambda of the hard rows as variables (the infeasible-start method of HPIPM-like solvers).

    r_d  = 2H z + g + P' lambda + weight P~' d~ + C' nu      (2.54) with kappa d -> lambda
    r_p  = C z - b                                          (2.31)
    r_i  = P z + sv - h,   r_c = sv o lambda - kappa,   sv > 0, lambda > 0

At r = 0, sv = h - P z and lambda = kappa / sv = kappa d: the barrier's point, so the plan is
the thesis's at the same kappa; only the way there changes. Eliminating dsv and dlambda leaves
(2.52) with Phi~ on lambda / sv in place of kappa / s^2 (``kernels.form_phi``) and r_d with
P' (kappa + lambda o r_i) / sv in place of P' lambda on the right, solved by the same Riccati
recursion; then

    dsv     = -r_i - P dz,   dlambda = (kappa - sv o lambda - lambda o dsv) / sv
    steps   primal (z, sv) and dual (nu, lambda) apart: min(1, 0.99 * the largest keeping
            sv > 0, resp. lambda > 0) (fraction to the boundary, no backtracking on ||r||)

The start is the plan as given (the shifted plan, or the cold start), never pulled inside:
sv = max(h - P z, slack_floor), lambda >= dual_floor kappa / sv (``seed_slacks``).
Why (docs/decisions.md, "FastMPC: the primal-dual step"): the barrier's Newton model of -log s
is poor near a wall and its iterate must stay strictly inside, so a shifted plan that lies
against the old walls cuts every step to a few percent (the padded tail traps it); with sv and
lambda free, z may cross a wall on the way and rows enter and leave the active set in a step.
Split step lengths: one common step was cut to 1-2 % by one multiplier of the padded tail.

The stopping test and ``residual_start`` use ||[r_d, r_p, r_i, r_c]||.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guidance.fmpc.kernels import (
    CODE_CONVERGED,
    CODE_FAILED,
    CODE_OK,
    CODE_POOR_START,
    add_soft_gradient,
    form_phi,
    linear_residual,
    mask_residual,
    riccati_direction,
    riccati_resolve,
    stage_products,
    stage_slacks,
    sum_squares,
)
from guidance.fmpc.layout import NewtonOutcome

MAX_HALVINGS = 30  # backtracking (soft rows only) stops at beta^30
FRACTION_TO_BOUNDARY = 0.99  # a step stops at 99 % of the way to the nearest s = 0 or lambda = 0


@njit(cache=True)
def axpy(a, x, y):
    """y += a x in place, element by element (no temporary array)."""
    xf, yf = x.ravel(), y.ravel()
    for i in range(yf.shape[0]):
        yf[i] += a * xf[i]


@njit(cache=True)
def seed_slacks(s, sv, lam, rows, kappa, slack_floor, dual_floor):
    """The start: slack variables sv = max(h - P z, slack_floor), multipliers at least
    dual_floor kappa / sv on every active row (0 on inactive rows)."""
    nnz = rows.nnz
    for t in range(s.shape[0]):
        for i in range(s.shape[1]):
            if nnz[t, i] == 0:
                lam[t, i] = 0.0
                sv[t, i] = 1.0
            else:
                sv[t, i] = max(s[t, i], slack_floor)
                lam[t, i] = max(lam[t, i], dual_floor * kappa / sv[t, i])


@njit(cache=True)
def residuals(ws, data, kappa, n):
    """At the iterate (ws.s = h - P z computed): into ws.rd the right-hand side of the reduced
    system, r_d with P' (kappa + lambda r_i) / sv for P' lambda; into ws.rd_lin the full r_d;
    returns (||r_d||^2, ||r_p||^2, ||r_i||^2 + ||r_c||^2, ||max(P z - h, 0)||^2)."""
    hard = data.hard
    s, sv, lam, rd, rdl = ws.s, ws.sv, ws.lam, ws.rd, ws.rd_lin
    idx, val, nnz = hard.idx, hard.val, hard.nnz
    ws.rp[:] = ws.rp_lin
    add_soft_gradient(ws.ss, ws.ss, 0.0, data.soft, data.weight, data.rho, rdl)  # at step 0
    rd[:] = rdl
    nc = 0.0
    viol = 0.0
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                continue
            li, vi = lam[t, i], sv[t, i]
            ri = vi - s[t, i]
            c = vi * li - kappa
            nc += c * c + ri * ri
            if s[t, i] < 0.0:
                viol += s[t, i] * s[t, i]
            red = (kappa + li * ri) / vi
            for j in range(k):
                rdl[t, idx[t, i, j]] += li * val[t, i, j]
                rd[t, idx[t, i, j]] += red * val[t, i, j]
    mask_residual(rd, n)
    mask_residual(rdl, n)
    return sum_squares(rdl), sum_squares(ws.rp), nc, viol


@njit(cache=True)
def slack_step(s, sv, dY, lam, rows, kappa, shift, dsv, dlam, pdz):
    """pdz = P dz (the rows' change along dY), dsv = -r_i - P dz, dlambda = (kappa + shift -
    sv lambda - lambda dsv) / sv (``shift``: the corrector's, else 0); returns the largest
    steps keeping sv > 0 and lambda > 0 (inf where nothing tightens)."""
    idx, val, nnz = rows.idx, rows.val, rows.nnz
    best = np.inf
    best_d = np.inf
    for t in range(s.shape[0]):
        for i in range(s.shape[1]):
            k = nnz[t, i]
            if k == 0:
                dlam[t, i] = 0.0
                dsv[t, i] = 0.0
                pdz[t, i] = 0.0
                continue
            acc = 0.0
            for j in range(k):
                acc += val[t, i, j] * dY[t, idx[t, i, j]]
            pdz[t, i] = acc
            vi, li = sv[t, i], lam[t, i]
            dv = s[t, i] - vi - acc
            d = (kappa + shift[t, i] - vi * li - li * dv) / vi
            dsv[t, i] = dv
            dlam[t, i] = d
            if dv < 0.0:
                best = min(best, -vi / dv)
            if d < 0.0:
                best_d = min(best_d, -li / d)
    return best, best_d


@njit(cache=True)
def corrector_shift(sv, lam, dsv, dlam, rows, kappa, step_p, step_d, shift, rd):
    """Mehrotra's corrector about the target kappa: with mu the mean sv lambda and mu_a its
    value after the predictor's steps (step_p, step_d), sigma = ((mu_a - kappa) / (mu -
    kappa))^3 in [0, 1] and each row's target moves by sigma (mu - kappa) - dsv dlambda;
    rd += P' (shift / sv), the change of the reduced right-hand side, in the same pass."""
    idx, val, nnz = rows.idx, rows.val, rows.nnz
    mu = 0.0
    mu_a = 0.0
    count = 0
    for t in range(sv.shape[0]):
        for i in range(sv.shape[1]):
            if nnz[t, i] > 0:
                mu += sv[t, i] * lam[t, i]
                mu_a += (sv[t, i] + step_p * dsv[t, i]) * (lam[t, i] + step_d * dlam[t, i])
                count += 1
    centre = 0.0
    if count > 0 and mu > kappa * count:
        mu /= count
        ratio = min(max((mu_a / count - kappa) / (mu - kappa), 0.0), 1.0)
        centre = ratio * ratio * ratio * (mu - kappa)
    for t in range(sv.shape[0]):
        for i in range(sv.shape[1]):
            k = nnz[t, i]
            if k == 0:
                shift[t, i] = 0.0
                continue
            sh = centre - dsv[t, i] * dlam[t, i]
            shift[t, i] = sh
            c = sh / sv[t, i]
            for j in range(k):
                rd[t, idx[t, i, j]] += c * val[t, i, j]


@njit(cache=True)
def correct(ws, hard, dyn, kappa, max_p, max_d):
    """Replace the predictor (ws.dY, ws.dnu, ws.dss_h, ws.dlam, its largest steps max_p, max_d)
    by Mehrotra's corrected direction: the same system with each row's target sv lambda moved
    by ``corrector_shift`` (r_d += P' shift / sv), solved on the kept factors
    (``kernels.riccati_resolve``); returns (finite, its largest primal and dual steps)."""
    sv, lam, dsv, dlam = ws.sv, ws.lam, ws.dss_h, ws.dlam
    corrector_shift(sv, lam, dsv, dlam, hard, kappa, min(1.0, max_p), min(1.0, max_d), ws.shift,
                    ws.rd)
    mask_residual(ws.rd, ws.dnu.shape[1])
    if not riccati_resolve(ws.rd, ws.rp, dyn, ws):
        return False, 0.0, 0.0
    max_p, max_d = slack_step(ws.s, sv, ws.dY, lam, hard, kappa, ws.shift, dsv, dlam, ws.ds)
    return True, max_p, max_d


@njit(cache=True)
def dual_product(dnu, dyn, out):
    """out = C' dnu (the change of r_d along dnu), per stage."""
    Gi, Gj, Gv = dyn.Gi, dyn.Gj, dyn.Gv
    n = dnu.shape[1]
    out[:] = 0.0
    for t in range(dnu.shape[0]):
        for i in range(n):
            out[t + 1, i] += dnu[t, i]
        for k in range(Gv.shape[0]):
            out[t, Gj[k]] -= Gv[k] * dnu[t, Gi[k]]


@njit(cache=True)
def trial_norm(step_p, step_d, ws, data, kappa, n):
    """||[r_d, r_p, r_i, r_c]|| at z + step_p dz, sv + step_p dsv, nu + step_d dnu,
    lambda + step_d dlambda, from the linear parts: ws.rd_lin0 = 2H z + g + C' nu at the
    iterate, ws.drd = 2H dz, ws.drd_nu = C' dnu, ws.drp = C dz."""
    hard = data.hard
    idx, val, nnz = hard.idx, hard.val, hard.nnz
    rd, rp = ws.rd, ws.rp
    rd[:] = ws.rd_lin0 + step_p * ws.drd + step_d * ws.drd_nu
    rp[:] = ws.rp_lin + step_p * ws.drp
    add_soft_gradient(ws.ss, ws.dss, step_p, data.soft, data.weight, data.rho, rd)
    nc = 0.0
    for t in range(idx.shape[0]):
        for i in range(idx.shape[1]):
            k = nnz[t, i]
            if k == 0:
                continue
            li = ws.lam[t, i] + step_d * ws.dlam[t, i]
            vi = ws.sv[t, i] + step_p * ws.dss_h[t, i]
            ri = vi - (ws.s[t, i] - step_p * ws.ds[t, i])
            c = vi * li - kappa
            nc += c * c + ri * ri
            for j in range(k):
                rd[t, idx[t, i, j]] += li * val[t, i, j]
    mask_residual(rd, n)
    return np.sqrt(sum_squares(rd) + sum_squares(rp) + nc)


@njit(cache=True)
def primal_dual_solve(Y, nu, data, schedule, settings, start_limit, ws):
    """Run the schedule from (Y, nu, ws.sv, ws.lam) (updated in place) on ``data``; returns a
    layout.NewtonOutcome as ``newton.newton_solve`` does, with ``residual_primal`` the norm of
    [r_p, max(P z - h, 0)] (the dynamics and the hard rows the plan misses)."""
    hard, soft, cost, dyn = data.hard, data.soft, data.cost, data.dyn
    kappas, budgets = schedule.kappas, schedule.budgets
    tol = settings.tol
    s, sv, lam, dsv, dlam = ws.s, ws.sv, ws.lam, ws.dss_h, ws.dlam
    n = nu.shape[1]
    soft_rows = soft.nnz.max() > 0 if soft.nnz.size else False
    iterations = 0
    code = CODE_OK
    r_start = np.nan
    for level in range(kappas.shape[0]):
        kappa = kappas[level]
        last = level == kappas.shape[0] - 1
        for _ in range(budgets[level]):
            stage_slacks(Y, hard, s)
            stage_slacks(Y, soft, ws.ss)
            linear_residual(Y, nu, cost, dyn, ws.rd_lin, ws.rp_lin, False)
            if soft_rows:
                ws.rd_lin0[:] = ws.rd_lin
            nd, np_, nc, viol = residuals(ws, data, kappa, n)
            norm0 = np.sqrt(nd + np_ + nc)
            if not np.isfinite(norm0):
                break  # reported as a failure below
            if iterations == 0 and level == 0:
                r_start = norm0
                if norm0 > start_limit:
                    return NewtonOutcome(CODE_POOR_START, 0, np.sqrt(nd + nc), np.sqrt(np_),
                                         r_start)
            if norm0 <= tol:
                if last:
                    code = CODE_CONVERGED  # the residuals below are those of this iterate
                break
            for t in range(s.shape[0]):
                for i in range(s.shape[1]):
                    ws.wrow[t, i] = lam[t, i] / sv[t, i] if hard.nnz[t, i] > 0 else 0.0
            form_phi(cost.Hc, ws.wrow, hard, ws.ss, soft, data.weight, data.rho, ws.Phi)
            # the corrector replaces the predictor's dnu: its forward pass leaves dnu out
            if not riccati_direction(ws.Phi, ws.rd, ws.rp, dyn, ws, not settings.corrector):
                return NewtonOutcome(CODE_FAILED, iterations, np.nan, np.nan, r_start)
            ws.shift[:] = 0.0
            max_p, max_d = slack_step(s, sv, ws.dY, lam, hard, kappa, ws.shift, dsv, dlam, ws.ds)
            if settings.corrector:
                ok, max_p, max_d = correct(ws, hard, dyn, kappa, max_p, max_d)
                if not ok:
                    return NewtonOutcome(CODE_FAILED, iterations, np.nan, np.nan, r_start)
            step_p = min(1.0, FRACTION_TO_BOUNDARY * max_p)
            step_d = min(1.0, FRACTION_TO_BOUNDARY * max_d)
            if soft_rows:
                # The soft penalty has no wall to stop at: backtrack on ||r|| (its kink).
                stage_products(ws.dY, soft, ws.dss)
                linear_residual(ws.dY, ws.dnu, cost, dyn, ws.drd, ws.drp, True)
                dual_product(ws.dnu, dyn, ws.drd_nu)
                drd = ws.drd
                drd -= ws.drd_nu
                halvings = 0
                while halvings < MAX_HALVINGS and trial_norm(step_p, step_d, ws, data, kappa, n) \
                        > (1.0 - settings.alpha * min(step_p, step_d)) * norm0:
                    step_p *= settings.beta
                    step_d *= settings.beta
                    halvings += 1
            axpy(step_p, ws.dY, Y)
            axpy(step_p, dsv, sv)
            axpy(step_d, ws.dnu, nu)
            axpy(step_d, dlam, lam)
            iterations += 1
    if code != CODE_CONVERGED:  # else the loop's last residuals are the iterate's, at kappa
        kappa = kappas[kappas.shape[0] - 1]
        stage_slacks(Y, hard, s)
        stage_slacks(Y, soft, ws.ss)
        linear_residual(Y, nu, cost, dyn, ws.rd_lin, ws.rp_lin, False)
        nd, np_, nc, viol = residuals(ws, data, kappa, n)
    if not np.isfinite(nd + np_ + nc):
        code = CODE_FAILED
    return NewtonOutcome(code, iterations, np.sqrt(nd + nc), np.sqrt(np_ + viol), r_start)
