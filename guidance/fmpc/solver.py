"""FastMPC: Wang & Boyd's fixed-kappa, fixed-budget barrier problem (thesis 2.23-2.33, 2.39-2.54).

Symbols (thesis -> code)
    kappa (2.23)          ``kappa``: barrier weight (fixed real-time setting)
    r_d, r_p (2.30-2.31)  dual / primal residuals; r~_d (2.54) with the soft term
    Phi, Phi~ (2.33/2.53) stage blocks ``Phi[t]`` (kernels)
    d, d~, d^ (2.29, 2.48, 2.51)  barrier and soft-penalty weights
    alpha, beta           line search constants (Boyd & Vandenberghe 9.2 / Wang & Boyd 2010)

Departures from the thesis (one line of why each; measurements in docs/decisions.md)
    - The Newton step is primal-dual by default (``primal_dual``): slack variables and
      multipliers of the hard rows, so a start may cross a wall and the padded tail of a
      shifted plan no longer traps the solve; it converges to the barrier's point at kappa.
      The thesis's barrier step (``newton``) stays as ``primal_dual=False`` and as the
      fallback when the primal-dual solve finds no usable plan (an infeasible problem).
    - Riccati recursion instead of the block Cholesky of Y = C Phi^-1 C': the same KKT
      solution with fewer flops (``kernels``).
    - The soft term's Hessian is the true one, soft_weight rho P~' diag(d^) P~ of
      (2.50)-(2.51), not (4.8)'s rho P~' diag(d~)^2 P~.
    - Barrier step: the line search of (2.33) is written out (shrink by beta until strictly
      feasible, then until ||r(z + s dz, nu + s dnu)|| <= (1 - alpha s) ||r||); a start
      outside P z < h is pulled inside (``start``); a restoration step when the start misses
      the dynamics (the plain infeasible-start step is pulled into the walls and crawls).
    - Stage-0 rows without a u part are constants and dropped (``problem``); a stage-0 row no
      u_0 can meet is relaxed for the solve and reported (``start.pull_inside``).
    - Cold starts continue kappa down in decades from ``cold_kappa``: from a poor point a
      small kappa crawls.
    - Optional ``warm_decades``: a short kappa continuation inside a warm budget (off).
    - Restart on a poor warm start: a warm solve whose initial ||r|| exceeds ``restart_ratio``
      times the previous warm solve's (and ``restart_floor`` times the last cold solve's) is
      redone cold with ``restart_iterations`` steps a decade (a reference jump: 5 steps from
      the old plan leave the closed loop up to 1.4e-2 off the exact MPC). A warm solve that
      cannot be used (off the dynamics or the hard rows, or failed) is redone cold in the
      same tick, and the solve after an unusable one restarts too. With ``corrector`` (the
      default) a restart takes Mehrotra predictor-corrector steps from slacks of at least
      ``restart_slack`` and multipliers restart_mu / sv: after a poor warm start from the
      shifted plan itself, in the warm solve's own call (``newton.solve_from``),
      ``restart_budget`` steps (its plan meets the dynamics and the rows, so a short restart
      is usable; the next ticks finish it), continued to ``tick_budget`` when its residual is
      still above ``restart_tol``; a warm plan off the dynamics is
      first continued to ``tick_budget`` steps, a cold restart gets ``tick_budget``.

Failures: bad x0 raises InvalidInputError; a failed factorisation (warm and cold) returns status
FAILED with the warm start (the previous plan shifted) as the plan and drops the warm start.
"""

from __future__ import annotations

import math
import operator
from time import perf_counter

import numpy as np

from common.structs import build, carry
from guidance.errors import InvalidInputError
from guidance.fmpc import layout
from guidance.fmpc.kernels import CODE_CONVERGED, CODE_FAILED, CODE_POOR_START
from guidance.fmpc.layout import NewtonData, NewtonOutcome, NewtonSettings, Schedule, Statics
from guidance.fmpc.newton import START_COLD, START_CONTINUE, START_WARM, solve_from
from guidance.fmpc.problem import MpcProblem
from guidance.fmpc.settings import FastMpcSettings
from guidance.fmpc.solution import MpcSolution, SolveStatus
from guidance.fmpc.start import shift_plan
from guidance.validate import as_array

_DYNAMICS = ("A", "B", "w")
_COST = ("Q", "R", "Qf")
_REFS = ("x_ref", "u_ref", "q", "r")
_HARD = ("Fx", "Fu", "f", "Ff", "ff")
_SOFT = ("Fx_soft", "Fu_soft", "f_soft", "Ff_soft", "ff_soft")
_GROUPS = ("cost", "dyn", "hard", "soft")
# Every field the kernel structures read but the references: a problem that shares them all
# with the loaded one is taken as it is (a per-tick ``replace`` of other fields: 2.1 us here
# instead of 6.6), its references, if new, refolded in place (the stack's and the benchmark's
# tick: about 30 us a tick when the cost and the data structures were rebuilt).
_FIXED = operator.attrgetter(*_DYNAMICS, *_COST, *_HARD, *_SOFT, "soft_weight", "soft_rho",
                             "n", "m", "T")
