"""Exact MPC: the QP of ``MpcProblem.to_qp`` solved by a general QP solver (reference controller).

The fast MPC approximates this QP (barrier weight kappa > 0, a fixed Newton budget); this
module solves it exactly, so tests and the benchmark can measure the fast solver against
the true MPC law. Same interface as ``FastMPC``: ``ExactMPC(problem, backend).solve(x0,
problem=None) -> MpcSolution``.

Backends (``QpBackend``), each fed the OSQP form  min 1/2 z'Pz + q'z,  l <= A z <= u:
    CLARABEL  interior point. Built once; later ticks call ``DefaultSolver.update`` with the
              new data (P, q, A, b) when the sparsity pattern is unchanged, else rebuild.
              Clarabel has no warm start (interior point), so ``update`` only saves setup.
    OSQP      ADMM, ``update`` of the data and OSQP's own warm start from the previous
              solution (both primal and dual), polishing off.
    PIQP      proximal interior point, sparse; ``update`` of the data, no warm start.
    DAQP      dual active set on the condensed problem (states eliminated through the
              dynamics, z = M v + c, v = inputs and slacks), warm-started from the previous
              solution via ``primal_start`` (which seeds the active set). Dense, so best at
              small horizons; soft-constraint slacks become dense variables too (slow).

Symbols: z (2.13) = [u_0, x_1, ..., u_{T-1}, x_T] (+ slacks of the soft constraints, after
z); C z = b (2.16) are the rows of A with l = u; P z <= h (2.15) and the soft rows the rest.

Departures: none from the thesis (this is the exact problem (2.14)-(2.16) with (2.37)).
``residual_primal`` is ||max(A z - u, 0) + max(l - A z, 0)|| on the solver's answer;
``residual_dual`` is what the backend reports (NaN for DAQP, whose dual lives in the condensed
space); ``iterations`` the backend's count; ``solve_time`` perf_counter around the backend's
own work only (its setup or data update, and its solve), not this adapter's conversions of the
QP (triangles, row splits, DAQP's condensing), which a tuned caller would mostly do once;
``last_tick_time`` adds those conversions (everything but ``to_qp``).
"""

from __future__ import annotations

import time
from enum import Enum

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from guidance.errors import GuidanceError, InvalidInputError, SolverError
from guidance.fmpc import MpcProblem, MpcSolution, SolveStatus
from guidance.fmpc.reference import clarabel_form
from guidance.validate import as_array

BIG = 1e20  # finite stand-in for an infinite bound (DAQP)


class QpBackend(Enum):
    CLARABEL = "clarabel"
    OSQP = "osqp"
    PIQP = "piqp"
    DAQP = "daqp"


# Tight defaults: this is the reference. eps is the backend's absolute/relative tolerance.
DEFAULT_EPS = {QpBackend.CLARABEL: 1e-9, QpBackend.OSQP: 1e-5, QpBackend.PIQP: 1e-9,
               QpBackend.DAQP: 1e-9}


