"""The tactical cost (thesis 4.2): one quadratic per stage, capped goal pull, attraction."""

import numpy as np
import pytest

from common.world import load_world
from guidance.errors import InvalidInputError
from guidance.fmpc.tactical import (
    Attraction,
    TacticalCost,
    TacticalWeights,
    huber_goal_cost,
    shift_plan,
)
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap, sample_box_surface

n = N_STATE


def diag_Q(q_pos=4.0, q_vel=1.0, q_rest=0.5):
    d = np.full(n, q_rest)
    d[0:3], d[6:9] = q_pos, q_vel
    return np.diag(d)


def coupled_Q(seed):
    """A PSD weight whose position block couples with the velocity (and is singular elsewhere)."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(n, 8))
    return L @ L.T


def quad(x, W, ref):
    e = x - ref
    return float(e @ W @ e)


@pytest.mark.parametrize("attraction", list(Attraction), ids=lambda a: a.value)
@pytest.mark.parametrize("Q", [diag_Q(), diag_Q(q_pos=0.0), coupled_Q(1)],
                         ids=["decoupled", "no-position-weight", "coupled"])
def test_combined_quadratic_equals_goal_plus_attraction_up_to_a_constant(Q, attraction):
    rng = np.random.default_rng(0)
    T, w_obs = 6, 2.5
    pts = rng.uniform(-3, 3, size=(40, 3))
    cost = TacticalCost(Q, 3.0 * Q, TacticalWeights(w_obs=w_obs, attraction=attraction), pts)
    goal = rng.uniform(-1, 1, size=(T, 3))
    prev = rng.normal(size=(T, n))
    terms = cost.terms(np.zeros(n), goal, T, previous_x=prev)
    # The attracting points are the true nearest points of the shifted plan's positions.
    plan = shift_plan(prev)[:, POS]
    d_true = np.linalg.norm(plan[:, None, :] - pts[None], axis=2)
    np.testing.assert_allclose(terms.obstacle_distance, d_true.min(axis=1))
    np.testing.assert_allclose(terms.obstacle_ned, pts[d_true.argmin(axis=1)])
    assert_goal_plus_attraction(terms, Q, goal, plan, w_obs, attraction, np.eye(3), rng)


def assert_goal_plus_attraction(terms, Q, goal, plan, w_obs, attraction, P, rng, along=None):
    """Each stage's combined quadratic is the goal term (Qf = 3 Q last) plus
    w_obs (p - o)' P N P (p - o), N = I (POINT) or n n' (SURFACE), up to a constant; with
    ``along`` (a unit vector) a step along it changes the stage as the goal term alone does."""
    T = len(goal)
    for t in range(T):
        W_goal = Q if t < T - 1 else 3.0 * Q
        x_goal = np.zeros(n)
        x_goal[POS] = goal[t]
        o = terms.obstacle_ned[t]
        normal = (plan[t] - o) / np.linalg.norm(plan[t] - o)
        N = np.eye(3) if attraction is Attraction.POINT else np.outer(normal, normal)
        diffs = []
        for _ in range(5):
            x = rng.normal(scale=2.0, size=n)
            e = P @ (x[POS] - o)
            separate = quad(x, W_goal, x_goal) + w_obs * float(e @ N @ e)
            combined = quad(x, terms.stage_weight(t), terms.x_ref[t])
            diffs.append(combined - separate)
            if along is not None:
                step = x.copy()
                step[POS] += 0.7 * along
                np.testing.assert_allclose(
                    quad(step, terms.stage_weight(t), terms.x_ref[t]) - combined,
                    quad(step, W_goal, x_goal) - quad(x, W_goal, x_goal), atol=1e-8)
        np.testing.assert_allclose(diffs, diffs[0], atol=1e-8 * max(1.0, abs(diffs[0])))


def test_surface_attraction_matches_point_attraction_at_the_plan():
    """Same value and gradient at the linearisation point; no pull along the surface."""
    Q = diag_Q(q_pos=2.0)
    pts = np.array([[0.0, 0.0, -1.0]])
    prev = np.zeros((3, n))
    prev[:, POS] = [0.3, 0.4, -1.0]
    goal = np.array([3.0, -1.0, -1.0])
    t_point, t_surf = (TacticalCost(Q, Q, TacticalWeights(w_obs=1.5, attraction=a), pts)
                       .terms(np.zeros(n), goal, 3, previous_x=prev) for a in Attraction)

    def value_and_gradient(terms, p):
        x = np.zeros(n)
        x[POS] = p
        W, e = terms.stage_weight(0), x - terms.x_ref[0]
        return float(e @ W @ e), (2.0 * W @ e)[POS]

    p0 = prev[0, POS]
    (v1, g1), (v2, g2) = value_and_gradient(t_point, p0), value_and_gradient(t_surf, p0)
    np.testing.assert_allclose(g1, g2, atol=1e-12)
    # Values differ only by the constants each combination dropped: compare differences.
    p1 = p0 + np.array([0.04, -0.03, 0.0])  # a step along the wall's tangent plane
    dv_point = value_and_gradient(t_point, p1)[0] - v1
    dv_surf = value_and_gradient(t_surf, p1)[0] - v2
    # Along the tangent the surface form adds no curvature from the attraction: only the goal's.
    step = p1 - p0
    assert dv_point - dv_surf == pytest.approx(1.5 * float(step @ step), rel=1e-9)


def test_isotropic_minimizer_is_the_weighted_mean_of_goal_and_obstacle():
    q, w = 4.0, 1.0
    pts = np.array([[0.0, 1.0, -1.0]])
    cost = TacticalCost(diag_Q(q_pos=q), diag_Q(q_pos=q), TacticalWeights(w_obs=w), pts)
    goal = np.array([2.0, 1.0, -1.0])
    terms = cost.terms(np.zeros(n), goal, 3)
    expected = (q * goal + w * pts[0]) / (q + w)
    np.testing.assert_allclose(terms.x_ref[:, POS], np.broadcast_to(expected, (3, 3)))
    np.testing.assert_allclose(terms.x_ref[:, 6:], 0.0)  # velocity, rates: still the goal's zero


def test_capped_goal_pull_has_bounded_gradient_and_is_plain_within_gamma():
    q, gamma, T = 3.0, 0.5, 40
    Q = diag_Q(q_pos=q)
    cost = TacticalCost(Q, Q, TacticalWeights(gamma=gamma))
    goal = np.zeros(3)
    rng = np.random.default_rng(2)
    prev = np.zeros((T, n))
    direction = rng.normal(size=(T, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = np.linspace(0.01, 5.0, T)
    prev[:, POS] = direction * radius[:, None]
    terms = cost.terms(np.zeros(n), goal, T, previous_x=prev)
    e = terms.plan_pos_ned - goal
    r = np.linalg.norm(e, axis=1)
    for t in range(T):
        W = terms.stage_weight(t)
        grad = 2.0 * W[POS, POS] @ e[t]
        if r[t] < gamma:
            np.testing.assert_allclose(W, Q)  # the plain quadratic, untouched
            np.testing.assert_allclose(grad, 2.0 * q * e[t])
        else:
            # Capped magnitude 2 q gamma, pointing along the error.
            assert np.linalg.norm(grad) == pytest.approx(2.0 * q * gamma, rel=1e-12)
            np.testing.assert_allclose(grad / np.linalg.norm(grad), e[t] / r[t], atol=1e-12)
            # Velocity and attitude weights are not capped.
            np.testing.assert_allclose(np.diag(W)[3:], np.diag(Q)[3:])
        assert np.linalg.norm(grad) <= 2.0 * q * gamma * (1 + 1e-12)


def test_reweighting_is_a_tangent_majorizer_of_the_huber_cost():
    q, gamma = 2.0, 0.4
    Q = diag_Q(q_pos=q)
    cost = TacticalCost(Q, Q, TacticalWeights(gamma=gamma))
    rng = np.random.default_rng(3)
    for _ in range(20):
        e0 = rng.normal(size=3) * rng.uniform(0.1, 4.0)
        prev = np.zeros((2, n))
        prev[:, POS] = e0
        s = cost.terms(np.zeros(n), np.zeros(3), 2, previous_x=prev).goal_scale[0]
        # Gradient of the reweighted quadratic at e0 equals the Huber gradient (finite differences).
        h = 1e-6
        fd = np.array([huber_goal_cost(e0 + h * u, q, gamma) - huber_goal_cost(e0 - h * u, q, gamma)
                       for u in np.eye(3)]) / (2 * h)
        np.testing.assert_allclose(2.0 * s * q * e0, fd, rtol=1e-6, atol=1e-6)
        # Majorizer: s q |e|^2 + c >= huber(e) everywhere, equality at e0.
        c = huber_goal_cost(e0, q, gamma) - s * q * float(e0 @ e0)
        for e in rng.normal(size=(50, 3)) * 3.0:
            assert s * q * float(e @ e) + c >= huber_goal_cost(e, q, gamma) - 1e-9


def test_attraction_follows_the_room_walls_and_respects_the_range():
    world = load_world("box_room")
    omap = ObstacleMap.from_world(world, resolution=0.05)
    Q = diag_Q()
    prev = np.zeros((4, n))
    prev[1:, POS] = [[0.3, 1.2, -1.2], [0.3, 1.0, -1.2], [1.2, 1.2, -1.2]]  # shifted: stages 0..2
    terms = TacticalCost(Q, Q, TacticalWeights(w_obs=1.0, attraction_range=0.5), omap).terms(
        np.zeros(n), [1.2, 1.2, -1.2], 4, previous_x=prev)
    # Stages 0 and 1 sit 0.3 m from the x = 0 wall: attracted to it; stages 2 and 3 (the room
    # centre, 1.2 m from every wall) are out of range and keep the plain goal reference.
    np.testing.assert_allclose(terms.obstacle_ned[:2, 0], 0.0)
    np.testing.assert_allclose(terms.obstacle_distance[:2], 0.3, atol=0.03)
    assert np.all(np.isinf(terms.obstacle_distance[2:])) and np.isnan(terms.obstacle_ned[2:]).all()
    np.testing.assert_allclose(terms.x_ref[2:, POS], [[1.2, 1.2, -1.2]] * 2)
    assert np.all(terms.x_ref[:2, 0] < 1.2)  # the combined reference moved toward the wall


def test_the_cost_follows_a_map_changed_directly():
    """A box added to (then removed from) the map itself, not through the stack, attracts (then
    stops attracting): the nearest obstacle is a brute-force minimum over the map's points."""
    omap = ObstacleMap.from_world(load_world("box_room"), resolution=0.05)
    Q = diag_Q()
    cost = TacticalCost(Q, Q, TacticalWeights(w_obs=1.0, attraction_range=0.6), omap)
    x0 = np.zeros(n)
    x0[POS] = [1.2, 1.2, -1.2]  # the room centre: every wall 1.2 m away, out of range
    goal = [1.2, 1.2, -1.2]

    def brute(points):
        d = np.linalg.norm(points - x0[POS], axis=1)
        return d.min(), points[d.argmin()]

    assert np.isinf(cost.terms(x0, goal, 3).obstacle_distance).all()
    version = omap.version
    box = sample_box_surface([1.5, 1.0, -1.4], [1.7, 1.4, -1.0], 0.05)
    omap.add_points(box)
    assert omap.version > version
    terms = cost.terms(x0, goal, 3)
    d, p = brute(omap.points)
    np.testing.assert_allclose(terms.obstacle_distance, d)
    np.testing.assert_allclose(terms.obstacle_ned, np.broadcast_to(p, (3, 3)))
    omap.remove_points_in_box([1.45, 0.95, -1.45], [1.75, 1.45, -0.95])
    assert np.isinf(cost.terms(x0, goal, 3).obstacle_distance).all()


