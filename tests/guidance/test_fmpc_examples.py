"""The random quadrotor problems stay feasible in closed loop at short horizons.

The short-horizon gaps the barrier step had (seeds 4 and 5 at T = 10 and 20, closed by the
primal-dual step: test_fmpc_horizons) were the solver's, not the generator's: the exact MPC
flown on the same problems solves every tick, and every plant state it reaches satisfies the
hard state rows (it rides the walls, it never leaves them).
"""

import numpy as np
import pytest

from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference import solve_clarabel


@pytest.mark.parametrize(("seed", "T"), [(4, 10), (5, 10), (4, 20)])
def test_exact_mpc_closed_loop_is_recursively_feasible(seed, T):
    problem, x0 = random_quadrotor_problem(seed, T=T)
    state_only = ~np.any(problem.Fu != 0.0, axis=1)
    Fx, f = problem.Fx[state_only], problem.f[state_only]
    # The benchmark's loop: goal for 50 ticks, then back to the start position.
    refs = [problem.x_ref, np.tile(np.r_[x0[:3], np.zeros(problem.n - 3)], (problem.T, 1))]
    x = x0.copy()
    worst = np.inf
    for k in range(100):
        pr = problem.replace(x_ref=refs[k // 50])
        ref = solve_clarabel(pr.to_qp(x))  # raises SolverError unless solved
        u0 = ref.u[0]
        assert np.all(problem.Fu @ u0 + problem.Fx @ x <= problem.f + 1e-7)  # stage-0 rows
        x = problem.A @ x + problem.B @ u0 + problem.w
        worst = min(worst, float(np.min(f - Fx @ x)))
    assert worst >= -1e-7
