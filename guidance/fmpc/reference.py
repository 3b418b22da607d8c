"""The exact MPC QP solved by Clarabel: the reference the fast solver is measured against.

Takes the OSQP form of ``guidance.fmpc.qp.QpForm`` and maps it to Clarabel's
A v + s = b, s in K: equality rows to the zero cone, finite upper bounds to A v <= u and finite
lower bounds to -A v <= -l (nonnegative cone). Clarabel's errors become ``SolverError``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from guidance.errors import SolverError
from guidance.fmpc.qp import QpForm


@dataclass(frozen=True)
class ReferenceSolution:
    """v = [z, slacks]; u (T, m) = u_0..u_{T-1}; x (T, n) = x_1..x_T; ``cost`` with the constant."""

    v: np.ndarray
    u: np.ndarray
    x: np.ndarray
    cost: float
    status: str
    solve_time: float


def solve_clarabel(qp: QpForm, tol: float = 1e-10) -> ReferenceSolution:
    """Solve ``qp`` with Clarabel to tolerance ``tol``; raise SolverError unless it is solved."""
    import clarabel

    eq = np.isfinite(qp.l) & np.isfinite(qp.u) & (qp.l == qp.u)
    up = np.isfinite(qp.u) & ~eq
    lo = np.isfinite(qp.l) & ~eq
    A = qp.A.tocsr()
    A_cl = sp.vstack([A[eq], A[up], -A[lo]], format="csc")
    b_cl = np.concatenate([qp.u[eq], qp.u[up], -qp.l[lo]])
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(up.sum() + lo.sum()))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    settings.tol_ktratio = 1e-8
    solver = clarabel.DefaultSolver(sp.triu(qp.P, format="csc"), qp.q, A_cl, b_cl, cones, settings)
    sol = solver.solve()
    status = str(sol.status)
    if "Solved" not in status:
        raise SolverError(f"clarabel: the reference QP was not solved (status {status})")
    v = np.asarray(sol.x, dtype=np.float64)
    u, x = qp.split(v)
    return ReferenceSolution(v=v, u=u, x=x, cost=qp.objective(v), status=status,
                             solve_time=float(sol.solve_time))