def test_moving_reference_and_first_tick():
    Q = diag_Q()
    cost = TacticalCost(Q, Q, TacticalWeights())
    T = 5
    goal = np.linspace([0, 0, -1], [1, 2, -1], T)
    x0 = np.arange(n, dtype=float)
    terms = cost.terms(x0, goal, T)
    np.testing.assert_allclose(terms.x_ref[:, POS], goal)
    np.testing.assert_allclose(terms.plan_pos_ned, np.broadcast_to(x0[POS], (T, 3)))
    assert terms.Q.shape == (T - 1, n, n) and terms.Qf.shape == (n, n)


@pytest.mark.parametrize("attraction", list(Attraction), ids=lambda a: a.value)
def test_across_the_plan_the_attraction_never_pulls_along_the_reference(attraction):
    """With ``across`` each stage's attraction is w (p - o)' P N P (p - o), P = I - u u' for a
    reference travelling along u (here a straight line at an uneven pace); moving a state along
    u changes the stage's cost exactly as the goal term alone does."""
    rng = np.random.default_rng(3)
    Q, T, w_obs = diag_Q(), 8, 2.0
    u = np.array([2.0, -1.0, 0.5]) / np.linalg.norm([2.0, -1.0, 0.5])
    s = np.cumsum(rng.uniform(0.05, 0.3, T))  # accelerating and slowing down
    goal = np.array([0.5, 1.0, -1.0]) + s[:, None] * u
    pts = rng.uniform(-3, 3, size=(40, 3))
    prev = rng.normal(size=(T, n))
    weights = TacticalWeights(w_obs=w_obs, attraction=attraction, across=True)
    terms = TacticalCost(Q, 3.0 * Q, weights, pts).terms(np.zeros(n), goal, T, previous_x=prev)
    P = np.eye(3) - np.outer(u, u)
    plan = shift_plan(prev)[:, POS]
    assert_goal_plus_attraction(terms, Q, goal, plan, w_obs, attraction, P, rng, along=u)