class ExactMPC:
    """MPC by an exact QP solve each tick.

    problem   MpcProblem
    backend   QpBackend (or its name)
    eps       solver tolerance; default DEFAULT_EPS[backend]
    max_iter  iteration cap of the backend

    Status: SOLVED when the backend says solved; INFEASIBLE when it reports (primal or dual)
    infeasibility; ITERATION_LIMIT for anything else it returns a point for (iteration cap,
    "almost solved", "solved inaccurate"). A backend exception, or a non-finite answer, raises
    SolverError (with the backend's message).
    """

    def __init__(self, problem: MpcProblem, backend: QpBackend | str = QpBackend.CLARABEL, *,
                 eps: float | None = None, max_iter: int = 20000) -> None:
        if not isinstance(problem, MpcProblem):
            raise InvalidInputError(f"problem: expected MpcProblem, got {type(problem).__name__}")
        try:
            self.backend = QpBackend(backend)
        except ValueError:
            names = [b.value for b in QpBackend]
            raise InvalidInputError(f"backend: expected one of {names}, got {backend!r}") from None
        self.eps = DEFAULT_EPS[self.backend] if eps is None else float(eps)
        if not np.isfinite(self.eps) or self.eps <= 0:
            raise InvalidInputError(f"eps: must be a finite number > 0, got {eps!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
            raise InvalidInputError(f"max_iter: expected an integer >= 1, got {max_iter!r}")
        self.max_iter = int(max_iter)
        self.problem = problem
        self._impl = _BACKENDS[self.backend](self)
        self.last_tick_time = 0.0  # s, adapter + backend of the last solve (not to_qp)

    def reset(self) -> None:
        """Forget warm starts and solver state (the next solve sets up from scratch)."""
        self._impl = _BACKENDS[self.backend](self)

    def solve(self, x0, problem: MpcProblem | None = None) -> MpcSolution:
        """Solve the QP at state x0 (n,); ``problem`` swaps in new data of the same size."""
        if problem is not None:
            if not isinstance(problem, MpcProblem):
                kind = type(problem).__name__
                raise InvalidInputError(f"problem: expected MpcProblem, got {kind}")
            old = self.problem
            if (problem.T, problem.n, problem.m) != (old.T, old.n, old.m):
                raise InvalidInputError("problem: must keep T, n and m of the solver's problem")
            self.problem = problem
        x0 = as_array("x0", x0, (self.problem.n,))
        qp = self.problem.to_qp(x0)
        t_adapter = time.perf_counter()
        try:
            z, status, iters, r_dual, elapsed = self._impl.solve(qp)
        except GuidanceError:
            raise
        except Exception as exc:  # a backend's own error type: re-raised as ours
            raise SolverError(f"{self.backend.value}: {type(exc).__name__}: {exc}") from exc
        if z is None or not np.all(np.isfinite(z)):
            raise SolverError(f"{self.backend.value}: no solution (status {status.value})")
        self.last_tick_time = time.perf_counter() - t_adapter
        Az = qp.A @ z
        viol = np.maximum(Az - qp.u, 0.0) + np.maximum(qp.l - Az, 0.0)
        u, x = qp.split(z)
        return MpcSolution(u=u, x=x, status=status, iterations=int(iters),
                           residual_primal=float(np.linalg.norm(viol)),
                           residual_dual=float(r_dual), solve_time=elapsed)


# ---------------------------------------------------------------------------- backends
def _status(reported: str, solved: str) -> SolveStatus:
    """Map a backend's status text to SolveStatus (SOLVED, INFEASIBLE, else ITERATION_LIMIT)."""
    text = str(reported)
    if text == solved:
        return SolveStatus.SOLVED
    if "infeasible" in text.lower():
        return SolveStatus.INFEASIBLE
    return SolveStatus.ITERATION_LIMIT


def _same_pattern(a: sp.csc_matrix, b: sp.csc_matrix) -> bool:
    return (a.shape == b.shape and a.nnz == b.nnz and np.array_equal(a.indptr, b.indptr)
            and np.array_equal(a.indices, b.indices))


def _same_data(a: sp.csc_matrix, b: sp.csc_matrix) -> bool:
    return _same_pattern(a, b) and np.array_equal(a.data, b.data)


def _triu(P) -> sp.csc_matrix:
    M = sp.triu(sp.csc_matrix(P), format="csc")
    M.sort_indices()
    return M


class _Clarabel:
    """Rows split into a zero cone (l = u) and one nonnegative cone (finite u, then finite l)."""

    def __init__(self, owner: ExactMPC) -> None:
        self.owner, self.solver, self.key = owner, None, None

    def solve(self, qp):
        import clarabel

        form = clarabel_form(qp)
        P, A, b, key = form.P, form.A, form.b, form.key
        t0 = time.perf_counter()
        if (self.solver is not None and key == self.key and _same_pattern(P, self.P)
                and _same_pattern(A, self.A)):
            self.solver.update(P=P.data, q=qp.q, A=A.data, b=b)
        else:
            s = clarabel.DefaultSettings()
            s.verbose = False
            s.presolve_enable = False  # keep row structure fixed so update() stays allowed
            s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = self.owner.eps
            s.max_iter = min(self.owner.max_iter, 500)
            t0 = time.perf_counter()
            self.solver = clarabel.DefaultSolver(P, qp.q, A, b, form.cones(), s)
        self.P, self.A, self.key = P, A, key
        r = self.solver.solve()
        seconds = time.perf_counter() - t0
        status = _status(str(r.status), "Solved")
        return np.asarray(r.x), status, r.iterations, r.r_dual, seconds


class _Osqp:
    def __init__(self, owner: ExactMPC) -> None:
        self.owner, self.solver = owner, None

    def solve(self, qp):
        import osqp

        P, A = _triu(qp.P), sp.csc_matrix(qp.A)
        A.sort_indices()
        t0 = time.perf_counter()
        if self.solver is not None and _same_pattern(P, self.P) and _same_pattern(A, self.A):
            self.solver.update(q=qp.q, l=qp.l, u=qp.u, Px=P.data, Ax=A.data)
        else:
            self.solver = osqp.OSQP()
            eps = self.owner.eps
            self.solver.setup(P, qp.q, A, qp.l, qp.u, verbose=False, eps_abs=eps, eps_rel=eps,
                              polishing=False, warm_starting=True, max_iter=self.owner.max_iter)
        self.P, self.A = P, A
        r = self.solver.solve(raise_error=False)  # failures are statuses here
        seconds = time.perf_counter() - t0
        status = _status(r.info.status, "solved")
        return np.asarray(r.x), status, r.info.iter, r.info.dual_res, seconds


class _Piqp:
    """Equality rows as A z = b, the rest as h_l <= G z <= h_u (PIQP takes infinite bounds)."""

    def __init__(self, owner: ExactMPC) -> None:
        self.owner, self.solver = owner, None

    def solve(self, qp):
        import piqp

        eq = qp.l == qp.u
        A = sp.csr_matrix(qp.A)
        Aeq, G = sp.csc_matrix(A[eq]), sp.csc_matrix(A[~eq])
        P = _triu(qp.P)
        for M in (Aeq, G):
            M.sort_indices()
        data = dict(c=qp.q, b=qp.u[eq], h_l=qp.l[~eq], h_u=qp.u[~eq])
        t0 = time.perf_counter()
        if (self.solver is not None and np.array_equal(eq, self.eq) and _same_pattern(P, self.P)
                and _same_pattern(Aeq, self.Aeq) and _same_pattern(G, self.G)):
            self.solver.update(P=P, A=Aeq, G=G, **data)
        else:
            self.solver = piqp.SparseSolver()
            st = self.solver.settings
            st.verbose = False
            st.eps_abs = st.eps_rel = self.owner.eps
            st.max_iter = min(self.owner.max_iter, 500)
            self.solver.setup(P, A=Aeq, G=G, **data)
        self.P, self.Aeq, self.G, self.eq = P, Aeq, G, eq
        status = self.solver.solve()
        seconds = time.perf_counter() - t0
        info = self.solver.result.info
        status = _status(str(status), str(piqp.PIQP_SOLVED))
        return np.asarray(self.solver.result.x), status, info.iter, info.dual_res, seconds


class _Daqp:
    """Condensed: the equality rows (the dynamics) eliminate the states.

    With the variables split into v (inputs u_t and slacks) and s (states x_t), the equality
    rows read E_v v + E_s s = b with E_s square (block lower bidiagonal, unit diagonal), so
    z = M v + c, M = [I; -E_s^-1 E_v], c = [0; E_s^-1 b] (in z's order). The dense QP in v:
    1/2 v'(M'PM)v + (M'(Pc + q))'v,  l - Ac <= A M v <= u - Ac over the inequality rows.
    """

    def __init__(self, owner: ExactMPC) -> None:
        self.owner = owner
        self.cache = None
        self.v_prev = None
        self.model = None

    def _layout(self, qp):
        pr = self.owner.problem
        T, n, m = pr.T, pr.n, pr.m
        nz = qp.P.shape[0]
        stage = np.arange(T)[:, None] * (m + n)
        s_idx = (stage + m + np.arange(n)).ravel()
        v_idx = np.setdiff1d(np.arange(nz), s_idx)
        return s_idx, v_idx

    def solve(self, qp):
        import daqp

        eq = qp.l == qp.u
        A = sp.csc_matrix(qp.A)
        if self.cache is None or not _same_data(A, self.cache["A"]) or \
                not np.array_equal(eq, self.cache["eq"]):
            s_idx, v_idx = self._layout(qp)
            Ar = A.tocsr()
            E = Ar[eq].tocsc()
            Es, Ev = E[:, s_idx].tocsc(), E[:, v_idx].toarray()
            if Es.shape[0] != Es.shape[1]:
                raise SolverError("daqp: the equality rows do not determine the states")
            lu = splu(Es)
            M = np.zeros((qp.P.shape[0], len(v_idx)))
            M[v_idx] = np.eye(len(v_idx))
            M[s_idx] = -lu.solve(Ev)
            A_in = Ar[~eq]
            self.cache = {"A": A, "eq": eq, "lu": lu, "M": M, "s_idx": s_idx, "A_in": A_in,
                          "AinM": A_in @ M, "P": None, "H": None}
            self.model = None
        C = self.cache
        P = sp.csc_matrix(qp.P)
        new_H = C["P"] is None or not _same_data(P, C["P"])
        if new_H:
            H = C["M"].T @ (P @ C["M"])
            C["P"], C["H"] = P, 0.5 * (H + H.T)
        c = np.zeros(qp.P.shape[0])
        c[C["s_idx"]] = C["lu"].solve(qp.u[eq])
        f = C["M"].T @ (P @ c + qp.q)
        Ac = C["A_in"] @ c
        bu = np.minimum(qp.u[~eq] - Ac, BIG)
        bl = np.maximum(qp.l[~eq] - Ac, -BIG)
        H, AinM, M = C["H"], C["AinM"], C["M"]
        t0 = time.perf_counter()
        if self.model is None or new_H:
            # A fresh workspace, seeded with the previous solution's active set.
            self.model = daqp.Model()
            self.model.setup(H, f, AinM, bu, bl, np.zeros(len(bu), dtype=np.int32),
                             primal_start=self.v_prev)
            self.model.settings = {"primal_tol": self.owner.eps,
                                   "iter_limit": self.owner.max_iter}
        else:
            # Same H and A: new f and bounds; the workspace keeps its working set (warm start).
            self.model.update(f=f, bupper=bu, blower=bl)
        v, _, flag, info = self.model.solve()
        seconds = time.perf_counter() - t0
        v = np.asarray(v)
        self.v_prev = v
        # DAQP exit flags: 1 optimal, 2 soft optimal, -1 infeasible, -2 cycling, -3 unbounded,
        # -4 iteration limit.
        status = {1: SolveStatus.SOLVED, 2: SolveStatus.SOLVED, -1: SolveStatus.INFEASIBLE,
                  -4: SolveStatus.ITERATION_LIMIT}.get(int(flag), SolveStatus.FAILED)
        return M @ v + c, status, info["iterations"], np.nan, seconds


_BACKENDS = {QpBackend.CLARABEL: _Clarabel, QpBackend.OSQP: _Osqp, QpBackend.PIQP: _Piqp,
             QpBackend.DAQP: _Daqp}
