"""FastMPC: Wang & Boyd's fixed-kappa, fixed-budget barrier method (thesis 2.23-2.33, 2.39-2.54).

Symbols (thesis -> code)
    kappa (2.23)          ``kappa``: barrier weight (fixed real-time setting)
    r_d, r_p (2.30-2.31)  dual / primal residuals; r~_d (2.54) with the soft term
    Phi, Phi~ (2.33/2.53) stage blocks ``Phi[t]`` (kernels)
    d, d~, d^ (2.29, 2.48, 2.51)  barrier and soft-penalty weights
    alpha, beta           line search constants (Boyd & Vandenberghe 9.2 / Wang & Boyd 2010)

Departures from the thesis
    - The Newton step uses a Riccati recursion over the stage blocks instead of the block
      Cholesky of Y = C Phi^-1 C' (same KKT solution, fewer flops; see ``kernels``).
    - The soft penalty is soft_weight * theta (2.39); its Hessian is soft_weight * rho *
      P~' diag(d^) P~ of (2.50)-(2.51), the true Hessian, not (4.8)'s rho P~' diag(d~)^2 P~.
    - The line search of (2.33) is written out: shrink by beta until strictly feasible, then by
      beta until ||r(z + s dz, nu + s dnu)|| <= (1 - alpha s) ||r||.
    - On a cold start (first solve, after ``reset`` or after a failure) kappa is continued down
      in decades from ``cold_kappa`` to ``kappa`` with ``cold_iterations`` Newton steps each,
      then ``iterations`` steps at ``kappa``: from a poor point a small kappa crawls.
    - An initial iterate outside P z < h is pulled inside (``start``); stage-0 rows without a
      u part are constants and dropped (``problem``).
    - Restoration step (not in the thesis or in Wang & Boyd): when the start misses the
      dynamics (||r_p|| > feas_tol: a pulled-in padded stage, a new x_0 off the plan), the first
      step solves (2.52) with r~_d left out, i.e. the Phi~-weighted least change that restores
      C z = b, and goes 99 % of the way to the nearest wall (fraction to the boundary) instead of
      the beta line search. The plain infeasible-start step is pulled back by the dynamics
      correction straight into the walls near which a small-kappa plan lives and crawls (steps
      of 1-5 %, r_p stuck for tens of iterations on the example problems); this step lets the
      next Newton steps start (nearly) feasible, where full steps are the rule.
    - Optional ``warm_decades``: a short kappa continuation inside the same budget on warm
      solves (off by default, so kappa stays fixed as in the thesis).
    - Restart on a poor warm start (not in the thesis, which continues kappa only on the first
      solve). After a large change (a reference jump, a disturbance, new constraints) the
      shifted plan lies against the walls of the old optimum, and at a fixed small kappa the
      iterates crawl: steps of 1-6 % for ten or more ticks, plans off the dynamics (unusable),
      u_0 off the exact MPC's by up to 5 (benchmark, seed 0). Continuing kappa from the shifted
      plan does not help (its slacks are ~kappa / lambda small, and a barrier Newton step about
      doubles a slack at best). So a warm solve whose initial ||r|| exceeds ``restart_ratio``
      times the previous warm solve's, and ``restart_floor`` times the last cold solve's, is
      treated like a reset: cold start, then kappa in decades from ``cold_kappa`` with
      ``restart_iterations`` steps a level and one step at kappa (16 steps at the defaults
      against 30 for the first solve), a larger budget for that solve only. A warm solve that
      ends off the dynamics (||r_p|| > feas_tol, no row relaxed: the crawl was not foreseen)
      is redone the same way at once, so that tick still gets a usable plan (5 + 16 steps);
      the solve after an unusable one restarts too, so that a plant state outside the hard
      rows recovers. The first warm solve after a cold one has no previous value and never
      restarts. Measured on the benchmark's loops (seeds 0-3, T = 10-50, 100 ticks): the
      initial residual grows at most 3.2x from one tick to the next in steady flight, and 15x
      or more at a jump (seed 5: 5.5-6.5x at the jump, up to 6x in its approach at T = 10).

Failures: bad x0 raises InvalidInputError; a failed factorisation returns status FAILED with the
warm start (the previous plan shifted) as the plan and drops the warm start.
"""

from __future__ import annotations

from dataclasses import dataclass
from time import perf_counter

import numpy as np

from guidance.errors import InvalidInputError
from guidance.fmpc import layout
from guidance.fmpc.kernels import CODE_CONVERGED, CODE_FAILED, CODE_POOR_START
from guidance.fmpc.newton import newton_solve
from guidance.fmpc.problem import MpcProblem
from guidance.fmpc.solution import MpcSolution, SolveStatus
from guidance.fmpc.start import cold_start, pull_inside, shift_plan
from guidance.validate import as_array, positive

