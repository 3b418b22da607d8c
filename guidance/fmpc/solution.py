"""What one fast MPC solve returns."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np


class SolveStatus(Enum):
    """How a solve ended.

    SOLVED          ||[r_d, r_p]|| reached the tolerance before the iteration budget ran out.
    ITERATION_LIMIT the budget was spent and the plan meets the dynamics (||r_p|| <= tolerance):
                    the normal real-time outcome with a fixed budget; the plan is usable.
    INFEASIBLE      the plan does not meet the dynamics (||r_p|| above tolerance), or hard rows
                    had to be relaxed to start strictly inside them: the hard constraints could
                    not be met from x_0 (or, after a cold start, the budget was too small).
                    u[0] still satisfies the (relaxed) input rows.
    FAILED          a factorisation failed (non-finite data or a numerical breakdown): u, x are the
                    warm start (the previous plan shifted), not a solution.
    """

    SOLVED = "solved"
    ITERATION_LIMIT = "iteration_limit"
    INFEASIBLE = "infeasible"
    FAILED = "failed"

    @property
    def usable(self) -> bool:
        """True when u[0] comes from a plan that satisfies the model and the hard constraints."""
        return self in (SolveStatus.SOLVED, SolveStatus.ITERATION_LIMIT)


@dataclass(frozen=True)
class MpcSolution:
    """A plan: u (T, m) = u_0..u_{T-1}, x (T, n) = predicted x_1..x_T.

    residual_primal, residual_dual  2-norms of r_p (2.27) and r~_d (2.42) at the returned iterate
    iterations                      Newton steps taken (continuation steps and those of a redone
                                    warm solve included)
    solve_time                      s, wall time of ``FastMPC.solve`` (perf_counter)
    n_relaxed                       hard rows whose right-hand side was moved to start inside them
    kappa                           the barrier weight of the returned iterate
    restarted                       the warm start was judged poor (a large initial residual, or
                                    the previous solve unusable) and the solve restarted cold with
                                    the short kappa continuation (``FastMPC``, module docstring)
    """

    u: np.ndarray
    x: np.ndarray
    status: SolveStatus
    iterations: int
    residual_primal: float
    residual_dual: float
    solve_time: float
    n_relaxed: int = 0
    kappa: float = 0.0
    restarted: bool = False
