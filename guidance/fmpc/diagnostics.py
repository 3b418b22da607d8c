"""One Newton system of a FastMPC at a given iterate, in z order (2.13): for tests and debugging.

Not on the hot path: it allocates and assembles the dense Phi~ from its stage blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.errors import InvalidInputError, SolverError
from guidance.fmpc.kernels import (
    add_barrier_gradient,
    add_soft_gradient,
    barrier_weights,
    form_phi,
    linear_residual,
    mask_residual,
    riccati_direction,
    stage_slacks,
)
from guidance.fmpc.layout import workspace
from guidance.validate import as_array


@dataclass(frozen=True)
class NewtonSystem:
    """r_d~ (2.54), r_p (2.27), Phi~ (2.53) dense, and the step (dz, dnu) of (2.52); z order."""

    r_d: np.ndarray
    r_p: np.ndarray
    Phi: np.ndarray
    dz: np.ndarray
    dnu: np.ndarray
    slack: np.ndarray  # h - P z of the active hard rows, stage by stage


def stage_array(problem, x0, u, x) -> np.ndarray:
    """Y (T+1, n+m) of the kernels' layout from x0 (n,), u (T, m), x (T, n)."""
    n, m, T = problem.n, problem.m, problem.T
    Y = np.zeros((T + 1, n + m))
    Y[0, :n] = as_array("x0", x0, (n,))
    Y[:T, n:] = as_array("u", u, (T, m))
    Y[1:, :n] = as_array("x", x, (T, n))
    return Y


def newton_system(solver, x0, u, x, nu, kappa: float) -> NewtonSystem:
    """The Newton system of ``solver``'s current problem at (x0, u, x, nu) for barrier ``kappa``.

    Raises InvalidInputError when the iterate is not strictly inside the hard rows.
    """
    p = solver.problem
    n, m, T = p.n, p.m, p.T
    Y = stage_array(p, x0, u, x)
    nu = as_array("nu", nu, (T, n)).copy()
    data = solver._data
    hard, soft = data.hard, data.soft
    s = np.zeros_like(hard.h)
    ss = np.zeros_like(soft.h)
    stage_slacks(Y, hard, s)
    stage_slacks(Y, soft, ss)
    active = hard.nnz > 0
    if np.any(s[active] <= 0.0):
        raise InvalidInputError("u, x: the iterate must satisfy the hard rows strictly")
    rd = np.zeros_like(Y)
    rp = np.zeros((T, n))
    linear_residual(Y, nu, data.cost, data.dyn, rd, rp, False)
    add_barrier_gradient(s, np.zeros_like(s), 0.0, hard, kappa, rd)
    add_soft_gradient(ss, np.zeros_like(ss), 0.0, soft, data.weight, data.rho, rd)
    mask_residual(rd, n)
    Phi = np.zeros((T + 1, n + m, n + m))
    wrow = np.zeros_like(s)
    barrier_weights(s, hard, kappa, wrow)
    form_phi(data.cost.Hc, wrow, hard, ss, soft, data.weight, data.rho, Phi)
    nz = n + m
    ws = workspace(n, m, T, hard.h.shape[1], soft.h.shape[1])
    if not riccati_direction(Phi, rd, rp, data.dyn, ws):
        raise SolverError("newton_system: the Riccati factorisation failed")
    dY, dnu = ws.dY, ws.dnu
    N = T * nz
    # Dense Phi in z order: stage block t covers Y.ravel()[t nz : (t+1) nz], shifted by n.
    full = np.zeros(((T + 1) * nz, (T + 1) * nz))
    for t in range(T + 1):
        full[t * nz : (t + 1) * nz, t * nz : (t + 1) * nz] = Phi[t]
    sl = slice(n, n + N)
    return NewtonSystem(r_d=rd.ravel()[sl].copy(), r_p=rp.ravel().copy(), Phi=full[sl, sl].copy(),
                        dz=dY.ravel()[sl].copy(), dnu=dnu.ravel().copy(), slack=s[active].copy())


@dataclass(frozen=True)
class PrimalDualSystem:
    """The primal-dual residuals and step (``primal_dual``) at one iterate; z order, rows of
    the active hard rows stage by stage (as ``MpcProblem.stacked``)."""

    r_d: np.ndarray  # 2H z + g + P' lambda + weight P~' d~ + C' nu
    r_p: np.ndarray  # C z - b
    r_i: np.ndarray  # P z + sv - h
    r_c: np.ndarray  # sv o lambda - kappa
    dz: np.ndarray
    dnu: np.ndarray
    dsv: np.ndarray
    dlam: np.ndarray
    shift: np.ndarray  # the corrector's change of each row's target sv lambda (0: predictor)


def primal_dual_system(solver, x0, u, x, nu, sv, lam, kappa: float,
                       corrector: bool = False) -> PrimalDualSystem:
    """The primal-dual step of ``solver``'s current problem at (x0, u, x, nu, sv, lambda);
    ``corrector``: Mehrotra's corrected step (``primal_dual.correct``), its shift in ``shift``."""
    from guidance.fmpc.primal_dual import correct, residuals, slack_step

    p = solver.problem
    n, m, T = p.n, p.m, p.T
    Y = stage_array(p, x0, u, x)
    data = solver._data
    hard, soft = data.hard, data.soft
    ws = workspace(n, m, T, hard.h.shape[1], soft.h.shape[1])
    active = hard.nnz > 0
    nu = as_array("nu", nu, (T, n)).copy()
    ws.sv[active] = as_array("sv", sv, (int(active.sum()),))
    ws.lam[active] = as_array("lam", lam, (int(active.sum()),))
    ws.sv[~active] = 1.0
    if np.any(ws.sv[active] <= 0.0) or np.any(ws.lam[active] <= 0.0):
        raise InvalidInputError("sv, lam: expected positive slacks and multipliers")
    stage_slacks(Y, hard, ws.s)
    stage_slacks(Y, soft, ws.ss)
    linear_residual(Y, nu, data.cost, data.dyn, ws.rd_lin, ws.rp_lin, False)
    residuals(ws, data, kappa, n)
    r_c = ws.sv[active] * ws.lam[active] - kappa
    r_i = ws.sv[active] - ws.s[active]
    r_d, r_p = ws.rd_lin.copy(), ws.rp.copy()
    wrow = np.where(active, ws.lam / ws.sv, 0.0)
    Phi = np.zeros((T + 1, n + m, n + m))
    form_phi(data.cost.Hc, wrow, hard, ws.ss, soft, data.weight, data.rho, Phi)
    if not riccati_direction(Phi, ws.rd, ws.rp, data.dyn, ws):
        raise SolverError("primal_dual_system: the Riccati factorisation failed")
    max_p, max_d = slack_step(ws.s, ws.sv, ws.dY, ws.lam, hard, kappa, ws.shift, ws.dss_h,
                              ws.dlam, ws.ds)
    if corrector and not correct(ws, hard, data.dyn, kappa, max_p, max_d)[0]:
        raise SolverError("primal_dual_system: the corrected direction is not finite")
    sl = slice(n, n + T * (n + m))
    return PrimalDualSystem(r_d=r_d.ravel()[sl].copy(), r_p=r_p.ravel().copy(), r_i=r_i,
                            r_c=r_c, dz=ws.dY.ravel()[sl].copy(), dnu=ws.dnu.ravel().copy(),
                            dsv=ws.dss_h[active].copy(), dlam=ws.dlam[active].copy(),
                            shift=ws.shift[active].copy())