def test_across_a_reference_that_does_not_move_is_the_thesis_attraction():
    rng = np.random.default_rng(4)
    Q, T = diag_Q(), 5
    pts = rng.uniform(-3, 3, size=(30, 3))
    prev = rng.normal(size=(T, n))
    goal = np.array([0.2, -0.4, -1.0])
    full, across = (TacticalCost(Q, Q, TacticalWeights(w_obs=2.0, across=a), pts)
                    .terms(np.zeros(n), goal, T, previous_x=prev) for a in (False, True))
    np.testing.assert_allclose(across.Q, full.Q)
    np.testing.assert_allclose(across.x_ref, full.x_ref)


def test_bad_inputs_are_named():
    Q = diag_Q()
    with pytest.raises(InvalidInputError, match="w_obs"):
        TacticalWeights(w_obs=-1.0)
    with pytest.raises(InvalidInputError, match="gamma"):
        TacticalWeights(gamma=0.0)
    with pytest.raises(InvalidInputError, match="attraction_range"):
        TacticalWeights(attraction_range=float("nan"))
    with pytest.raises(InvalidInputError, match="Qf"):
        TacticalCost(Q, -Q, TacticalWeights())
    with pytest.raises(InvalidInputError, match="weights"):
        TacticalCost(Q, Q, {"w_obs": 1.0})
    cost = TacticalCost(Q, Q, TacticalWeights())
    with pytest.raises(InvalidInputError, match="goal_ned"):
        cost.terms(np.zeros(n), np.zeros((4, 3)), 5)
    with pytest.raises(InvalidInputError, match="previous_x"):
        cost.terms(np.zeros(n), np.zeros(3), 5, previous_x=np.zeros((4, n)))
    with pytest.raises(InvalidInputError, match="x0"):
        cost.terms(np.full(n, np.nan), np.zeros(3), 5)


