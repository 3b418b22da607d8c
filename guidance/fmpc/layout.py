"""MpcProblem -> the named structures the kernels take (one (T+1, n+m) layout, see ``kernels``).

    StageRows       idx, val, nnz, h          hard or soft rows, padded sparse, per stage
    CostRows        Hc, idx, val, nnz, gc, u_ref     2H per stage, its nonzero rows, g (2.20)
    Dynamics        Gi, Gj, Gv, w             x_{t+1} = G [x_t; u_t] + w, G as triplets
    NewtonData      cost, dyn, hard, soft, weight, rho     everything of one problem
    Schedule        kappas, budgets           (kappa, Newton steps) per continuation level
    NewtonSettings  tol, feas_tol, alpha, beta
    Workspace       the work arrays of a solve (``workspace`` sizes them)
    Statics         settings, margin, sweeps, ws, jump, jump_settings   what stays from solve
                    to solve (jump: the restart a poor warm start goes on to in the same call)
    NewtonOutcome   code, iterations, residual_dual, residual_primal, residual_start

Each is built by name through ``common.structs.build`` (a missing, unknown or mistyped field is
a StructFieldError). ``FastMPC`` rebuilds only the groups whose arrays changed.

Transport: the kernel Python calls per solve takes Statics in a carrier (common.structs.carry)
and NewtonData as nested plain tuples (``plain_data``), rebuilt inside numba (``newton_data``).
Why: numba types a NamedTuple argument in Python on every call (about 10 us for these two),
carriers and plain tuples in C; the data changes with the problem, and a fresh carrier costs
about 10 us to make, a plain tuple nothing (docs/decisions.md).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from common.structs import build
from guidance.fmpc.problem import MpcProblem

_F1, _F2, _F3 = (np.float64, 1), (np.float64, 2), (np.float64, 3)
_I1, _I2, _I3 = (np.int64, 1), (np.int64, 2), (np.int64, 3)


class StageRows(NamedTuple):
    """Padded sparse rows per stage t = 0..T (index T: terminal rows)."""

    idx: np.ndarray  # (T+1, L, K) int64, columns of Y[t]
    val: np.ndarray  # (T+1, L, K)
    nnz: np.ndarray  # (T+1, L) int64, 0 = inactive row
    h: np.ndarray  # (T+1, L) right-hand sides f_t (x_0 enters through Y[0, :n])
    LAYOUT = {"idx": _I3, "val": _F3, "nnz": _I2, "h": _F2}


class CostRows(NamedTuple):
    """2H per stage (dense blocks and their nonzero rows) and g with the references folded in."""

    Hc: np.ndarray  # (T+1, n+m, n+m)
    idx: np.ndarray  # (T+1, n+m, K) int64: nonzero columns of each row of Hc[t]
    val: np.ndarray  # (T+1, n+m, K)
    nnz: np.ndarray  # (T+1, n+m) int64
    gc: np.ndarray  # (T+1, n+m)
    u_ref: np.ndarray  # (T, m) input reference (a cold start holds it)
    LAYOUT = {"Hc": _F3, "idx": _I3, "val": _F3, "nnz": _I2, "gc": _F2, "u_ref": _F2}


class Dynamics(NamedTuple):
    """x_{t+1} = G [x_t; u_t] + w; G = [A B] as (row, col, value) triplets of its nonzeros."""

    Gi: np.ndarray  # (nnz,) int64
    Gj: np.ndarray  # (nnz,) int64
    Gv: np.ndarray  # (nnz,)
    w: np.ndarray  # (n,)
    LAYOUT = {"Gi": _I1, "Gj": _I1, "Gv": _F1, "w": _F1}


class NewtonData(NamedTuple):
    """One problem as the Newton loop reads it."""

    cost: CostRows
    dyn: Dynamics
    hard: StageRows
    soft: StageRows
    weight: float  # soft_weight of (2.39)
    rho: float  # soft_rho of (2.45)
    LAYOUT = {"weight": float, "rho": float}


class Schedule(NamedTuple):
    """Barrier weights, one per continuation level, and the Newton steps at each."""

    kappas: np.ndarray  # (levels,)
    budgets: np.ndarray  # (levels,) int64
    LAYOUT = {"kappas": _F1, "budgets": _I1}


class NewtonSettings(NamedTuple):
    tol: float  # stop when ||[r~_d, r_p]|| <= tol
    feas_tol: float  # ||r_p|| above this: the first step restores the dynamics
    alpha: float  # line search: sufficient decrease
    beta: float  # line search: shrink factor
    primal_dual: bool  # the primal-dual step (``primal_dual``) instead of the barrier's
    dual_floor: float  # a warm start's multipliers are at least dual_floor kappa / s
    slack_floor: float  # a start's slack variables are at least this
    corrector: bool  # primal-dual: Mehrotra's corrector on each step (``primal_dual``)
    LAYOUT = {"tol": float, "feas_tol": float, "alpha": float, "beta": float,
              "primal_dual": bool, "dual_floor": float, "slack_floor": float, "corrector": bool}


class NewtonOutcome(NamedTuple):
    """What ``newton_solve`` returns: a status code (``kernels``), steps taken, final residual
    norms, and ||r|| at the initial iterate (NaN when it was never evaluated)."""

    code: int
    iterations: int
    residual_dual: float
    residual_primal: float
    residual_start: float


class Workspace(NamedTuple):
    """Work arrays of one Newton loop (sizes from ``workspace``)."""

    rd: np.ndarray  # (T+1, nz) r~_d at the trial point
    rp: np.ndarray  # (T, n) r_p at the trial point
    rd_lin: np.ndarray  # (T+1, nz) the linear part of r_d at the iterate
    rp_lin: np.ndarray  # (T, n)
    drd: np.ndarray  # (T+1, nz) its change along the direction
    drp: np.ndarray  # (T, n)
    s: np.ndarray  # (T+1, L) hard slacks
    ds: np.ndarray  # (T+1, L) P dz
    ss: np.ndarray  # (T+1, Ls) soft slacks
    dss: np.ndarray  # (T+1, Ls) P~ dz
    Phi: np.ndarray  # (T+1, nz, nz)
    Ps: np.ndarray  # (T+1, n, n) Riccati: cost-to-go Hessians
    ps: np.ndarray  # (T+1, n) and gradients
    Ks: np.ndarray  # (T, m, n) feedback gains
    ks: np.ndarray  # (T, m) and offsets
    Qw: np.ndarray  # (nz, nz) Q_t
    Mw: np.ndarray  # (n, nz) P_{t+1} G
    Lw: np.ndarray  # (T, m, m) Cholesky factors of Quu per stage (kept for a second solve)
    qv: np.ndarray  # (nz,) q_t
    a: np.ndarray  # (n,) P_{t+1} c_t + p_{t+1}
    dY: np.ndarray  # (T+1, nz) the direction dz
    dnu: np.ndarray  # (T, n) and dnu
    h: np.ndarray  # (T+1, L) the solve's copy of the hard right-hand sides (pull_inside relaxes)
    Y0: np.ndarray  # (T+1, nz) the initial iterate before the pull inside
    wrow: np.ndarray  # (T+1, L) curvature of each hard row in Phi~ (kappa / s^2 or lambda / s)
    lam: np.ndarray  # (T+1, L) multipliers of the hard rows (primal-dual; kept between solves)
    sv: np.ndarray  # (T+1, L) slack variables of the hard rows (primal-dual; kept between solves)
    dlam: np.ndarray  # (T+1, L) their step
    dss_h: np.ndarray  # (T+1, L) the slack variables' step
    rd_lin0: np.ndarray  # (T+1, nz) 2H z + g + C' nu at the iterate (primal-dual line search)
    drd_nu: np.ndarray  # (T+1, nz) C' dnu
    shift: np.ndarray  # (T+1, L) the corrector's change of each row's target sv lambda
    LAYOUT = {"rd": _F2, "rp": _F2, "rd_lin": _F2, "rp_lin": _F2, "drd": _F2, "drp": _F2,
              "s": _F2, "ds": _F2, "ss": _F2, "dss": _F2, "Phi": _F3, "Ps": _F3, "ps": _F2,
              "Ks": _F3, "ks": _F2, "Qw": _F2, "Mw": _F2, "Lw": _F3, "qv": _F1, "a": _F1,
              "dY": _F2, "dnu": _F2, "h": _F2, "Y0": _F2, "wrow": _F2, "lam": _F2,
              "sv": _F2, "dlam": _F2,
              "dss_h": _F2, "rd_lin0": _F2, "drd_nu": _F2, "shift": _F2}


class Statics(NamedTuple):
    """What a solver keeps from solve to solve."""

    settings: NewtonSettings
    margin: float  # interior_margin of the pull inside (``start``)
    sweeps: int  # its projection sweeps per stage
    ws: Workspace
    # A warm solve with a poor start restarts at once from the shifted plan on this schedule
    # and these settings (no second call: docs/decisions.md, fmpc10c); no levels: it returns
    jump: Schedule
    jump_settings: NewtonSettings
    LAYOUT = {"margin": float, "sweeps": int}


def workspace(n: int, m: int, T: int, L: int, Ls: int) -> Workspace:
    """Zeroed work arrays for horizon T, n states, m inputs, L hard and Ls soft rows a stage."""
    nz = n + m
    shapes = {"rd": (T + 1, nz), "rp": (T, n), "rd_lin": (T + 1, nz), "rp_lin": (T, n),
              "drd": (T + 1, nz), "drp": (T, n), "s": (T + 1, L), "ds": (T + 1, L),
              "ss": (T + 1, Ls), "dss": (T + 1, Ls), "Phi": (T + 1, nz, nz),
              "Ps": (T + 1, n, n), "ps": (T + 1, n), "Ks": (T, m, n), "ks": (T, m),
              "Qw": (nz, nz), "Mw": (n, nz), "Lw": (T, m, m), "qv": (nz,), "a": (n,),
              "dY": (T + 1, nz), "dnu": (T, n), "h": (T + 1, L), "Y0": (T + 1, nz),
              "wrow": (T + 1, L), "lam": (T + 1, L), "sv": (T + 1, L),
              "dlam": (T + 1, L), "dss_h": (T + 1, L),
              "rd_lin0": (T + 1, nz), "drd_nu": (T + 1, nz), "shift": (T + 1, L)}
    return build(Workspace, {k: np.zeros(v) for k, v in shapes.items()})


def dynamics(problem: MpcProblem) -> Dynamics:
    """G = [A B] as triplets, and w."""
    Gi, Gj, Gv = dynamics_triplets(problem)
    return build(Dynamics, {"Gi": Gi, "Gj": Gj, "Gv": Gv,
                            "w": np.ascontiguousarray(problem.w, dtype=np.float64)})


def cost_rows(problem: MpcProblem, Hc: np.ndarray, rows: tuple | None = None) -> CostRows:
    """2H (``Hc``, from ``cost_hessian``) with its nonzero rows, and g of ``problem``; ``rows``
    reuses the (idx, val, nnz) of an unchanged Hc (only the references moved)."""
    idx, val, nnz = sparse_rows(Hc) if rows is None else rows
    # by keyword, unchecked: every array is made here (per tick: build's checks cost 3 us)
    return CostRows(Hc=Hc, idx=idx, val=val, nnz=nnz, gc=cost_gradient(problem, Hc),
                    u_ref=np.array(problem.u_ref, dtype=np.float64))  # ours: refreshed in place


def plain_data(data: NewtonData) -> tuple:
    """NewtonData as nested plain tuples (module docstring); ``newton_data`` reverses it."""
    return (tuple(data.cost), tuple(data.dyn), tuple(data.hard), tuple(data.soft), data.weight,
            data.rho)


@njit(cache=True)
def newton_data(cost, dyn, hard, soft, weight, rho):
    """NewtonData from ``plain_data(...)`` unpacked (``newton_data(*plain)``); each group's
    plain tuple is in its field order, as ``tuple(group)`` gives it."""
    return NewtonData(cost=CostRows(*cost), dyn=Dynamics(*dyn), hard=StageRows(*hard),
                      soft=StageRows(*soft), weight=weight, rho=rho)


def dynamics_triplets(problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G = [A B] as (row, col, value) of its nonzeros: x_{t+1} = G [x_t; u_t] + w."""
    G = np.hstack([problem.A, problem.B])
    i, j = np.nonzero(G)
    return i.astype(np.int64), j.astype(np.int64), G[i, j].copy()


