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
Why the restoration step exists: docs/decisions.md ("FastMPC: the restoration step").

Arguments are the named structures of ``layout``; ``solve_from`` is the one call Python makes
per solve (start, pull inside, ``newton_solve``).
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
    barrier_weights,
    form_phi,
    linear_residual,
    mask_residual,
    riccati_direction,
    stage_products,
    stage_slacks,
    sum_squares,
)
from guidance.fmpc.layout import NewtonData, NewtonOutcome, Schedule, StageRows, newton_data
from guidance.fmpc.primal_dual import primal_dual_solve, seed_slacks
from guidance.fmpc.start import cold_start, pull_inside, shift_duals, shift_plan

# solve_from's start: cold, the previous plan shifted, Y and the multipliers as they are (a
# solve continued)
START_COLD, START_WARM, START_CONTINUE = 0, 1, 2
MAX_HALVINGS = 60  # the step never goes below beta^60 (about 1e-18 for beta = 0.5)
FRACTION_TO_BOUNDARY = 0.99  # restoration steps stop at 99 % of the way to the nearest wall


@njit(cache=True)
def residual_at(step, ws, ds, dss, data, kappa, n):
    """r at (z + step dz, nu + step dnu) into ws.rd, ws.rp, from the linear part (ws.rd_lin,
    ws.rp_lin), its change (ws.drd, ws.drp) and the slacks ws.s - step ds, ws.ss - step dss;
    returns (||r_d||^2, ||r_p||^2)."""
    rd, rp = ws.rd, ws.rp
    rd[:] = ws.rd_lin + step * ws.drd
    rp[:] = ws.rp_lin + step * ws.drp
    add_barrier_gradient(ws.s, ds, step, data.hard, kappa, rd)
    add_soft_gradient(ws.ss, dss, step, data.soft, data.weight, data.rho, rd)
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
def strictly_inside(s, nnz):
    """True when every active row has a slack s > 0."""
    for t in range(s.shape[0]):
        for i in range(s.shape[1]):
            if nnz[t, i] > 0 and not s[t, i] > 0.0:
                return False
    return True


@njit(cache=True)
def newton_solve(Y, nu, data, schedule, settings, start_limit, ws):
    """Run the schedule from (Y, nu) (updated in place) on ``data`` (layout.NewtonData) with the
    work arrays ``ws`` (layout.Workspace); returns a layout.NewtonOutcome.

    The first step of a solve whose start misses the dynamics by more than ``feas_tol`` is a
    restoration step (module docstring); it counts as an iteration. A non-finite residual or a
    failed factorisation ends the solve with CODE_FAILED. ``residual_start`` is ||r|| at the
    initial iterate (first kappa); when it exceeds ``start_limit`` the solve stops before any
    step with CODE_POOR_START (the caller restarts from a cold start; ``solver``).
    """
    hard, soft, cost, dyn = data.hard, data.soft, data.cost, data.dyn
    kappas, budgets = schedule.kappas, schedule.budgets
    tol, feas_tol, alpha, beta = settings.tol, settings.feas_tol, settings.alpha, settings.beta
    s, ds, ss, dss, drd, dY, dnu = ws.s, ws.ds, ws.ss, ws.dss, ws.drd, ws.dY, ws.dnu
    n = nu.shape[1]
    zero_s = np.zeros_like(s)
    zero_ss = np.zeros_like(ss)
    iterations = 0
    code = CODE_OK
    r_start = np.nan  # unknown until the first residual is evaluated
    for level in range(kappas.shape[0]):
        kappa = kappas[level]
        last = level == kappas.shape[0] - 1
        for _ in range(budgets[level]):
            stage_slacks(Y, hard, s)
            stage_slacks(Y, soft, ss)
            linear_residual(Y, nu, cost, dyn, ws.rd_lin, ws.rp_lin, False)
            nd, np_ = residual_at(0.0, ws, zero_s, zero_ss, data, kappa, n)
            norm0 = np.sqrt(nd + np_)
            if not np.isfinite(norm0):
                break  # reported as a failure below
            if iterations == 0 and level == 0:
                r_start = norm0
                if norm0 > start_limit:
                    return NewtonOutcome(CODE_POOR_START, 0, np.sqrt(nd), np.sqrt(np_), r_start)
            if norm0 <= tol:
                if last:
                    code = CODE_CONVERGED
                break
            barrier_weights(s, hard, kappa, ws.wrow)
            form_phi(cost.Hc, ws.wrow, hard, ss, soft, data.weight, data.rho, ws.Phi)
            restore = iterations == 0 and np.sqrt(np_) > feas_tol
            if restore:
                drd[:] = 0.0  # r_d left out: the direction only restores C z = b
            if not riccati_direction(ws.Phi, drd if restore else ws.rd, ws.rp, dyn, ws):
                return NewtonOutcome(CODE_FAILED, iterations, np.nan, np.nan, r_start)
            stage_products(dY, hard, ds)
            if restore:
                Y += min(1.0, FRACTION_TO_BOUNDARY * max_feasible_step(s, ds, hard.nnz)) * dY
                iterations += 1
                continue
            stage_products(dY, soft, dss)
            linear_residual(dY, dnu, cost, dyn, drd, ws.drp, True)
            # Phase 1: shrink until strictly feasible.
            step = 1.0
            step_max = max_feasible_step(s, ds, hard.nnz)
            halvings = 0
            while step >= step_max and halvings < MAX_HALVINGS:
                step *= beta
                halvings += 1
            # Phase 2: backtrack on the residual norm (rd, rp are free: the step is computed).
            accepted = False
            while halvings < MAX_HALVINGS:
                nd, np_ = residual_at(step, ws, ds, dss, data, kappa, n)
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
    stage_slacks(Y, hard, s)
    stage_slacks(Y, soft, ss)
    linear_residual(Y, nu, cost, dyn, ws.rd_lin, ws.rp_lin, False)
    nd, np_ = residual_at(0.0, ws, zero_s, zero_ss, data, kappa, n)
    if not np.isfinite(nd + np_):
        code = CODE_FAILED
    return NewtonOutcome(code, iterations, np.sqrt(nd), np.sqrt(np_), r_start)