# ---------------------------------------------------------------- the exact reference controller
# (guidance.fmpc.reference_mpc: what the tactical cost's problems are checked against)
from guidance.fmpc import SolveStatus  # noqa: E402
from guidance.fmpc.examples import random_quadrotor_problem  # noqa: E402
from guidance.fmpc.reference import solve_clarabel  # noqa: E402
from guidance.fmpc.reference_mpc import ExactMPC, QpBackend  # noqa: E402

# Every backend is run at the same tight tolerance here: the test checks each adapter's form of
# the QP, where a wrong row or sign moves the answer by O(1); OSQP's default 1e-5 is a speed
# setting for the benchmark and would leave only a loose bound (below).
EPS = 1e-9


def reference(problem, x0, backend):
    """The optimum from a solver other than ``backend``, through its own conversion of the QP.

    Clarabel (``solve_clarabel`` at 1e-10) for every backend but Clarabel, which is checked
    against PIQP at 1e-10 (proximal interior point, the rows split its own way).
    """
    if backend is QpBackend.CLARABEL:
        sol = ExactMPC(problem, QpBackend.PIQP, eps=1e-10).solve(x0)
        return sol.u, problem.cost(x0, sol.u, sol.x), 1e-10
    ref = solve_clarabel(problem.to_qp(x0))
    return ref.u, ref.cost, 1e-10


