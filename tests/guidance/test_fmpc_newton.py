"""The Newton systems: the barrier's residuals (2.30)-(2.31), (2.54), Phi~ (2.53), step (2.52), and
the primal-dual step against the unreduced KKT system solved densely."""

import numpy as np
import pytest

from guidance.fmpc import FastMPC
from guidance.fmpc.diagnostics import newton_system, primal_dual_system
from guidance.fmpc.examples import random_quadrotor_problem

KAPPA = 0.05


def interior_iterate(problem, x0, seed):
    """A strictly feasible, dynamics-inconsistent iterate near hover, and a random nu."""
    rng = np.random.default_rng(seed)
    T, n, m = problem.T, problem.n, problem.m
    u = problem.u_ref + rng.normal(size=(T, m)) * [0.5, 0.02, 0.02, 0.01]
    x = np.tile(x0, (T, 1)) + 0.01 * rng.normal(size=(T, n))
    nu = rng.normal(size=(T, n))
    return u, x, nu


def barrier_objective(S, z, kappa, rho):
    """z' H z + g' z + kappa phi(z) (2.25) + soft_weight theta(z) (2.39), from the stacked QP."""
    s = S.h - S.P @ z
    if np.any(s <= 0):
        return np.inf
    v = rho * (S.P_soft @ z - S.h_soft)
    theta = np.sum(np.logaddexp(0.0, v)) / rho
    return z @ (S.H @ z) + S.g @ z - kappa * np.sum(np.log(s)) + S.soft_weight * theta


@pytest.fixture(scope="module", params=[None, 0.3], ids=["hard", "soft"])
def case(request):
    problem, x0 = random_quadrotor_problem(5, T=6, soft_margin=request.param)
    problem = problem.replace(soft_rho=20.0)
    solver = FastMPC(problem, kappa=KAPPA)
    u, x, nu = interior_iterate(problem, x0, seed=1)
    return problem, x0, solver, u, x, nu


def test_direction_equals_dense_kkt_solve(case):
    problem, x0, solver, u, x, nu = case
    sys_ = newton_system(solver, x0, u, x, nu, KAPPA)
    S = problem.stacked(x0)
    C = S.C.toarray()
    N, M = C.shape[1], C.shape[0]
    kkt = np.block([[sys_.Phi, C.T], [C, np.zeros((M, M))]])
    sol = np.linalg.solve(kkt, -np.concatenate([sys_.r_d, sys_.r_p]))
    np.testing.assert_allclose(sys_.dz, sol[:N], rtol=1e-8, atol=1e-9 * np.abs(sol[:N]).max())
    np.testing.assert_allclose(sys_.dnu, sol[N:], rtol=1e-8, atol=1e-9 * np.abs(sol[N:]).max())


