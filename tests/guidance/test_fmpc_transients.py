"""FastMPC through transients: reference jumps and a plant state outside the hard rows (issue 2).

The closed loops fly the prediction model (the plant is x+ = A x + B u + w) with FastMPC at its
defaults next to the exact MPC (Clarabel on the same QP), as ``benchmarks/bench_fmpc.py`` does.
"""

import numpy as np
import pytest

from guidance.fmpc import FastMPC
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference import solve_clarabel


def jump_loop(seed, T, steps, make, exact=True, scale=1.0):
    """Fly ``steps`` ticks, the reference jumping from the goal back to the start half-way.

    ``scale`` multiplies Q, R and Qf before anything is built, so the solver and every problem
    handed to ``solve`` carry the scaled cost. Returns (fast cost, exact cost or None,
    solutions); costs as in the benchmark: sum of (x - x_ref)' Q (x - x_ref) +
    (u - u_ref)' R (u - u_ref) over the run.
    """
    problem, x0 = random_quadrotor_problem(seed, T=T)
    if scale != 1.0:
        problem = problem.replace(Q=scale * problem.Q, R=scale * problem.R, Qf=scale * problem.Qf)
    home = np.zeros(problem.n)
    home[:3] = x0[:3]
    refs = [problem.x_ref, np.tile(home, (T, 1))]
    Q, R = problem.Q_stages()[1], problem.R_stages()[0]
    solver = make(problem)
    x, xe = x0.copy(), x0.copy()
    J = Je = 0.0
    sols = []
    for k in range(steps):
        pr = problem.replace(x_ref=refs[k // (steps // 2)])
        sol = solver.solve(x, pr)
        sols.append(sol)
        e, du = x - pr.x_ref[0], sol.u[0] - pr.u_ref[0]
        J += float(e @ Q @ e + du @ R @ du)
        x = problem.A @ x + problem.B @ sol.u[0] + problem.w
        if exact:
            ue = solve_clarabel(pr.to_qp(xe)).u[0]
            e, du = xe - pr.x_ref[0], ue - pr.u_ref[0]
            Je += float(e @ Q @ e + du @ R @ du)
            xe = problem.A @ xe + problem.B @ ue + problem.w
    return J, (Je if exact else None), sols


@pytest.mark.parametrize(("seed", "T"), [(0, 10), (0, 30), (4, 30)])
def test_reference_jump_stays_within_1e3_of_the_exact_mpc(seed, T):
    steps = 80
    J, Je, sols = jump_loop(seed, T, steps, FastMPC)
    assert abs(J - Je) <= 1e-3 * Je
    assert all(s.status.usable for s in sols)
    # Steady operation keeps the fixed kappa and budget; only the jump tick restarts.
    restarted = [k for k, s in enumerate(sols) if s.restarted]
    assert restarted == [steps // 2]
    assert all(s.iterations <= 5 for k, s in enumerate(sols) if k > 0 and not s.restarted)
    assert sols[steps // 2].iterations < sols[0].iterations  # shorter than the cold start
    assert all(s.kappa == sols[0].kappa for s in sols)  # every plan at the target kappa


def test_without_the_restart_the_jump_is_the_cold_start_trap():
    """The same loop without restarts, the thesis's barrier step: unusable steps and a crawl."""
    J, Je, sols = jump_loop(0, 10, 80, lambda p: FastMPC(p, restart=False, primal_dual=False))
    assert not any(s.restarted for s in sols)
    assert sum(not s.status.usable for s in sols) > 0
    # Ten times the 1e-3 of the exact MPC's cost that the restarting loop keeps (asserted in
    # test_reference_jump_stays_within_1e3_of_the_exact_mpc on this same loop).
    assert J - Je > 10 * 1e-3 * Je


def test_a_warm_solve_that_ends_off_the_dynamics_is_redone_at_once():
    """With the residual test off, the barrier's crawl at the jump is caught at the end of the
    solve (the primal-dual fallback: test_fmpc_horizons)."""
    J, Je, sols = jump_loop(0, 10, 80,
                            lambda p: FastMPC(p, restart_ratio=1e300, primal_dual=False,
                                              restart_iterations=3))
    assert [k for k, s in enumerate(sols) if s.restarted] == [40]
    assert sols[40].status.usable and sols[40].iterations > 5  # the warm steps are counted
    assert all(s.status.usable for s in sols)
    assert abs(J - Je) <= 1e-3 * Je


def test_a_state_outside_the_hard_rows_recovers():
    """A kick to v_down = 2.5 m/s (limit 1) makes the QP infeasible; the loop gets back."""
    for seed, T in ((0, 10), (0, 30)):
        problem, x0 = random_quadrotor_problem(seed, T=T)
        solver = FastMPC(problem)
        x = x0.copy()
        status = []
        for k in range(40):
            if k == 15:
                x = x.copy()
                x[8] = 2.5
            sol = solver.solve(x)
            status.append(sol.status.usable)
            if k == 16:
                assert sol.restarted  # the tick after an unusable one starts afresh
            x = problem.A @ x + problem.B @ sol.u[0] + problem.w
        assert all(status[:15]) and not status[15]
        assert all(status[26:])  # usable again within ten ticks, and stays so
        assert abs(x[8]) <= 1.0 + 1e-6  # back inside the velocity limit


def test_restart_threshold_is_relative_to_the_previous_start():
    """A steady loop never restarts; a jump restarts once whatever the absolute scale.

    Scaling the cost by 1e3 scales the dual residual, so the initial ||r|| of every solve, by
    about 1e3: a threshold in absolute units would restart on every tick at one scale or never
    at the other. At the fixed kappa the scaled problem is a different barrier problem (kappa
    1e3 times smaller relative to the cost), so its plans differ: that shows the scale reached
    the solver.
    """
    u0 = {}
    for scale in (1.0, 1e3):
        _, _, sols = jump_loop(1, 10, 60, FastMPC, exact=False, scale=scale)
        assert [k for k, s in enumerate(sols) if s.restarted] == [30]
        u0[scale] = np.array([s.u[0] for s in sols])
    # Identical problems give identical plans (deterministic code); 1e-6 is far above roundoff.
    assert np.max(np.abs(u0[1e3] - u0[1.0])) > 1e-6