def condensed_condition(problem):
    """cond(H) of the cost's Hessian in the inputs alone (states eliminated by the dynamics).

    x = S u + (terms of x0 and w), so H = S' Q S + R over the stacked u. A solver stopping at a
    relative KKT residual eps leaves a relative error of at most cond(H) eps in u (perturbation
    of the linear system of the optimality conditions; with an active set the Hessian
    restricted to its null space has eigenvalues inside H's, so no larger a condition number).
    """
    T, n, m = problem.T, problem.n, problem.m
    S = np.zeros((T * n, T * m))
    for t in range(T):
        for k in range(t + 1):
            S[t * n:(t + 1) * n, k * m:(k + 1) * m] = (
                np.linalg.matrix_power(problem.A, t - k) @ problem.B)
    Qs, Rs = problem.Q_stages()[1:], problem.R_stages()
    Qbig = np.zeros((T * n, T * n))
    Rbig = np.zeros((T * m, T * m))
    for t in range(T):
        Qbig[t * n:(t + 1) * n, t * n:(t + 1) * n] = Qs[t]
        Rbig[t * m:(t + 1) * m, t * m:(t + 1) * m] = Rs[t]
    ev = np.linalg.eigvalsh(S.T @ Qbig @ S + Rbig)
    return ev[-1] / ev[0]


def feasibility_bound(qp, eps):
    """Largest row violation a solver stopped at tolerance eps may leave.

    Clarabel and PIQP stop at |A z + s - b| <= eps max(1, |b| + |z| + |s|) (inf norms), OSQP at
    eps_abs + eps_rel max(|A z|, |y|), DAQP at an absolute primal_tol: all within
    eps (1 + |b| + |A z| + |z|), |b| the finite bounds, z the optimum (Clarabel's, for scale).
    """
    z = solve_clarabel(qp).v
    b = np.concatenate([qp.u[np.isfinite(qp.u)], qp.l[np.isfinite(qp.l)]])
    return eps * (1 + np.abs(b).max() + np.abs(qp.A @ z).max() + np.abs(z).max())


@pytest.mark.parametrize("soft", [None, 0.2], ids=["hard", "soft"])
@pytest.mark.parametrize("backend", list(QpBackend), ids=lambda b: b.value)
def test_every_backend_solves_the_exact_qp(backend, soft):
    for seed in (0, 1):
        problem, x0 = random_quadrotor_problem(seed, T=10, soft_margin=soft)
        qp = problem.to_qp(x0)
        u_ref, J_ref, eps_ref = reference(problem, x0, backend)
        sol = ExactMPC(problem, backend, eps=EPS).solve(x0)
        # Both answers are within cond(H) eps of the optimum (relative, over the whole sequence).
        rel = condensed_condition(problem) * (EPS + eps_ref)
        assert np.linalg.norm(sol.u - u_ref) <= rel * np.linalg.norm(u_ref)
        assert sol.status.usable
        row = feasibility_bound(qp, EPS)
        assert sol.residual_primal <= np.sqrt(qp.A.shape[0]) * row  # a 2-norm over the rows
        # The plan meets the dynamics (rebuilt from A, B, w, not from the QP's rows).
        xs = np.vstack([x0, sol.x])
        dyn = xs[1:] - (xs[:-1] @ problem.A.T + sol.u @ problem.B.T + problem.w)
        assert np.abs(dyn).max() <= row
        # Its cost is the optimum's: J is quadratic in u, so a relative error e in u moves J by
        # at most about 2 e relative (first order), and the references' costs differ as little.
        J = problem.cost(x0, sol.u, sol.x)
        assert J == pytest.approx(J_ref, rel=2 * rel)


