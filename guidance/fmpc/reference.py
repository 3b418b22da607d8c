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


@dataclass(frozen=True)
class ClarabelForm:
    """``qp`` as Clarabel takes it: min 1/2 v'Pv + q'v s.t. A v + s = b, s in (zero, nonneg) cones.

    ``P`` is the upper triangle (CSC, sorted); ``key`` identifies the row split so a caller can
    tell whether ``DefaultSolver.update`` may be used instead of a rebuild.
    """

    P: sp.csc_matrix
    A: sp.csc_matrix
    b: np.ndarray
    n_zero: int
    n_nonneg: int
    key: tuple

    def cones(self) -> list:
        import clarabel

        return [clarabel.ZeroConeT(self.n_zero), clarabel.NonnegativeConeT(self.n_nonneg)]


def clarabel_form(qp: QpForm) -> ClarabelForm:
    """Map OSQP's l <= A v <= u: equality rows to the zero cone, finite upper bounds to
    A v <= u and finite lower bounds to -A v <= -l (the nonnegative cone)."""
    eq = np.isfinite(qp.l) & np.isfinite(qp.u) & (qp.l == qp.u)
    up = np.isfinite(qp.u) & ~eq
    lo = np.isfinite(qp.l) & ~eq
    A = sp.csr_matrix(qp.A)
    A_cl = sp.vstack([A[eq], A[up], -A[lo]], format="csc")
    A_cl.sort_indices()
    P = sp.triu(sp.csc_matrix(qp.P), format="csc")
    P.sort_indices()
    b = np.concatenate([qp.u[eq], qp.u[up], -qp.l[lo]])
    n_zero, n_nonneg = int(eq.sum()), int(up.sum() + lo.sum())
    key = (n_zero, n_nonneg, eq.tobytes(), up.tobytes(), lo.tobytes())
    return ClarabelForm(P=P, A=A_cl, b=b, n_zero=n_zero, n_nonneg=n_nonneg, key=key)


def solve_clarabel(qp: QpForm, tol: float = 1e-10) -> ReferenceSolution:
    """Solve ``qp`` with Clarabel to tolerance ``tol``; raise SolverError unless it is solved."""
    import clarabel

    form = clarabel_form(qp)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    settings.tol_ktratio = 1e-8
    solver = clarabel.DefaultSolver(form.P, qp.q, form.A, form.b, form.cones(), settings)
    sol = solver.solve()
    status = str(sol.status)
    if "Solved" not in status:
        raise SolverError(f"clarabel: the reference QP was not solved (status {status})")
    v = np.asarray(sol.x, dtype=np.float64)
    u, x = qp.split(v)
    return ReferenceSolution(v=v, u=u, x=x, cost=qp.objective(v), status=status,
                             solve_time=float(sol.solve_time))
