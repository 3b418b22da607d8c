"""The real-time settings of ``FastMPC`` (``solver``): one frozen dataclass, validated.

Every setting's meaning and default is in ``FastMpcSettings``'s docstring; the measurements
behind the defaults are in docs/decisions.md (the fast MPC sections).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from guidance.errors import InvalidInputError
from guidance.validate import positive


def _ratio(name: str, value) -> float:
    """A ratio > 1 (inf allowed)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name}: expected a number, got {value!r}") from exc
    if not v > 1.0:
        raise InvalidInputError(f"{name}: expected a number > 1 (inf: never), got {value!r}")
    return v


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise InvalidInputError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class FastMpcSettings:
    """The real-time settings of ``FastMPC`` (the one source of their defaults).

    kappa            barrier weight (2.23), in cost units
    iterations       Newton steps per warm-started solve
    tol              stop early when ||r|| <= tol ([r~_d, r_p]; primal-dual: [r_d, r_p, r_i, r_c]);
                     at most feas_tol, so that a converged plan is a usable one (1e-6 against
                     1e-9: the same closed-loop costs, 3.0-4.2 steps a tick instead of 4.1-5)
    feas_tol         ||r_p|| (primal-dual: with the hard rows' violation) above this at the end
                     means the plan misses the dynamics or the limits (INFEASIBLE)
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
    restart_iterations  Newton steps per kappa level above kappa in that restart (then the
                     warm budget at kappa; barrier: one step at kappa)
    primal_dual      True: the primal-dual step (``primal_dual``); False: the thesis's barrier
                     step (``newton``), which the primal-dual solver also falls back to when it
                     finds no usable plan
    dual_floor       a warm start's multipliers are at least dual_floor kappa / s (primal-dual)
    slack_floor      a start's slack variables are at least this (primal-dual)
    corrector        primal-dual: a restart takes Mehrotra predictor-corrector steps
                     (``primal_dual``) from its multipliers seeded at restart_mu / sv, one step
                     at restart_mu, then up to restart_budget - 1 at kappa (tick_budget - 1 from
                     a cold start); a restart after a
                     poor warm start (a reference jump) starts from the shifted plan itself.
                     False: the kappa continuation of restart_iterations steps a decade
    restart_mu       the seed of those multipliers (cost units; 0.1 left seed 0, T = 30,
                     1.5e-2 off the exact MPC; 3: every seed 0-9 within the jump test's
                     tolerances after 4 steps but the ones ``restart_tol`` continues, where
                     1 needed 5, and 2 or 5 left seed 7 off by 1e-2 behind a usable plan)
    restart_budget   the Newton steps of a restart from the shifted plan (4 at restart_mu 3:
                     the closed loop within 3e-5 of the one with the restart solved to 1e-10,
                     the next warm solves finish it)
    restart_tol      a restart from the shifted plan whose ||[r_d, r_i, r_c]|| after
                     restart_budget steps exceeds this continues to tick_budget, as an
                     unusable one does (the 4-step plans the jump test accepts end at <= 0.26,
                     the ones it would fail at >= 4: seed 7, T = 20 at 12, T = 10 at 4.1)
    tick_budget      primal-dual, with the corrector: the steps of a cold restart, and of a
                     warm solve whose plan misses the dynamics or the rows after its budget and
                     continues from where it is (then restarts cold if still unusable)
    restart_slack    the slack floor of such a restart's start (1: seed 0, T = 30, converged in 6
                     steps at the jump, 13 with the 1e-3 of slack_floor: multipliers of 1e3 on
                     the old plan's active rows pinned it to them, ||r_d|| fell by 0.75 a step)
    """

    kappa: float = 1e-3
    iterations: int = 5
    tol: float = 1e-6
    feas_tol: float = 1e-6
    alpha: float = 0.01
    beta: float = 0.5
    cold_kappa: float = 100.0
    cold_iterations: int = 5
    warm_decades: int = 0
    interior_margin: float = 1e-3
    sweeps: int = 50
    restart: bool = True
    restart_ratio: float = 30.0
    restart_floor: float = 1e-2
    restart_iterations: int = 2
    primal_dual: bool = True
    dual_floor: float = 1.0
    slack_floor: float = 1e-3
    corrector: bool = True
    restart_mu: float = 3.0
    restart_budget: int = 4
    tick_budget: int = 10
    restart_slack: float = 1.0
    restart_tol: float = 1.0

    def __post_init__(self) -> None:
        checked = {name: _count(name, getattr(self, name)) for name in
                   ("iterations", "cold_iterations", "sweeps", "warm_decades",
                    "restart_iterations", "restart_budget", "tick_budget")}
        checked.update({name: positive(name, getattr(self, name)) for name in
                        ("kappa", "tol", "feas_tol", "cold_kappa", "interior_margin",
                         "restart_floor", "slack_floor", "restart_mu", "restart_slack",
                         "restart_tol")})
        if not float(self.dual_floor) >= 0.0:
            raise InvalidInputError(f"dual_floor: expected a number >= 0, got {self.dual_floor!r}")
        checked.update(dual_floor=float(self.dual_floor), primal_dual=bool(self.primal_dual),
                       corrector=bool(self.corrector))
        if not 0.0 < self.alpha < 0.5:
            raise InvalidInputError(f"alpha: expected 0 < alpha < 0.5, got {self.alpha!r}")
        if not 0.0 < self.beta < 1.0:
            raise InvalidInputError(f"beta: expected 0 < beta < 1, got {self.beta!r}")
        checked.update(alpha=float(self.alpha), beta=float(self.beta), restart=bool(self.restart),
                       restart_ratio=_ratio("restart_ratio", self.restart_ratio))
        if checked["warm_decades"] and checked["warm_decades"] >= checked["iterations"]:
            raise InvalidInputError(
                f"warm_decades: expected < iterations = {self.iterations}, "
                f"got {self.warm_decades}")
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    def replace(self, **changes) -> FastMpcSettings:
        """A copy with ``changes``; an unknown name is an InvalidInputError."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise InvalidInputError(f"FastMpcSettings: unknown settings {unknown}")
        return dataclasses.replace(self, **changes)