@pytest.mark.parametrize("backend", list(QpBackend), ids=lambda b: b.value)
def test_updated_solver_matches_a_fresh_one(backend):
    """New references and a new x0 go through the backend's update path, same answer."""
    problem, x0 = random_quadrotor_problem(3, T=12)
    ctrl = ExactMPC(problem, backend, eps=EPS)
    ctrl.solve(x0)
    moved = problem.replace(x_ref=problem.x_ref + 0.3, Q=2.0 * problem.Q)
    x1 = x0 + 0.01
    warm = ctrl.solve(x1, moved)
    fresh = ExactMPC(moved, backend, eps=EPS).solve(x1)
    # Two solves, each within cond(H) EPS of the optimum (see test_every_backend_solves...).
    rel = 2 * condensed_condition(moved) * EPS
    assert np.linalg.norm(warm.u - fresh.u) <= rel * np.linalg.norm(fresh.u)


def test_tactical_problem_through_the_exact_controller():
    """apply() yields a problem whose optimum minimises goal + attraction (checked by its cost)."""
    problem, x0 = random_quadrotor_problem(4, T=8)
    pts = np.random.default_rng(4).uniform(-3, 3, size=(30, 3)) + x0[POS]
    cost = TacticalCost(problem.Q, problem.Qf, TacticalWeights(w_obs=1.0, gamma=0.5), pts)
    goal = problem.x_ref[0, POS]
    tactical, terms = cost.apply(problem, x0, goal)
    sol = ExactMPC(tactical).solve(x0)

    def separate(u, x):  # goal term (reweighted) + attraction + inputs, without combining
        J = 0.0
        for t in range(problem.T):
            W = terms.stage_weight(t)
            e = x[t].copy()
            e[POS] -= goal
            J += float(e @ (W - 1.0 * np.pad(np.eye(3), ((0, n - 3), (0, n - 3)))) @ e)
            J += float(np.sum((x[t, POS] - terms.obstacle_ned[t]) ** 2))
            du = u[t] - problem.u_ref[t]
            J += float(du @ problem.R_stages()[t] @ du)
        return J

    # Perturbing the optimum along feasible directions never lowers the separate-terms cost
    # (same minimiser): compare against plans that are the optimum blended with a feasible one.
    other = ExactMPC(problem).solve(x0)
    J_opt = separate(sol.u, sol.x)
    for lam in (0.05, 0.2, 0.5):
        u_mix = (1 - lam) * sol.u + lam * other.u
        x_mix = (1 - lam) * sol.x + lam * other.x
        assert separate(u_mix, x_mix) >= J_opt - 1e-6 * abs(J_opt)


@pytest.mark.parametrize("backend", list(QpBackend), ids=lambda b: b.value)
def test_infeasible_problem_is_a_status_not_a_crash(backend):
    problem, x0 = random_quadrotor_problem(0, T=5)
    # Contradictory thrust rows: u1 <= -30 N and u1 >= -20 N at every stage.
    Fu = np.vstack([problem.Fu, [[1.0, 0, 0, 0], [-1.0, 0, 0, 0]]])
    Fx = np.vstack([problem.Fx, np.zeros((2, n))])
    bad = problem.replace(Fx=Fx, Fu=Fu, f=np.r_[problem.f, -30.0, -20.0])
    sol = ExactMPC(bad, backend).solve(x0)
    assert sol.status is SolveStatus.INFEASIBLE and not sol.status.usable
    assert sol.residual_primal > 1.0  # the answer really violates the rows


def test_exact_controller_bad_input():
    problem, x0 = random_quadrotor_problem(0, T=5)
    with pytest.raises(InvalidInputError, match="backend"):
        ExactMPC(problem, "gurobi")
    with pytest.raises(InvalidInputError, match="problem"):
        ExactMPC("not a problem")
    with pytest.raises(InvalidInputError, match="eps"):
        ExactMPC(problem, eps=0.0)
    with pytest.raises(InvalidInputError, match="max_iter"):
        ExactMPC(problem, max_iter=0)
    ctrl = ExactMPC(problem)
    with pytest.raises(InvalidInputError, match="x0"):
        ctrl.solve(np.zeros(3))
    other, _ = random_quadrotor_problem(0, T=6)
    with pytest.raises(InvalidInputError, match="problem"):
        ctrl.solve(x0, other)