def cost_hessian(problem: MpcProblem) -> np.ndarray:
    """Hc (T+1, n+m, n+m) = 2H per stage: 2 Q_t on x_t (t = 1..T, Qf at T), 2 R_t on u_t."""
    n, m, T = problem.n, problem.m, problem.T
    Hc = np.zeros((T + 1, n + m, n + m))
    Hc[:, :n, :n] = 2.0 * problem.Q_stages()
    Hc[:T, n:, n:] = 2.0 * problem.R_stages()
    return Hc


def cost_gradient(problem: MpcProblem, Hc: np.ndarray) -> np.ndarray:
    """gc (T+1, n+m) = g of (2.20) with the references of (4.1): -2 Q xr + q, -2 R ur + r."""
    gc = np.zeros((problem.T + 1, Hc.shape[1]))
    u_ref = np.array(problem.u_ref, dtype=np.float64)
    fold_references(Hc, problem.x_ref, u_ref, problem.q, problem.r, gc, u_ref)
    return gc


def refresh_references(cost: CostRows, problem: MpcProblem) -> None:
    """A problem whose references (x_ref, u_ref, q, r) alone changed, into ``cost`` in place:
    gc refolded and u_ref copied (per tick: no new arrays, no structures rebuilt)."""
    fold_references(cost.Hc, problem.x_ref, problem.u_ref, problem.q, problem.r, cost.gc,
                    cost.u_ref)


