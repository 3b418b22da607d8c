"""MpcProblem (2.11), its stacked QP (2.13)-(2.22), the OSQP form with the exact penalty (2.37)."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.fmpc import MpcProblem
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference import solve_clarabel


def small_problem(T=4, soft=False, per_stage_f=False, seed=0):
    rng = np.random.default_rng(seed)
    n, m = 3, 2
    A = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    Q = np.diag([1.0, 2.0, 0.5])
    R = np.diag([0.3, 0.7])
    Fx = np.vstack([np.eye(n), -np.eye(n), np.zeros((2 * m, n))])
    Fu = np.vstack([np.zeros((2 * n, m)), np.eye(m), -np.eye(m)])
    f = np.ones(2 * n + 2 * m)
    if per_stage_f:
        f = np.tile(f, (T, 1)) * np.linspace(1.0, 1.5, T)[:, None]
    kw = dict(w=0.01 * rng.normal(size=n), x_ref=0.3 * rng.normal(size=(T, n)),
              u_ref=0.1 * rng.normal(size=(T, m)), q=0.1 * rng.normal(size=(T, n)),
              r=0.1 * rng.normal(size=(T, m)))
    if soft:
        kw.update(Fx_soft=np.array([[1.0, 1.0, 0.0]]), Fu_soft=np.array([[0.5, 0.0]]),
                  f_soft=np.array([0.2]), Ff_soft=np.array([[1.0, 0.0, 1.0]]),
                  ff_soft=np.array([0.1]), soft_weight=3.0)
    return MpcProblem(A, B, Q, R, 2 * Q, T, Fx, Fu, f, np.vstack([np.eye(n), -np.eye(n)]),
                      np.ones(2 * n), **kw), 0.5 * rng.normal(size=n)


def test_cost_equals_qp_objective_at_the_reference_solution():
    for soft in (False, True):
        problem, x0 = small_problem(soft=soft)
        qp = problem.to_qp(x0)
        ref = solve_clarabel(qp)
        assert ref.cost == pytest.approx(problem.cost(x0, ref.u, ref.x), rel=1e-9, abs=1e-9)


def test_cost_matches_a_direct_sum_over_stages():
    problem, x0 = small_problem(soft=True)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(problem.T, problem.m))
    x = rng.normal(size=(problem.T, problem.n))
    J = 0.0
    for t in range(problem.T):
        du = u[t] - problem.u_ref[t]
        J += du @ problem.R @ du + problem.r[t] @ u[t]
        Qt = problem.Qf if t == problem.T - 1 else problem.Q
        dx = x[t] - problem.x_ref[t]
        J += dx @ Qt @ dx + problem.q[t] @ x[t]
        xt = x0 if t == 0 else x[t - 1]
        J += 3.0 * max(0.0, (problem.Fx_soft @ xt + problem.Fu_soft @ u[t] - problem.f_soft)[0])
    J += 3.0 * max(0.0, (problem.Ff_soft @ x[-1] - problem.ff_soft)[0])
    assert problem.cost(x0, u, x) == pytest.approx(J, rel=1e-12)


def test_stacked_dynamics_reproduce_a_rollout():
    problem, x0 = small_problem()
    rng = np.random.default_rng(1)
    u = rng.normal(size=(problem.T, problem.m))
    x = np.zeros((problem.T, problem.n))
    prev = x0
    for t in range(problem.T):
        prev = problem.A @ prev + problem.B @ u[t] + problem.w
        x[t] = prev
    S = problem.stacked(x0)
    z = np.hstack([u, x]).ravel()
    np.testing.assert_allclose(S.C @ z, S.b, atol=1e-12)
    u2, x2 = S.split(z)
    np.testing.assert_array_equal(u2, u)
    np.testing.assert_array_equal(x2, x)


def test_stage_zero_rows_without_input_part_are_dropped():
    problem, x0 = small_problem()
    S = problem.stacked(x0)
    # Stage 0 keeps only its 2m input rows; stages 1..T-1 keep all; terminal 2n rows.
    l = problem.l
    assert S.P.shape[0] == 2 * problem.m + (problem.T - 1) * l + 2 * problem.n
    # An x0 outside the state box does not make the QP infeasible by itself.
    qp = problem.to_qp(np.array([5.0, 0.0, 0.0]))
    assert np.all(qp.l <= qp.u)


def test_per_stage_right_hand_sides_enter_their_stage():
    problem, x0 = small_problem(per_stage_f=True)
    S = problem.stacked(x0)
    l, m = problem.l, problem.m
    # Stage 2 rows start after stage 0 (2m rows) and stage 1 (l rows).
    start = 2 * m + l
    np.testing.assert_allclose(S.h[start : start + l], problem.f[2])


def test_soft_rows_become_exact_slacks():
    problem, x0 = small_problem(soft=True)
    qp = problem.to_qp(x0)
    ref = solve_clarabel(qp)
    S = problem.stacked(x0)
    z = ref.v[: qp.n_z]
    slack = ref.v[qp.n_z :]
    np.testing.assert_allclose(slack, np.maximum(S.P_soft @ z - S.h_soft, 0.0), atol=1e-7)


def test_random_quadrotor_problem_is_feasible_and_starts_inside():
    for seed in range(3):
        problem, x0 = random_quadrotor_problem(seed)
        assert (problem.n, problem.m, problem.T, problem.l) == (12, 4, 30, 26)
        state_rows = ~np.any(problem.Fu != 0.0, axis=1)
        assert np.all((problem.Fx @ x0 < problem.f)[state_rows])
        assert np.all((problem.Fu @ problem.u_ref[0] < problem.f)[~state_rows])  # hover inside
        ref = solve_clarabel(problem.to_qp(x0))
        S = problem.stacked(x0)
        assert np.all(S.P @ ref.v[: S.H.shape[0]] <= S.h + 1e-7)
        # Thrust stays in [-2 m g, 0].
        assert np.all(ref.u[:, 0] <= 1e-7) and np.all(ref.u[:, 0] >= -2 * 1.2 * 9.80665 - 1e-7)


@pytest.mark.parametrize(
    ("change", "name"),
    [
        (dict(Q=-np.eye(3)), "Q"),
        (dict(Q=np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])), "Q"),
        (dict(R=np.zeros((2, 2))), "R"),
        (dict(Qf=np.ones((2, 2))), "Qf"),
        (dict(x_ref=np.zeros((3, 3))), "x_ref"),
        (dict(w=np.array([0.0, np.nan, 0.0])), "w"),
        (dict(f=np.ones(3)), "Fx"),
        (dict(soft_weight=0.0), "soft_weight"),
        (dict(T=0), "T"),
        (dict(bogus=1), "bogus"),
    ],
)
def test_bad_input_names_the_argument(change, name):
    problem, _ = small_problem()
    with pytest.raises(InvalidInputError, match=name):
        problem.replace(**change)


def test_replace_returns_a_validated_copy_and_keeps_the_original():
    problem, x0 = small_problem()
    new = problem.replace(x_ref=np.ones((problem.T, problem.n)))
    assert np.all(new.x_ref == 1.0) and not np.all(problem.x_ref == 1.0)
    assert new.Q is problem.Q  # unchanged arrays are shared
    with pytest.raises(ValueError):
        new.x_ref[0, 0] = 2.0  # read-only
    with pytest.raises(InvalidInputError, match="x0"):
        problem.to_qp(np.zeros(2))
