"""FastMPC against Clarabel on the exact QP, in one solve and in closed loop; starts, failures."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError, SolverError
from guidance.fmpc import FastMPC, MpcProblem, SolveStatus
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference import solve_clarabel


def rel_err(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("seed", [0, 3, 4, 7])
@pytest.mark.parametrize("soft_margin", [None, 0.8], ids=["hard", "soft"])
def test_small_kappa_matches_clarabel(seed, soft_margin):
    problem, x0 = random_quadrotor_problem(seed, soft_margin=soft_margin)
    if soft_margin is not None:
        # A weight that trades violation against cost, the smoothing (2.39) close to (2.37).
        problem = problem.replace(soft_rho=1e4, soft_weight=5.0)
    solver = FastMPC(problem, kappa=1e-6, iterations=60, cold_iterations=8)
    sol = solver.solve(x0)
    ref = solve_clarabel(problem.to_qp(x0))
    if soft_margin is not None:
        S = problem.stacked(x0)
        excess = S.P_soft @ ref.v[: S.H.shape[0]] - S.h_soft
        assert np.max(excess) > 1e-3  # some soft row is violated: the penalty is active
    assert sol.status.usable
    assert rel_err(sol.u[0], ref.u[0]) < 1e-3
    assert rel_err(sol.u[0] - problem.u_ref[0], ref.u[0] - problem.u_ref[0]) < 1e-2
    assert problem.cost(x0, sol.u, sol.x) == pytest.approx(ref.cost, rel=1e-4)
    assert sol.residual_primal < 1e-9


def stage_cost(problem, x, u):
    dx, du = x - problem.x_ref[0], u - problem.u_ref[0]
    return float(dx @ problem.Q @ dx + du @ problem.R @ du)


@pytest.mark.parametrize(("seed", "warm_decades"), [(0, 0), (4, 0), (5, 2)])
def test_closed_loop_cost_matches_exact_mpc(seed, warm_decades):
    """100 steps on the linear model, default kappa, 5 Newton steps a tick after the cold start."""
    problem, x0 = random_quadrotor_problem(seed)
    solver = FastMPC(problem, warm_decades=warm_decades)
    x_fast, x_exact = x0.copy(), x0.copy()
    J_fast = J_exact = 0.0
    state_rows = ~np.any(problem.Fu != 0.0, axis=1)
    for k in range(100):
        sol = solver.solve(x_fast)
        assert sol.status.usable
        assert k == 0 or sol.iterations <= 5
        ref = solve_clarabel(problem.to_qp(x_exact))
        J_fast += stage_cost(problem, x_fast, sol.u[0])
        J_exact += stage_cost(problem, x_exact, ref.u[0])
        assert np.all((problem.Fu @ sol.u[0] <= problem.f + 1e-9)[~state_rows])  # input limits
        x_fast = problem.A @ x_fast + problem.B @ sol.u[0] + problem.w
        x_exact = problem.A @ x_exact + problem.B @ ref.u[0] + problem.w
        assert np.all((problem.Fx @ x_fast <= problem.f + 1e-6)[state_rows])
    assert abs(J_fast - J_exact) <= 1e-3 * J_exact


def test_cold_start_continuation_reaches_the_long_solve():
    for seed in (0, 4):
        problem, x0 = random_quadrotor_problem(seed)
        long = FastMPC(problem, iterations=300, cold_iterations=20, tol=1e-10).solve(x0)
        cold = FastMPC(problem).solve(x0)
        assert cold.iterations <= 5 * 5 + 5
        assert rel_err(cold.u[0], long.u[0]) < 1e-3
        assert problem.cost(x0, cold.u, cold.x) == pytest.approx(
            problem.cost(x0, long.u, long.x), rel=1e-4)
        # Without the continuation the same number of barrier steps at kappa crawls.
        crawl = FastMPC(problem, iterations=cold.iterations, cold_iterations=0,
                        primal_dual=False).solve(x0)
        assert rel_err(crawl.u[0], long.u[0]) > 1e-2
        assert problem.cost(x0, crawl.u, crawl.x) > 1.02 * problem.cost(x0, long.u, long.x)


def test_warm_start_shifts_and_pads_with_the_dynamics():
    problem, x0 = random_quadrotor_problem(1)
    solver = FastMPC(problem)
    assert solver.warm_start(x0) is None
    sol = solver.solve(x0)
    x1 = problem.A @ x0 + problem.B @ sol.u[0] + problem.w
    u_w, x_w = solver.warm_start(x1)
    np.testing.assert_array_equal(u_w[:-1], sol.u[1:])
    np.testing.assert_array_equal(u_w[-1], sol.u[-1])  # u_{T-1} repeated
    np.testing.assert_array_equal(x_w[:-1], sol.x[1:])
    pad = problem.A @ sol.x[-1] + problem.B @ sol.u[-1] + problem.w
    np.testing.assert_allclose(x_w[-1], pad, rtol=1e-14, atol=1e-14)
    # The next solve starts from it: few steps, no continuation.
    nxt = solver.solve(x1)
    assert nxt.iterations <= 5 and nxt.status.usable
    solver.reset()
    assert solver.warm_start(x1) is None
    assert solver.solve(x1).iterations > 5  # cold again: continuation


def test_problem_swap_keeps_the_warm_start_and_uses_the_new_data():
    problem, x0 = random_quadrotor_problem(2)
    solver = FastMPC(problem)
    solver.solve(x0)
    goal = problem.x_ref.copy()
    goal[:, 2] -= 0.2
    moved = problem.replace(x_ref=goal)
    sol = solver.solve(x0, problem=moved)
    assert sol.iterations <= 5 and solver.problem is moved
    exact = FastMPC(moved, iterations=100, tol=1e-10).solve(x0)
    warm_more = FastMPC(moved, iterations=100, tol=1e-10)
    warm_more.solve(x0, problem=moved)
    assert rel_err(warm_more.solve(x0).u[0], exact.u[0]) < 1e-3
    with pytest.raises(InvalidInputError, match="problem"):
        other, _ = random_quadrotor_problem(2, T=10)
        solver.solve(x0, problem=other)


def test_start_outside_the_state_limits_is_reported_not_raised():
    problem, x0 = random_quadrotor_problem(1)
    ref_limit = 1.0  # |v_down| <= 1 m/s in the example
    # Slightly outside: one step of braking brings v_down back inside, so the QP is feasible.
    x_near = x0.copy()
    x_near[8] = ref_limit + 0.2
    sol = FastMPC(problem, kappa=1e-6, iterations=60).solve(x_near)
    assert sol.status.usable
    assert rel_err(sol.u[0], solve_clarabel(problem.to_qp(x_near)).u[0]) < 1e-3
    # Far outside: no input meets v_down <= 1 at x_1; the exact QP is infeasible.
    x_far = x0.copy()
    x_far[8] = ref_limit + 1.5
    with pytest.raises(SolverError):
        solve_clarabel(problem.to_qp(x_far))
    sol = FastMPC(problem).solve(x_far)
    assert sol.status is SolveStatus.INFEASIBLE and not sol.status.usable
    assert np.all(np.isfinite(sol.u)) and np.all(np.isfinite(sol.x))
    input_rows = np.any(problem.Fu != 0.0, axis=1)
    assert np.all((problem.Fu @ sol.u[0] <= problem.f + 1e-9)[input_rows])  # a valid command
    assert sol.u[0, 0] < problem.u_ref[0, 0]  # it brakes: more upward thrust than hover


def test_unmeetable_stage_zero_row_is_relaxed_and_reported():
    n, m, T = 2, 1, 5
    A, B = np.eye(n), np.array([[0.0], [1.0]])
    # Row 0 mixes x and u: x_1 + 0.01 u <= 0 cannot hold at t = 0 with |u| <= 1 and x_1 = 5.
    Fx = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    Fu = np.array([[0.01], [1.0], [-1.0]])
    f = np.array([0.0, 1.0, 1.0])
    problem = MpcProblem(A, B, np.eye(n), np.eye(m), np.eye(n), T, Fx, Fu, f)
    sol = FastMPC(problem).solve(np.array([5.0, 0.0]))
    assert sol.n_relaxed >= 1 and sol.status is SolveStatus.INFEASIBLE
    assert np.all(np.abs(sol.u) <= 1.0)


def test_failed_factorisation_returns_failed_with_the_start_plan():
    problem, x0 = random_quadrotor_problem(1, T=5)
    huge = problem.replace(Q=1e305 * np.eye(12), Qf=1e305 * np.eye(12))
    solver = FastMPC(huge)
    sol = solver.solve(x0)
    assert sol.status is SolveStatus.FAILED and not sol.status.usable
    assert np.all(np.isfinite(sol.u)) and np.all(np.isfinite(sol.x))
    assert solver.warm_start(x0) is None  # the next solve starts cold


@pytest.mark.parametrize(
    ("x0", "name"), [(np.zeros(11), "x0"), (np.full(12, np.nan), "x0"),
                     (np.r_[np.inf, np.zeros(11)], "x0"), ("abc", "x0")]
)
def test_bad_x0_names_the_argument(x0, name):
    problem, _ = random_quadrotor_problem(1, T=5)
    with pytest.raises(InvalidInputError, match=name):
        FastMPC(problem).solve(x0)


def test_a_finite_x0_whose_square_overflows_is_not_called_infinite():
    """The finiteness test reads x0 x0 first: 1e160 overflows it but is a (hopeless) state."""
    problem, x0 = random_quadrotor_problem(1, T=5)
    big = np.r_[1e160, x0[1:]]
    assert FastMPC(problem)._check_x0(big) is big


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [(dict(kappa=0.0), "kappa"), (dict(iterations=-1), "iterations"), (dict(beta=1.5), "beta"),
     (dict(alpha=0.7), "alpha"), (dict(warm_decades=5), "warm_decades"),
     (dict(restart_ratio=1.0), "restart_ratio"), (dict(restart_ratio="x"), "restart_ratio"),
     (dict(restart_floor=0.0), "restart_floor"),
     (dict(restart_iterations=-1), "restart_iterations"),
     (dict(restart_budget=-1), "restart_budget"), (dict(tick_budget=1.5), "tick_budget"),
     (dict(restart_mu=0.0), "restart_mu"), (dict(restart_slack=-1.0), "restart_slack")],
)
def test_bad_settings_name_the_argument(kwargs, name):
    problem, _ = random_quadrotor_problem(1, T=5)
    with pytest.raises(InvalidInputError, match=name):
        FastMPC(problem, **kwargs)


def test_problem_swap_may_change_the_number_of_rows():
    problem, x0 = random_quadrotor_problem(6)
    solver = FastMPC(problem)
    solver.solve(x0)
    fewer = problem.replace(Fx=problem.Fx[2:], Fu=problem.Fu[2:], f=problem.f[2:])
    sol = solver.solve(x0, problem=fewer)
    assert sol.status.usable and sol.iterations <= 5
    # Through the swap (new row layout, warm start kept) a long solve reaches a fresh one.
    fresh = FastMPC(fewer, iterations=200, tol=1e-10).solve(x0)
    swapped = FastMPC(problem, iterations=200, tol=1e-10)
    swapped.solve(x0)
    assert rel_err(swapped.solve(x0, problem=fewer).u[0], fresh.u[0]) < 1e-3