@njit(cache=True)
def fold_references(Hc, x_ref, u_ref, q, r, gc, u_ref_out):
    """gc[1:, :n] = -2Q_t x_ref,t + q_t and gc[:T, n:] = -2R_t u_ref,t + r_t (2.20), (4.1), in
    place, the x_0 and u_T entries zero; u_ref copied into u_ref_out (may be u_ref itself)."""
    T, n = x_ref.shape
    m = u_ref.shape[1]
    u_ref_out[:] = u_ref
    for i in range(n):
        gc[0, i] = 0.0
    for i in range(m):
        gc[T, n + i] = 0.0
    for t in range(T):
        for i in range(n):
            acc = q[t, i]
            for j in range(n):
                acc -= Hc[t + 1, i, j] * x_ref[t, j]
            gc[t + 1, i] = acc
        for i in range(m):
            acc = r[t, i]
            for j in range(m):
                acc -= Hc[t, n + i, n + j] * u_ref[t, j]
            gc[t, n + i] = acc


def stage_rows(problem: MpcProblem, soft: bool) -> StageRows:
    """Hard (or soft) rows in the padded sparse layout; stage-0 rows without u part inactive."""
    n, m, T = problem.n, problem.m, problem.T
    Fx, Fu, f = problem.stage_rows(soft=soft)
    Ff, ff = (problem.Ff_soft, problem.ff_soft) if soft else (problem.Ff, problem.ff)
    l, k = f.shape[1], Ff.shape[0]
    L = max(l, k, 1)
    F = np.zeros((T + 1, L, n + m))
    F[:T, :l, :n] = Fx
    F[:T, :l, n:] = Fu
    F[0, ~np.any(Fu[0] != 0.0, axis=1)] = 0.0  # x_0 is data: those rows are constants
    F[T, :k, :n] = Ff
    h = np.ones((T + 1, L))
    h[:T, :l] = f
    h[T, :k] = ff
    idx, val, nnz = sparse_rows(F)
    return build(StageRows, {"idx": idx, "val": val, "nnz": nnz, "h": h})


def sparse_rows(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(S, R, C) stage matrices -> padded row lists (idx, val, nnz) of their nonzeros."""
    mask = F != 0.0
    nnz = mask.sum(axis=2).astype(np.int64)
    K = max(int(nnz.max()), 1) if nnz.size else 1
    order = np.argsort(~mask, axis=2, kind="stable")[:, :, :K]
    val = np.take_along_axis(F, order, axis=2)
    return order.astype(np.int64), np.ascontiguousarray(val), nnz