_DYNAMICS = ("A", "B", "w")
_COST = ("Q", "R", "Qf")
_REFS = ("x_ref", "u_ref", "q", "r")
_HARD = ("Fx", "Fu", "f", "Ff", "ff")
_SOFT = ("Fx_soft", "Fu_soft", "f_soft", "Ff_soft", "ff_soft")


@dataclass(frozen=True)
class FastMpcSettings:
    kappa: float
    iterations: int
    tol: float
    feas_tol: float
    alpha: float
    beta: float
    cold_kappa: float
    cold_iterations: int
    warm_decades: int
    interior_margin: float
    sweeps: int
    restart: bool
    restart_ratio: float
    restart_floor: float
    restart_iterations: int


def _ratio(name: str, value) -> float:
    """A ratio > 1 (inf allowed)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name}: expected a number, got {value!r}") from exc
    if not v > 1.0:
        raise InvalidInputError(f"{name}: expected a number > 1 (inf: never), got {value!r}")
    return v


class FastMPC:
    """The fast MPC solver of one problem shape (n, m, T); data may change every ``solve``.

    kappa            barrier weight (2.23), in cost units
    iterations       Newton steps per warm-started solve
    tol              stop early when ||[r~_d, r_p]|| <= tol
    feas_tol         ||r_p|| above this at the end means the plan misses the dynamics (INFEASIBLE)
    alpha, beta      line search: sufficient decrease and shrink factor
    cold_kappa       first kappa of the cold-start continuation (decades down to ``kappa``)
    cold_iterations  Newton steps per continuation level
    warm_decades     d > 0: warm solves take one step at each of kappa 10^d .. kappa 10 before
                     the rest of the budget at kappa (same budget; walls are felt from farther,
                     which helps after large reference jumps); 0 (default): kappa fixed
    interior_margin  distance inside a violated hard row where the initial iterate is put
    sweeps           cyclic projection sweeps per stage for that
    restart          False: warm solves never restart (the thesis's method; for comparison)
    restart_ratio    a warm start whose ||r|| exceeds this times the previous warm solve's
                     (and ``restart_floor`` times the last cold solve's) is poor: the solve
                     restarts cold with the short continuation (module docstring); inf: never
    restart_iterations  Newton steps per kappa level above kappa in that restart (1 at kappa)
    """

    def __init__(self, problem: MpcProblem, kappa: float = 1e-3, iterations: int = 5, *,
                 tol: float = 1e-9, feas_tol: float = 1e-6, alpha: float = 0.01,
                 beta: float = 0.5, cold_kappa: float = 100.0, cold_iterations: int = 5,
                 warm_decades: int = 0, interior_margin: float = 1e-3, sweeps: int = 50,
                 restart: bool = True, restart_ratio: float = 4.0, restart_floor: float = 1e-2,
                 restart_iterations: int = 3) -> None:
        if not isinstance(problem, MpcProblem):
            raise InvalidInputError(
                f"problem: expected an MpcProblem, got {type(problem).__name__}")
        for name, value in (("iterations", iterations), ("cold_iterations", cold_iterations),
                            ("sweeps", sweeps), ("warm_decades", warm_decades),
                            ("restart_iterations", restart_iterations)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise InvalidInputError(f"{name}: expected an integer >= 0, got {value!r}")
        if not 0.0 < alpha < 0.5:
            raise InvalidInputError(f"alpha: expected 0 < alpha < 0.5, got {alpha!r}")
        if not 0.0 < beta < 1.0:
            raise InvalidInputError(f"beta: expected 0 < beta < 1, got {beta!r}")
        self.settings = FastMpcSettings(
            kappa=positive("kappa", kappa), iterations=int(iterations), tol=positive("tol", tol),
            feas_tol=positive("feas_tol", feas_tol), alpha=float(alpha), beta=float(beta),
            cold_kappa=positive("cold_kappa", cold_kappa), cold_iterations=int(cold_iterations),
            warm_decades=int(warm_decades),
            interior_margin=positive("interior_margin", interior_margin), sweeps=int(sweeps),
            restart=bool(restart), restart_ratio=_ratio("restart_ratio", restart_ratio),
            restart_floor=positive("restart_floor", restart_floor),
            restart_iterations=int(restart_iterations))
        if warm_decades and warm_decades >= iterations:
            raise InvalidInputError(
                f"warm_decades: expected < iterations = {iterations}, got {warm_decades}")
        s = self.settings
        # Warm solves: one step at each of kappa 10^d, ..., kappa 10, the rest at kappa.
        warm = [s.kappa * 10.0**d for d in range(warm_decades, 0, -1)] + [s.kappa]
        self._warm_schedule = (np.array(warm),
                               np.array([1] * warm_decades + [s.iterations - warm_decades],
                                        dtype=np.int64))
        levels = []
        k = s.cold_kappa
        while k > s.kappa * (1.0 + 1e-9):
            levels.append(k)
            k /= 10.0
        self._cold_schedule = (np.array(levels + [s.kappa]),
                               np.array([s.cold_iterations] * len(levels) + [s.iterations],
                                        dtype=np.int64))
        # Restart after a poor warm start: restart_iterations steps at each decade from
        # cold_kappa down to kappa 10, then one at kappa (the next warm solves continue there).
        self._restart_schedule = (self._cold_schedule[0].copy(),
                                  np.array([s.restart_iterations] * len(levels) + [1],
                                           dtype=np.int64))
        self.problem: MpcProblem | None = None
        self._load(problem)
        self._warm = False
        self._restart = False  # the previous solve was unusable: restart the next one
        self._norm_warm = np.inf  # ||r|| at the previous warm solve's start
        self._norm_cold = 0.0  # ||r|| at the last cold solve's start
        # Load the warm-start kernel now (numba's cache loads lazily: a few ms on first call).
        Gi, Gj, Gv = self._G
        shift_plan(self._Y.copy(), self._nu.copy(), Gi, Gj, Gv, self._w, np.zeros(problem.n))

    # ------------------------------------------------------------------ data
    def _changed(self, problem: MpcProblem, names: tuple[str, ...]) -> bool:
        old = self.problem
        return old is None or any(getattr(problem, k) is not getattr(old, k) for k in names)

    def _load(self, problem: MpcProblem) -> None:
        """Rebuild the kernel arrays whose source fields changed (identity of the arrays)."""
        old = self.problem
        if old is not None and (problem.n, problem.m, problem.T) != (old.n, old.m, old.T):
            raise InvalidInputError(
                f"problem: expected the dimensions (n, m, T) = {(old.n, old.m, old.T)} of this "
                f"solver, got {(problem.n, problem.m, problem.T)}")
        n, m, T = problem.n, problem.m, problem.T
        if self._changed(problem, _DYNAMICS):
            self._G = layout.dynamics_triplets(problem)
            self._Gd = np.hstack([problem.A, problem.B])
            self._w = np.ascontiguousarray(problem.w)
        if self._changed(problem, _COST):
            self._Hc = layout.cost_hessian(problem)
            self._H_rows = layout.sparse_rows(self._Hc)
        if self._changed(problem, _COST + _REFS):
            self._gc = layout.cost_gradient(problem, self._Hc)
        if self._changed(problem, _HARD):
            self._hard = layout.stage_rows(problem, soft=False)
            self._h_work = self._hard.h.copy()
        if self._changed(problem, _SOFT):
            self._soft = layout.stage_rows(problem, soft=True)
        self._weight = problem.soft_weight
        self._rho = problem.soft_rho
        self.problem = problem
        nz = n + m
        L, Ls = self._hard.h.shape[1], self._soft.h.shape[1]
        if old is None:
            self._Y = np.zeros((T + 1, nz))
            self._nu = np.zeros((T, n))
            self._stats = np.zeros(5)
        if old is None or getattr(self, "_ws_rows", None) != (L, Ls):
            self._ws_rows = (L, Ls)
            self._ws = (
                np.zeros((T + 1, nz)), np.zeros((T, n)),  # rd, rp
                np.zeros((T + 1, nz)), np.zeros((T, n)),  # rd_lin, rp_lin
                np.zeros((T + 1, nz)), np.zeros((T, n)),  # drd, drp
                np.zeros((T + 1, L)), np.zeros((T + 1, L)),  # s, ds
                np.zeros((T + 1, Ls)), np.zeros((T + 1, Ls)),  # ss, dss
                np.zeros((T + 1, nz, nz)),  # Phi
                np.zeros((T + 1, n, n)), np.zeros((T + 1, n)),  # Ps, ps
                np.zeros((T, m, n)), np.zeros((T, m)),  # Ks, ks
                np.zeros((nz, nz)), np.zeros((n, nz)), np.zeros((m, m)),  # Qw, Mw, Lw
                np.zeros(nz), np.zeros(n),  # qv, a
                np.zeros((T + 1, nz)), np.zeros((T, n)),  # dY, dnu
            )

    # ------------------------------------------------------------------ solving
    def reset(self) -> None:
        """Drop the warm start: the next solve starts cold (with kappa continuation)."""
        self._warm = False
        self._restart = False

    def _newton(self, Y, nu, h, kappas, budgets, start_limit) -> None:
        """One run of ``newton_solve`` on the loaded data; the outcome is in ``self._stats``."""
        s, hard, soft = self.settings, self._hard, self._soft
        Gi, Gj, Gv = self._G
        newton_solve(Y, nu, self._Hc, *self._H_rows, self._gc, self._Gd, Gi, Gj, Gv, self._w,
                     hard.idx, hard.val, hard.nnz, h, soft.idx, soft.val, soft.nnz, soft.h,
                     self._weight, self._rho, kappas, budgets, s.tol, s.feas_tol, s.alpha, s.beta,
                     self._ws, self._stats, start_limit)

    def warm_start(self, x0) -> tuple[np.ndarray, np.ndarray] | None:
        """The (u, x) the next solve from x0 would start from before the pull inside, or None.

        None after ``reset``, before the first solve and after a FAILED or unusable solve (the
        next solve starts cold).
        """
        if not self._warm or self._restart:
            return None
        x0 = self._check_x0(x0)
        Y, nu = self._Y.copy(), self._nu.copy()
        Gi, Gj, Gv = self._G
        shift_plan(Y, nu, Gi, Gj, Gv, self._w, x0)
        n, T = self.problem.n, self.problem.T
        return Y[:T, n:].copy(), Y[1:, :n].copy()

    def _check_x0(self, x0) -> np.ndarray:
        n = self.problem.n
        if isinstance(x0, np.ndarray) and x0.dtype == np.float64 and x0.shape == (n,):
            if not np.isfinite(x0).all():
                raise InvalidInputError("x0: contains NaN or infinite values")
            return x0
        return as_array("x0", x0, (n,))

    def solve(self, x0, problem: MpcProblem | None = None) -> MpcSolution:
        """Plan from state x0 (n,); ``problem`` swaps in new data of the same dimensions."""
        t_start = perf_counter()
        x0 = self._check_x0(x0)
        if problem is not None and problem is not self.problem:
            if not isinstance(problem, MpcProblem):
                raise InvalidInputError(
                f"problem: expected an MpcProblem, got {type(problem).__name__}")
            self._load(problem)
        p, s = self.problem, self.settings
        Y, nu = self._Y, self._nu
        Gi, Gj, Gv = self._G
        hard, h, stats = self._hard, self._h_work, self._stats
        start_limit = np.inf
        warm = self._warm and not self._restart
        restarted = self._warm and self._restart
        if warm:
            shift_plan(Y, nu, Gi, Gj, Gv, self._w, x0)
            kappas, budgets = self._warm_schedule
            if s.restart:
                start_limit = max(s.restart_ratio * self._norm_warm,
                                  s.restart_floor * self._norm_cold)
        else:
            cold_start(Y, nu, x0, p.u_ref)
            kappas, budgets = self._restart_schedule if restarted else self._cold_schedule
        Y_start = Y.copy()
        h[:] = hard.h
        relaxed = pull_inside(Y, hard.idx, hard.val, hard.nnz, h, p.n, s.interior_margin, s.sweeps)
        self._newton(Y, nu, h, kappas, budgets, start_limit)
        crawled = s.restart and warm and relaxed == 0 and int(stats[0]) != CODE_FAILED and \
            not stats[3] <= s.feas_tol
        spent = 0  # Newton steps of a warm solve that is redone
        if int(stats[0]) == CODE_POOR_START or crawled:
            warm, restarted, spent = False, True, int(stats[1])
            # A poor warm start (module docstring): restart cold with the short continuation.
            cold_start(Y, nu, x0, p.u_ref)
            Y_start = Y.copy()
            kappas, budgets = self._restart_schedule
            h[:] = hard.h
            relaxed = pull_inside(Y, hard.idx, hard.val, hard.nnz, h, p.n, s.interior_margin,
                                  s.sweeps)
            self._newton(Y, nu, h, kappas, budgets, np.inf)
        if warm:
            self._norm_warm = float(stats[4])
        else:
            self._norm_cold = float(stats[4])
            self._norm_warm = np.inf
        code = int(stats[0])
        n, T = p.n, p.T
        if code == CODE_FAILED:
            Y[:] = Y_start
            self._warm = False
            status = SolveStatus.FAILED
        else:
            self._warm = True
            if relaxed > 0 or not stats[3] <= s.feas_tol:
                status = SolveStatus.INFEASIBLE
            elif code == CODE_CONVERGED:
                status = SolveStatus.SOLVED
            else:
                status = SolveStatus.ITERATION_LIMIT
        self._restart = s.restart and not status.usable
        return MpcSolution(
            u=Y[:T, n:].copy(), x=Y[1:, :n].copy(), status=status, iterations=spent + int(stats[1]),
            residual_primal=float(stats[3]), residual_dual=float(stats[2]),
            solve_time=perf_counter() - t_start, n_relaxed=int(relaxed), kappa=float(kappas[-1]),
            restarted=restarted)
