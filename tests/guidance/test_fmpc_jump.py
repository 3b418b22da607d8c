"""FastMPC at a reference jump (the benchmark's waypoint switch, issue 15): the restart from the
shifted plan with Mehrotra's corrector against the exact MPC.

The loop is benchmarks/bench_fmpc.closed_loop's: 100 ticks on the prediction model, the
reference at the problem's goal for 50 ticks and then back at the start position; FastMPC at
its defaults next to the exact MPC (Clarabel, eps 1e-10) on the same QP at each tick.
"""

import numpy as np
import pytest

from guidance.fmpc import FastMPC
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference_mpc import ExactMPC

STEPS, JUMP = 100, 50


def references(problem, x0):
    home = np.tile(np.r_[x0[:3], np.zeros(problem.n - 3)], (problem.T, 1))
    return [problem.x_ref, home]


def closed_loop(problem, x0, controller):
    """(closed-loop cost, the solutions, the states) of STEPS ticks with the jump at JUMP."""
    refs = references(problem, x0)
    Q, R = problem.Q_stages()[1], problem.R_stages()[0]
    x, J, sols, xs = x0.copy(), 0.0, [], []
    for k in range(STEPS):
        pr = problem.replace(x_ref=refs[k // JUMP])
        sol = controller.solve(x, pr)
        sols.append(sol)
        xs.append(x)
        e, du = x - pr.x_ref[0], sol.u[0] - pr.u_ref[0]
        J += float(e @ Q @ e + du @ R @ du)
        x = problem.A @ x + problem.B @ sol.u[0] + problem.w
    return J, sols, xs


@pytest.mark.parametrize("T", [10, 30])
@pytest.mark.parametrize("seed", range(10))
def test_the_jump_restart_stays_within_1e3_of_the_exact_mpc(seed, T):
    """Never worse than the exact MPC by 1e-3 (the converged barrier MPC of seed 7, T = 10 is
    1.3e-3 better: kappa's plans), within 1e-4 of the converged barrier MPC's loop (every tick
    solved to 1e-10 at kappa; a 4-step restart left seed 7, T = 10 1.5e-3 off it), and the
    jump tick's plan within 1e-3 of the exact plan's cost."""
    problem, x0 = random_quadrotor_problem(seed, T=T)
    solver = FastMPC(problem)
    J, sols, xs = closed_loop(problem, x0, solver)
    Je, exact, _ = closed_loop(problem, x0, ExactMPC(problem, "clarabel", eps=1e-10))
    Jc, _, _ = closed_loop(problem, x0, FastMPC(problem, iterations=300, cold_iterations=20,
                                                tol=1e-10, restart_budget=300))
    assert all(s.status.usable for s in sols + exact)
    assert J - Je <= 1e-3 * Je
    assert abs(J - Jc) <= 1e-4 * Jc
    jump = sols[JUMP]
    # restart_budget steps, continued to tick_budget when that plan is not usable yet
    assert jump.restarted and jump.iterations <= solver.settings.tick_budget
    # The jump tick's plan: its cost within 1e-3 of the exact plan's from the same state.
    pr = problem.replace(x_ref=references(problem, x0)[1])
    ref = ExactMPC(pr, "clarabel", eps=1e-10).solve(xs[JUMP])
    got, want = pr.cost(xs[JUMP], jump.u, jump.x), pr.cost(xs[JUMP], ref.u, ref.x)
    assert abs(got - want) <= 1e-3 * abs(want)


def test_the_restart_start_matters():
    """The slack floor of the restart's start is what makes it short: with the warm start's
    1e-3 (multipliers of 1e3 on the old plan's active rows) seed 0 needs more steps at the jump
    than the default restart_slack, which lands within the 1e-3 above."""
    problem, x0 = random_quadrotor_problem(0, T=30)
    iters = {}
    for slack in (1e-3, 1.0):
        solver = FastMPC(problem, restart_slack=slack, restart_budget=30)
        _, sols, _ = closed_loop(problem, x0, solver)
        iters[slack] = sols[JUMP].iterations
    assert iters[1.0] + 3 <= iters[1e-3]


def test_a_short_restart_far_from_its_fixed_point_continues():
    """restart_tol: seed 7, T = 20's restart meets the dynamics and the rows after
    restart_budget steps (a usable plan) with ||[r_d, r_i, r_c]|| far above restart_tol;
    taken as it stands (restart_tol never binding) its loop ends more than 1e-3 off the
    converged barrier MPC's, continued (the default) within 1e-4 of it."""
    problem, x0 = random_quadrotor_problem(7, T=20)
    Jc, _, _ = closed_loop(problem, x0, FastMPC(problem, iterations=300, cold_iterations=20,
                                                tol=1e-10, restart_budget=300))
    solver = FastMPC(problem)
    J, sols, _ = closed_loop(problem, x0, solver)
    Jo, taken, _ = closed_loop(problem, x0, FastMPC(problem, restart_tol=1e30))
    budget, tol = solver.settings.restart_budget, solver.settings.restart_tol
    assert taken[JUMP].restarted and taken[JUMP].iterations == budget
    assert taken[JUMP].status.usable and taken[JUMP].residual_dual > 10 * tol
    assert abs(Jo - Jc) > 1e-3 * Jc
    assert budget < sols[JUMP].iterations <= solver.settings.tick_budget
    assert abs(J - Jc) <= 1e-4 * Jc
