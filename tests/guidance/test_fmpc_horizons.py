"""FastMPC at every horizon against the exact MPC, and from warm starts it cannot use (issue 13).

The closed loop is test_fmpc_solver's: 100 ticks on the prediction model from the problem's x0
toward its goal, FastMPC at its defaults next to the exact MPC (Clarabel on the same QP at each
tick), the cost sum (x - x_ref)' Q (x - x_ref) + (u - u_ref)' R (u - u_ref) over the run.
"""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.fmpc import FastMPC
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference_mpc import ExactMPC

STEPS = 100


def stage_cost(problem, x, u):
    dx, du = x - problem.x_ref[0], u - problem.u_ref[0]
    return float(dx @ problem.Q @ dx + du @ problem.R @ du)


def closed_loop(problem, x0, controller):
    x, J, sols = x0.copy(), 0.0, []
    for _ in range(STEPS):
        sol = controller.solve(x)
        sols.append(sol)
        J += stage_cost(problem, x, sol.u[0])
        x = problem.A @ x + problem.B @ sol.u[0] + problem.w
    return J, sols


@pytest.mark.parametrize("T", [10, 20, 30, 50])
@pytest.mark.parametrize("seed", range(10))
def test_closed_loop_cost_within_1e3_of_the_exact_mpc(seed, T):
    problem, x0 = random_quadrotor_problem(seed, T=T)
    J, sols = closed_loop(problem, x0, FastMPC(problem))
    Je, exact = closed_loop(problem, x0, ExactMPC(problem, "clarabel", eps=1e-10))
    assert all(s.status.usable for s in exact)
    assert all(s.status.usable for s in sols)
    assert all(s.iterations <= 5 for s in sols[1:])  # the warm budget, no fallback needed
    assert abs(J - Je) <= 1e-3 * Je


def long_solve(problem, x):
    return FastMPC(problem, iterations=300, cold_iterations=20, tol=1e-10).solve(x)


@pytest.mark.parametrize("seed", [0, 4])
def test_a_warm_start_that_fails_falls_back_cold_in_the_same_tick(seed):
    """A plan whose residuals overflow (finite, 1e150): the warm solve fails, the tick returns
    the cold solve's plan, at the target kappa, and the next tick is warm again."""
    problem, x0 = random_quadrotor_problem(seed, T=20)
    solver = FastMPC(problem)
    solver.solve(x0)
    solver.set_plan(np.full((problem.T, problem.m), 1e150), np.full((problem.T, problem.n), 1e150))
    sol = solver.solve(x0)
    assert sol.restarted and sol.status.usable and sol.kappa == solver.settings.kappa
    ref = long_solve(problem, x0)  # the short restart schedule: near it, not at it
    assert np.linalg.norm(sol.u[0] - ref.u[0]) <= 5e-2 * np.linalg.norm(ref.u[0])
    assert problem.cost(x0, sol.u, sol.x) == pytest.approx(problem.cost(x0, ref.u, ref.x),
                                                           rel=1e-3)
    x1 = problem.A @ x0 + problem.B @ sol.u[0] + problem.w
    nxt = solver.solve(x1)
    assert not nxt.restarted and nxt.iterations <= 5 and nxt.status.usable


@pytest.mark.parametrize("seed", [1, 5])
def test_any_finite_warm_start_gives_a_usable_plan_in_the_tick(seed):
    """Random plans far from the solution (inputs and states off by their whole range, walls
    crossed): each tick's plan is usable, near the long solve, and the loop stays near the
    exact MPC's cost afterwards."""
    problem, x0 = random_quadrotor_problem(seed, T=20)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        solver = FastMPC(problem)
        solver.solve(x0)
        u = problem.u_ref + rng.normal(size=(problem.T, problem.m)) * [10.0, 2.0, 2.0, 0.5]
        x = x0 + rng.normal(size=(problem.T, problem.n)) * 3.0
        solver.set_plan(u, x)
        sol = solver.solve(x0)
        assert sol.status.usable
        ref = long_solve(problem, x0)
        assert np.linalg.norm(sol.u[0] - ref.u[0]) <= 5e-2 * np.linalg.norm(ref.u[0])
    J, sols = closed_loop(problem, x0, solver)
    Je, _ = closed_loop(problem, x0, ExactMPC(problem, "clarabel", eps=1e-10))
    assert all(s.status.usable for s in sols)
    assert abs(J - Je) <= 1e-3 * Je


def test_a_plan_of_the_wrong_shape_is_named():
    problem, x0 = random_quadrotor_problem(1, T=5)
    solver = FastMPC(problem)
    with pytest.raises(InvalidInputError, match="u"):
        solver.set_plan(np.zeros((4, problem.m)), np.zeros((5, problem.n)))
    with pytest.raises(InvalidInputError, match="x"):
        solver.set_plan(np.zeros((5, problem.m)), np.full((5, problem.n), np.nan))