_REFS_OF = operator.attrgetter(*_REFS)


class FastMPC:
    """The fast MPC solver of one problem shape (n, m, T); data may change every ``solve``.

    ``FastMPC(problem, settings)`` with a ``FastMpcSettings``; keywords (``FastMPC(problem,
    kappa=1e-4)``) are a shorthand for ``settings.replace(...)`` (the defaults when no settings
    are given).
    """

    def __init__(self, problem: MpcProblem, settings: FastMpcSettings | None = None,
                 **changes) -> None:
        if not isinstance(problem, MpcProblem):
            raise InvalidInputError(
                f"problem: expected an MpcProblem, got {type(problem).__name__}")
        if settings is None:
            settings = FastMpcSettings()
        elif not isinstance(settings, FastMpcSettings):
            raise InvalidInputError(
                f"settings: expected a FastMpcSettings, got {type(settings).__name__}")
        self.settings = s = settings.replace(**changes) if changes else settings
        self._newton_settings = build(NewtonSettings, {
            "tol": s.tol, "feas_tol": s.feas_tol, "alpha": s.alpha, "beta": s.beta,
            "primal_dual": s.primal_dual, "dual_floor": s.dual_floor,
            "slack_floor": s.slack_floor, "corrector": False})  # the restarts' box: True
        d = s.warm_decades
        # Warm solves: one step at each of kappa 10^d, ..., kappa 10, the rest at kappa.
        self._warm_schedule = _schedule([s.kappa * 10.0**k for k in range(d, 0, -1)] + [s.kappa],
                                        [1] * d + [s.iterations - d])
        levels = []
        k = s.cold_kappa
        while k > s.kappa * (1.0 + 1e-9):
            levels.append(k)
            k /= 10.0
        self._cold_schedule = _schedule(levels + [s.kappa],
                                        [s.cold_iterations] * len(levels) + [s.iterations])
        # Restart after a poor warm start: restart_iterations steps at each decade from
        # cold_kappa down to kappa 10, then the warm budget at kappa (primal-dual; 15 steps at
        # the defaults reach the long solve's cost within 5e-7 from a cold start, where one
        # step at kappa left 4.9e-5 and 1.6e-2 on seed 4, T = 20) or one step (barrier).
        final = s.iterations if s.primal_dual else 1
        self._restart_schedule = _schedule(levels + [s.kappa],
                                           [s.restart_iterations] * len(levels) + [final])
        # With the corrector: one step at restart_mu, the rest of the budget at kappa.
        self._corrector = s.corrector and s.primal_dual
        if self._corrector:
            self._jump_schedule = _schedule([s.restart_mu, s.kappa],
                                            [1, max(s.restart_budget - 1, 0)])
            self._cold_restart = _schedule([s.restart_mu, s.kappa],
                                           [1, max(s.tick_budget - 1, 0)])
        else:
            self._jump_schedule = self._cold_restart = self._restart_schedule
        self.problem: MpcProblem | None = None
        self._load(problem)
        self._warm = False
        self._restart = False  # the previous solve was unusable: restart the next one
        self._norm_warm = np.inf  # ||r|| at the previous warm solve's start
        self._norm_cold = 0.0  # ||r|| at the last cold solve's start

    # ------------------------------------------------------------------ data
    def _changed(self, problem: MpcProblem, names: tuple[str, ...]) -> bool:
        old = self.problem
        return old is None or any(getattr(problem, k) is not getattr(old, k) for k in names)

    def _load(self, problem: MpcProblem) -> None:
        """Rebuild the kernel structures whose source fields changed (identity of the arrays)."""
        old = self.problem
        fixed = _FIXED(problem)
        if old is not None and not any(map(operator.is_not, fixed, self._fixed)):
            if any(map(operator.is_not, _REFS_OF(problem), _REFS_OF(old))):
                layout.refresh_references(self._cost, problem)
            self.problem = problem
            return
        if old is not None and (problem.n, problem.m, problem.T) != (old.n, old.m, old.T):
            raise InvalidInputError(
                f"problem: expected the dimensions (n, m, T) = {(old.n, old.m, old.T)} of this "
                f"solver, got {(problem.n, problem.m, problem.T)}")
        n, m, T = problem.n, problem.m, problem.T
        if self._changed(problem, _DYNAMICS):
            self._dyn = layout.dynamics(problem)
        if self._changed(problem, _COST):
            self._cost = layout.cost_rows(problem, layout.cost_hessian(problem))
        elif self._changed(problem, _REFS):
            c = self._cost
            self._cost = layout.cost_rows(problem, c.Hc, (c.idx, c.val, c.nnz))
        if self._changed(problem, _HARD):
            self._hard = layout.stage_rows(problem, soft=False)
        if self._changed(problem, _SOFT):
            self._soft = layout.stage_rows(problem, soft=True)
        fields = {"cost": self._cost, "dyn": self._dyn, "hard": self._hard, "soft": self._soft,
                  "weight": problem.soft_weight, "rho": problem.soft_rho}
        d = getattr(self, "_data", None)
        if d is None or any(getattr(d, k) is not v for k, v in fields.items() if k in _GROUPS) \
                or (d.weight, d.rho) != (fields["weight"], fields["rho"]):
            self._data = NewtonData(**fields)  # its groups are built and checked already
            self._data_plain = layout.plain_data(self._data)
        self.problem, self._fixed = problem, fixed
        L, Ls = self._hard.h.shape[1], self._soft.h.shape[1]
        if old is None:
            self._Y = np.zeros((T + 1, n + m))
            self._nu = np.zeros((T, n))
        if old is None or (self._ws.s.shape[1], self._ws.ss.shape[1]) != (L, Ls):
            s = self.settings
            self._ws = layout.workspace(n, m, T, L, Ls)
            jump_settings = self._newton_settings._replace(corrector=True,
                                                           slack_floor=s.restart_slack)
            # A poor warm start restarts in its own call (``newton.solve_from``): the jump
            # tick pays one call, one start and one first residual less (docs/decisions.md).
            statics = build(Statics, {"settings": self._newton_settings,
                                      "margin": s.interior_margin, "sweeps": s.sweeps,
                                      "ws": self._ws, "jump_settings": jump_settings,
                                      "jump": self._jump_schedule if self._corrector
                                      else _schedule([], [])})
            self._statics_box = carry(statics)
            self._jump_box = carry(statics._replace(settings=jump_settings)) \
                if self._corrector else self._statics_box
            barrier = statics._replace(settings=self._newton_settings._replace(primal_dual=False))
            self._barrier_box = carry(barrier) if s.primal_dual else self._statics_box

    # ------------------------------------------------------------------ solving
    def reset(self) -> None:
        """Drop the warm start: the next solve starts cold (with kappa continuation)."""
        self._warm = False
        self._restart = False

    def _newton(self, x0, warm: int, schedule: Schedule, start_limit: float,
                box=None) -> tuple[int, NewtonOutcome, bool]:
        """One ``newton.solve_from`` on the loaded data: (rows relaxed, the outcome, restarted
        at a jump); ``box``: the statics to solve with (default the settings'; the barrier's,
        the restart's)."""
        box = self._statics_box if box is None else box
        return solve_from(self._Y, self._nu, x0, warm, self._data_plain, box,
                          schedule.kappas, schedule.budgets, start_limit)

    def _usable(self, relaxed: int, out: NewtonOutcome) -> bool:
        return out.code != CODE_FAILED and relaxed == 0 and \
            out.residual_primal <= self.settings.feas_tol

    def _continue(self, x0, relaxed: int, out: NewtonOutcome) -> tuple[int, NewtonOutcome, bool]:
        """A primal-dual solve whose plan misses the dynamics or the rows after its budget (a
        warm solve, a short restart) continues from where it is to ``tick_budget`` steps in
        the tick (with the corrector; else, or after a failure, it is left as it is); returns
        (rows relaxed, the outcome with every step counted, still unusable)."""
        more = self.settings.tick_budget - out.iterations
        if not self._corrector or out.code == CODE_FAILED or more <= 0:
            return relaxed, out, not self._usable(relaxed, out)
        relaxed, nxt, _ = self._newton(x0, START_CONTINUE, _schedule([self.settings.kappa], [more]),
                                    np.inf)
        nxt = nxt._replace(iterations=out.iterations + nxt.iterations,
                           residual_start=out.residual_start)
        return relaxed, nxt, not self._usable(relaxed, nxt)

    def warm_start(self, x0) -> tuple[np.ndarray, np.ndarray] | None:
        """The (u, x) the next solve from x0 would start from before the pull inside, or None.

        None after ``reset``, before the first solve and after a FAILED or unusable solve (the
        next solve starts cold).
        """
        if not self._warm or self._restart:
            return None
        x0 = self._check_x0(x0)
        Y, nu = self._Y.copy(), self._nu.copy()
        shift_plan(Y, nu, self._dyn, x0)
        n, T = self.problem.n, self.problem.T
        return Y[:T, n:].copy(), Y[1:, :n].copy()

    def set_plan(self, u, x) -> None:
        """Take (u (T, m), x (T, n)) as the previous plan: the next solve shifts it and starts
        warm from it, as from its own (any finite plan; one it cannot use is redone cold)."""
        p = self.problem
        u = as_array("u", u, (p.T, p.m))
        x = as_array("x", x, (p.T, p.n))
        self._Y[:p.T, p.n:] = u
        self._Y[1:, :p.n] = x
        self._nu[:] = 0.0
        self._ws.lam[:] = 0.0  # seeded at kappa / s by the next solve
        self._warm, self._restart = True, False
        self._norm_warm = np.inf

    def _check_x0(self, x0) -> np.ndarray:
        n = self.problem.n
        if isinstance(x0, np.ndarray) and x0.dtype == np.float64 and x0.shape == (n,):
            # x0 x0 is finite unless an entry is not (or it overflows: then the full test)
            if not math.isfinite(x0 @ x0) and not np.isfinite(x0).all():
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
        start_limit = np.inf
        warm = self._warm and not self._restart
        restarted = self._warm and self._restart
        if warm:
            schedule = self._warm_schedule
            if s.restart:
                start_limit = max(s.restart_ratio * self._norm_warm,
                                  s.restart_floor * self._norm_cold)
        else:
            schedule = self._cold_restart if restarted else self._cold_schedule
        relaxed, out, jumped = self._newton(x0, START_WARM if warm else START_COLD, schedule,
                                            start_limit, self._jump_box if restarted else None)
        spent = 0  # Newton steps of a warm solve that is redone
        if jumped:
            # A jump (the corrector's): restarted in that call from the shifted plan (it meets
            # the dynamics and the rows) with multipliers anew; continued to tick_budget when
            # unusable or still far from its fixed point.
            warm, restarted, schedule = False, True, self._jump_schedule
            if not self._usable(relaxed, out) or not out.residual_dual <= s.restart_tol:
                relaxed, out, _ = self._continue(x0, relaxed, out)
        # A warm solve that cannot be used (off the dynamics or the hard rows, or a failed
        # factorisation) is redone cold in the same tick (the barrier's only when no row was
        # relaxed: its relaxed rows are stage-0 rows that a cold start cannot meet either).
        unusable = warm and s.restart and (out.code == CODE_FAILED or (
            (relaxed == 0 or s.primal_dual) and not out.residual_primal <= s.feas_tol)
            or (s.primal_dual and relaxed > 0))
        if unusable:
            relaxed, out, unusable = self._continue(x0, relaxed, out)
        if out.code == CODE_POOR_START or unusable:
            warm, restarted, spent = False, True, out.iterations
            schedule = self._cold_restart  # a plan that cannot be used restarts cold
            relaxed, out, _ = self._newton(x0, START_COLD, schedule, np.inf, self._jump_box)
        if s.primal_dual and (out.code == CODE_FAILED or relaxed > 0
                              or not out.residual_primal <= s.feas_tol):
            # No usable primal-dual plan (an infeasible problem: its iterates cross the walls
            # and its multipliers diverge): the barrier's plan, strictly inside the hard rows,
            # is the one returned (a valid command that brakes; test_fmpc_solver).
            spent += out.iterations
            warm, restarted, schedule = False, True, self._restart_schedule
            relaxed, out, _ = self._newton(x0, START_COLD, schedule, np.inf, self._barrier_box)
        if warm:
            self._norm_warm = out.residual_start
        else:
            self._norm_cold = out.residual_start
            self._norm_warm = np.inf
        n, T, Y = p.n, p.T, self._Y
        if out.code == CODE_FAILED:
            Y[:] = self._ws.Y0
            self._warm = False
            status = SolveStatus.FAILED
        else:
            self._warm = True
            if relaxed > 0 or not out.residual_primal <= s.feas_tol:
                status = SolveStatus.INFEASIBLE
            elif out.code == CODE_CONVERGED:
                status = SolveStatus.SOLVED
            else:
                status = SolveStatus.ITERATION_LIMIT
        self._restart = s.restart and not status.usable
        return MpcSolution(
            u=Y[:T, n:].copy(), x=Y[1:, :n].copy(), status=status,
            iterations=spent + out.iterations, residual_primal=out.residual_primal,
            residual_dual=out.residual_dual, solve_time=perf_counter() - t_start,
            n_relaxed=int(relaxed), kappa=float(schedule.kappas[-1]), restarted=restarted)


def _schedule(kappas: list[float], budgets: list[int]) -> Schedule:
    return build(Schedule, {"kappas": np.array(kappas, dtype=np.float64),
                            "budgets": np.array(budgets, dtype=np.int64)})