def test_residuals_match_their_definitions(case):
    problem, x0, solver, u, x, nu = case
    sys_ = newton_system(solver, x0, u, x, nu, KAPPA)
    S = problem.stacked(x0)
    z = np.hstack([u, x]).ravel()
    d = 1.0 / (S.h - S.P @ z)
    dt = 1.0 / (1.0 + np.exp(-problem.soft_rho * (S.P_soft @ z - S.h_soft)))
    r_d = 2 * S.H @ z + S.g + KAPPA * S.P.T @ d + S.soft_weight * S.P_soft.T @ dt
    r_d += S.C.T @ nu.ravel()
    np.testing.assert_allclose(sys_.r_d, r_d, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(sys_.r_p, S.C @ z - S.b, atol=1e-12)


def test_gradient_and_hessian_equal_finite_differences(case):
    problem, x0, solver, u, x, _ = case
    S = problem.stacked(x0)
    zero_nu = np.zeros((problem.T, problem.n))
    sys_ = newton_system(solver, x0, u, x, zero_nu, KAPPA)  # r_d = gradient at nu = 0
    z = np.hstack([u, x]).ravel()
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(6):
        e = rng.normal(size=z.size)
        e /= np.linalg.norm(e)
        f_plus = barrier_objective(S, z + h * e, KAPPA, problem.soft_rho)
        f_minus = barrier_objective(S, z - h * e, KAPPA, problem.soft_rho)
        fd = (f_plus - f_minus) / (2 * h)
        assert fd == pytest.approx(sys_.r_d @ e, rel=1e-5, abs=1e-6)
        # Hessian: central difference of the gradient along e.
        zp, zm = z + h * e, z - h * e
        up, xp = S.split(zp)
        um, xm = S.split(zm)
        gp = newton_system(solver, x0, up, xp, zero_nu, KAPPA).r_d
        gm = newton_system(solver, x0, um, xm, zero_nu, KAPPA).r_d
        np.testing.assert_allclose((gp - gm) / (2 * h), sys_.Phi @ e, rtol=1e-4,
                                   atol=1e-5 * np.abs(sys_.Phi @ e).max())


def test_full_newton_step_restores_the_dynamics(case):
    problem, x0, solver, u, x, nu = case
    sys_ = newton_system(solver, x0, u, x, nu, KAPPA)
    S = problem.stacked(x0)
    z = np.hstack([u, x]).ravel() + sys_.dz
    np.testing.assert_allclose(S.C @ z, S.b, atol=1e-10)  # r_p is affine: a full step zeroes it


def test_residuals_decrease_along_the_iterations():
    problem, x0 = random_quadrotor_problem(2)
    norms = []
    for k in range(1, 12):
        s = FastMPC(problem, kappa=1e-2, iterations=k, cold_iterations=0, tol=1e-12,
                    primal_dual=False)
        sol = s.solve(x0)
        norms.append((sol.residual_primal, sol.residual_dual))
    r = np.array([np.hypot(a, b) for a, b in norms])
    assert np.all(np.diff(r) <= 1e-12 * r[0])  # the line search never lets ||r|| grow
    assert norms[-1][0] < 1e-9 and norms[-1][1] < 1e-6 * max(1.0, norms[0][1])


def unreduced_kkt(Phi, C, P, sv, lam):
    """[Phi C' P' 0; C 0 0 0; P 0 0 I; 0 0 SV LAM] (unknowns dz, dnu, dlam, dsv)."""
    N, M, k = Phi.shape[0], C.shape[0], P.shape[0]
    Z = np.zeros
    return np.block([
        [Phi, C.T, P.T, Z((N, k))],
        [C, Z((M, M)), Z((M, k)), Z((M, k))],
        [P, Z((k, M)), Z((k, k)), np.eye(k)],
        [Z((k, N)), Z((k, M)), np.diag(sv), np.diag(lam)],
    ])


def test_primal_dual_step_solves_the_unreduced_kkt_system(case):
    """[Phi C' P' 0; C 0 0 0; P 0 0 I; 0 0 SV LAM] [dz; dnu; dlam; dsv] = -[r_d; r_p; r_i; r_c],
    Phi = 2H + the soft term's Hessian, at an iterate off the walls, the dynamics and the
    central path (random positive slacks and multipliers)."""
    problem, x0, solver, u, x, nu = case
    S = problem.stacked(x0)
    z = np.hstack([u, x]).ravel()
    rng = np.random.default_rng(3)
    k = S.P.shape[0]
    sv = (S.h - S.P @ z) * rng.uniform(0.3, 2.0, k)  # r_i != 0
    lam = rng.uniform(0.01, 2.0, k)
    pd = primal_dual_system(solver, x0, u, x, nu, sv, lam, KAPPA)
    sg = 1.0 / (1.0 + np.exp(-problem.soft_rho * (S.P_soft @ z - S.h_soft)))
    Ps, P, H, C = (S.P_soft.toarray(), S.P.toarray(), S.H.toarray(), S.C.toarray())
    Phi = 2 * H + Ps.T @ np.diag(S.soft_weight * problem.soft_rho * sg * (1 - sg)) @ Ps
    r_d = 2 * H @ z + S.g + P.T @ lam + S.soft_weight * Ps.T @ sg + C.T @ nu.ravel()
    np.testing.assert_allclose(pd.r_d, r_d, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(pd.r_p, C @ z - S.b, atol=1e-12)
    np.testing.assert_allclose(pd.r_i, P @ z + sv - S.h, atol=1e-12)
    np.testing.assert_allclose(pd.r_c, sv * lam - KAPPA, atol=1e-14)
    N, M = z.size, C.shape[0]
    kkt = unreduced_kkt(Phi, C, P, sv, lam)
    sol = np.linalg.solve(kkt, -np.concatenate([pd.r_d, pd.r_p, pd.r_i, pd.r_c]))
    parts = np.split(sol, np.cumsum([N, M, k]))
    for got, want in zip((pd.dz, pd.dnu, pd.dlam, pd.dsv), parts, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-8 * np.abs(want).max())


def test_corrected_step_solves_the_kkt_system_with_the_shifted_targets(case):
    """Mehrotra's corrector (the restarts' step): the shift of each row's target sv lambda is
    sigma (mu - kappa) - dsv dlam of the predictor, sigma = ((mu_a - kappa) / (mu - kappa))^3
    from the predictor's largest steps, and the corrected direction solves the unreduced KKT
    system with r_c - shift on the right (dense solve; the kernel reuses the kept factors)."""
    problem, x0, solver, u, x, nu = case
    S = problem.stacked(x0)
    z = np.hstack([u, x]).ravel()
    rng = np.random.default_rng(4)
    k = S.P.shape[0]
    sv = (S.h - S.P @ z) * rng.uniform(0.3, 2.0, k)
    lam = rng.uniform(0.01, 2.0, k)
    pred = primal_dual_system(solver, x0, u, x, nu, sv, lam, KAPPA)
    corr = primal_dual_system(solver, x0, u, x, nu, sv, lam, KAPPA, corrector=True)
    np.testing.assert_array_equal(pred.shift, 0.0)

    def largest(v, dv):
        neg = dv < 0
        return min(1.0, np.min(-v[neg] / dv[neg])) if neg.any() else 1.0

    a_p, a_d = largest(sv, pred.dsv), largest(lam, pred.dlam)
    mu, mu_a = np.mean(sv * lam), np.mean((sv + a_p * pred.dsv) * (lam + a_d * pred.dlam))
    assert mu > KAPPA
    sigma = np.clip((mu_a - KAPPA) / (mu - KAPPA), 0.0, 1.0) ** 3
    want = sigma * (mu - KAPPA) - pred.dsv * pred.dlam
    np.testing.assert_allclose(corr.shift, want, rtol=1e-9, atol=1e-12)
    sg = 1.0 / (1.0 + np.exp(-problem.soft_rho * (S.P_soft @ z - S.h_soft)))
    Ps, P, H, C = (S.P_soft.toarray(), S.P.toarray(), S.H.toarray(), S.C.toarray())
    Phi = 2 * H + Ps.T @ np.diag(S.soft_weight * problem.soft_rho * sg * (1 - sg)) @ Ps
    N, M = z.size, C.shape[0]
    kkt = unreduced_kkt(Phi, C, P, sv, lam)
    rhs = -np.concatenate([corr.r_d, corr.r_p, corr.r_i, corr.r_c - want])
    parts = np.split(np.linalg.solve(kkt, rhs), np.cumsum([N, M, k]))
    for got, w in zip((corr.dz, corr.dnu, corr.dlam, corr.dsv), parts, strict=True):
        np.testing.assert_allclose(got, w, rtol=1e-7, atol=1e-8 * np.abs(w).max())
    assert np.linalg.norm(corr.dz - pred.dz) > 1e-6 * np.linalg.norm(pred.dz)  # it moved
