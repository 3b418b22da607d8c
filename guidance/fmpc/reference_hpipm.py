"""HPIPM through CasADi's structured OCP interface: a Riccati-based primal-dual interior point
solver of the exact QP (2.14)-(2.16), the peer the fast MPC is measured against (benchmark),
as a controller with ExactMPC's interface (``HpipmMPC``).

CasADi's ``conic("hpipm")`` wants the variables in stage order [x_0 u_0 x_1 u_1 ... x_T] and
the rows as [gap_0 lincon_0 gap_1 lincon_1 ... lincon_T], with gap_k: A x_k + B u_k - x_{k+1}
= -w and lincon_k: Fx x_k + Fu u_k <= f (Ff x_T <= ff at T); x_0 is a variable fixed by its
bounds. That is z (2.13) with x_0 in front, so the solution's z is the answer without x_0.
The stage blocks of the cost are ``layout.cost_hessian`` / ``cost_gradient`` (2H and g).

Only hard rows (a soft row is an InvalidInputError). ``casadi`` is a dev dependency, imported
when the backend is built. ``INF`` stands for an infinite bound: CasADi's default 1e8 made
HPIPM hit its iteration cap (shared/reference/mpc-side-by-side.md). HPIPM's "speed" mode: the
fastest of its modes here (2.4 against 3.1 ms a solve at T = 10, 15 against 18 iterations, the
same answer within its tolerance).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from guidance.errors import InvalidInputError, SolverError
from guidance.fmpc.layout import cost_gradient, cost_hessian
from guidance.fmpc.problem import MpcProblem
from guidance.fmpc.solution import MpcSolution, SolveStatus
from guidance.validate import as_array

INF = 1e3


class HpipmMPC:
    """MPC by HPIPM each tick, with ``ExactMPC``'s interface: ``solve(x0, problem=None) ->
    MpcSolution``; ``solve_time`` is the CasADi call alone (its copies of the data included).

    eps: HPIPM's tolerance on each residual (stationarity, equalities, inequalities,
    complementarity); max_iter its iteration cap. A CasADi error is a SolverError.
    """

    def __init__(self, problem: MpcProblem, eps: float = 1e-6, max_iter: int = 200) -> None:
        import casadi as ca

        if not isinstance(problem, MpcProblem):
            raise InvalidInputError(f"problem: expected MpcProblem, got {type(problem).__name__}")
        self._check_hard(problem)
        self.ca, self.problem = ca, problem
        self.eps, self.max_iter = float(eps), int(max_iter)
        self.key = None
        self.solver = None
        self.warm = None

    @staticmethod
    def _check_hard(p: MpcProblem) -> None:
        if any(v is not None and np.size(v) for v in (p.f_soft, p.ff_soft)):
            raise InvalidInputError("hpipm: soft rows are not supported by this adapter")

    def solve(self, x0, problem: MpcProblem | None = None) -> MpcSolution:
        if problem is not None:
            if not isinstance(problem, MpcProblem):
                kind = type(problem).__name__
                raise InvalidInputError(f"problem: expected MpcProblem, got {kind}")
            if (problem.T, problem.n, problem.m) != (self.problem.T, self.problem.n,
                                                     self.problem.m):
                raise InvalidInputError("problem: must keep T, n and m of the solver's problem")
            self._check_hard(problem)
            self.problem = problem
        p = self.problem
        x0 = as_array("x0", x0, (p.n,))
        try:
            z, status, iters, seconds = self._solve(x0)
        except RuntimeError as exc:  # CasADi's errors
            raise SolverError(f"hpipm: {exc}") from exc
        rows = z.reshape(p.T, p.m + p.n)  # [u_t, x_{t+1}]: z of (2.13)
        u, x = rows[:, :p.m], rows[:, p.m:]
        xs = np.vstack([x0, x])
        r_p = xs[1:] - (xs[:-1] @ p.A.T + u @ p.B.T + p.w)
        return MpcSolution(u=u.copy(), x=x.copy(), status=status, iterations=iters,
                           residual_primal=float(np.linalg.norm(r_p)), residual_dual=np.nan,
                           solve_time=seconds)

    def _structure(self, p):
        """The constant parts: A (rows in stage order), bounds of its rows, ng per stage."""
        n, m, T = p.n, p.m, p.T
        nz = n + m
        Fx, Fu, f = p.stage_rows(soft=False)
        blocks, lo, hi, ng = [], [], [], []
        nvar = T * nz + n
        G = np.hstack([p.A, p.B])
        for k in range(T + 1):
            if k < T:
                gap = np.zeros((n, nvar))
                gap[:, k * nz:(k + 1) * nz] = G
                gap[:, (k + 1) * nz:(k + 1) * nz + n] = -np.eye(n)
                blocks.append(gap)
                lo.append(-p.w)
                hi.append(-p.w)
                keep = np.any(Fu[k] != 0.0, axis=1) if k == 0 else np.ones(len(f[k]), bool)
                rows = np.zeros((int(keep.sum()), nvar))
                rows[:, k * nz:k * nz + n] = Fx[k][keep]
                rows[:, k * nz + n:(k + 1) * nz] = Fu[k][keep]
                bound = f[k][keep]
            else:
                rows = np.zeros((len(p.ff), nvar))
                rows[:, k * nz:k * nz + n] = p.Ff
                bound = p.ff
            blocks.append(rows)
            lo.append(np.full(len(bound), -INF))
            hi.append(bound)
            ng.append(rows.shape[0])
        A = sp.csc_matrix(np.vstack(blocks))
        return A, np.concatenate(lo), np.concatenate(hi), ng

    def _solve(self, x0):
        """(x without x_0, status, iterations, seconds of the CasADi call) at state x0."""
        ca = self.ca
        p = self.problem
        n, m, T = p.n, p.m, p.T
        key = (id(p.A), id(p.B), id(p.w), id(p.Fx), id(p.Fu), id(p.f), id(p.Ff), id(p.ff),
               id(p.Q), id(p.R), id(p.Qf))
        if key != self.key:
            A, lba, uba, ng = self._structure(p)
            Hc = cost_hessian(p)
            H = sp.block_diag([Hc[t] for t in range(T)] + [Hc[T][:n, :n]], format="csc")
            self.A, self.lba, self.uba, self.H = A, lba, uba, H
            self.Adm, self.Hdm = ca.DM(A), ca.DM(H)
            opts = {"N": T, "nx": [n] * (T + 1), "nu": [m] * T + [0], "ng": ng, "inf": INF,
                    "print_problem": False, "error_on_fail": False,
                    "hpipm": {"mode": "speed", "res_g_max": self.eps, "res_b_max": self.eps,
                              "res_d_max": self.eps, "res_m_max": self.eps,
                              "iter_max": self.max_iter}}
            self.solver = ca.conic("hpipm", "hpipm", {"h": self.Hdm.sparsity(),
                                                      "a": self.Adm.sparsity()}, opts)
            self.key, self.warm = key, None
        gc = cost_gradient(p, cost_hessian(p))
        g = np.concatenate([gc[:T].ravel(), gc[T, :n]])
        lbx = np.full(T * (n + m) + n, -INF)
        ubx = np.full(T * (n + m) + n, INF)
        lbx[:n] = ubx[:n] = x0
        args = {"h": self.Hdm, "g": g, "a": self.Adm, "lba": self.lba, "uba": self.uba,
                "lbx": lbx, "ubx": ubx}
        if self.warm is not None:
            args["x0"] = self.warm
        t0 = time.perf_counter()
        out = self.solver(**args)
        seconds = time.perf_counter() - t0
        stats = self.solver.stats()
        x = np.asarray(out["x"]).ravel()
        self.warm = x
        status = SolveStatus.SOLVED if stats.get("success") else SolveStatus.ITERATION_LIMIT
        return x[n:], status, int(stats.get("iter_count", -1)), seconds