@njit(cache=True)
def solve_from(Y, nu, x0, warm, data_plain, statics_box, kappas, budgets, start_limit):
    """One solve as ``FastMPC`` runs it, from Python in one call: the start (the previous plan
    shifted when ``warm``, else cold; kept in ws.Y0), the pull inside on the solve's copy
    ws.h of the hard right-hand sides, and ``newton_solve`` on the schedule (kappas, budgets).

    A primal-dual warm solve whose start is poor (||r|| > start_limit: a reference jump) goes on
    in the same call to the restart from the shifted plan itself, multipliers anew at the first
    kappa of the statics' ``jump`` schedule, on ``jump_settings`` (when ``jump`` has levels).

    ``data_plain``: layout.plain_data(NewtonData); ``statics_box``: Statics in a carrier
    (``layout``, module docstring). Returns (rows relaxed, NewtonOutcome, restarted at a jump).
    """
    data, st = newton_data(*data_plain), statics_box[0]
    ws = st.ws
    if warm == START_WARM:
        shift_plan(Y, nu, data.dyn, x0)
        shift_duals(ws.lam)
    elif not warm:
        cold_start(Y, nu, x0, data.cost.u_ref)
    ws.Y0[:] = Y
    ws.h[:] = data.hard.h
    hard = data.hard
    work = StageRows(idx=hard.idx, val=hard.val, nnz=hard.nnz, h=ws.h)
    # The pull inside moves nothing and relaxes nothing when every active row holds strictly.
    stage_slacks(Y, work, ws.s)
    inside = strictly_inside(ws.s, work.nnz)
    relaxed = 0 if inside else pull_inside(Y, work, x0.shape[0], st.margin, st.sweeps)
    solve_data = NewtonData(cost=data.cost, dyn=data.dyn, hard=work, soft=data.soft,
                            weight=data.weight, rho=data.rho)
    schedule = Schedule(kappas=kappas, budgets=budgets)
    if not st.settings.primal_dual:
        out = newton_solve(Y, nu, solve_data, schedule, st.settings, start_limit, ws)
        # lambda = kappa / s: the barrier's multipliers, for a primal-dual solve warm from here
        stage_slacks(Y, work, ws.s)
        ws.lam[:] = 0.0
        seed_slacks(ws.s, ws.sv, ws.lam, work, kappas[-1], st.settings.slack_floor, 1.0)
        return relaxed, out, False
    if not inside:
        Y[:] = ws.Y0  # the primal-dual start is the plan itself; pull_inside only relaxed rows
        stage_slacks(Y, work, ws.s)
    if not warm:
        ws.lam[:] = 0.0
    seed_slacks(ws.s, ws.sv, ws.lam, work, kappas[0], st.settings.slack_floor,
                st.settings.dual_floor if warm == START_WARM or warm == START_CONTINUE else 1.0)
    # One call site of primal_dual_solve (a second one compiled the common path slower: 1-5 us)
    jump, settings, jumped = st.jump, st.settings, False
    while True:
        out = primal_dual_solve(Y, nu, solve_data, schedule, settings, start_limit, ws)
        if jumped or out.code != CODE_POOR_START or warm != START_WARM \
                or jump.kappas.shape[0] == 0:
            return relaxed, out, jumped
        # Nothing moved (a poor start returns before its first step): Y is the shifted plan,
        # ws.s its slacks, ws.h its pulled right-hand sides.
        schedule, settings, start_limit, jumped = jump, st.jump_settings, np.inf, True
        ws.lam[:] = 0.0
        seed_slacks(ws.s, ws.sv, ws.lam, work, jump.kappas[0], settings.slack_floor, 1.0)
