"""The well-posed quadratic discrimination: solvers agree, cuts reproduce the full solve."""

import numpy as np
import pytest

from guidance.corridor.discrimination import (
    lift,
    separate_with_cuts,
    solve,
    solve_clarabel,
    solve_cvxpy,
    unpack,
)
from guidance.corridor.ellipsoid import ellipsoid_from_quadratic
from guidance.corridor.pruning import box_points, crop, nearest_first, vehicle_points


def _cloud(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    # Two walls meeting in a corner, with noise: the free space is a corner, not a sphere.
    a = np.column_stack([rng.uniform(-1.5, 1.5, n), np.full(n, 0.7), rng.uniform(-1.5, 1.5, n)])
    b = np.column_stack([np.full(n, -0.5), rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n)])
    return crop(
        np.vstack([a, b]) + rng.normal(scale=0.02, size=(2 * n, 3)),
        np.zeros(3),
        np.full(3, -2.3),
        np.full(3, 2.3),
    ).T


def _normalised(sol):
    e = ellipsoid_from_quadratic(sol.P, sol.q, sol.r)
    return e.centre, e.shape


def test_lift_evaluates_the_quadratic():
    rng = np.random.default_rng(1)
    z = rng.normal(size=10)
    P, q, r = unpack(z)
    y = rng.normal(size=(7, 3))
    np.testing.assert_allclose(
        lift(y) @ z, np.einsum("ki,ij,kj->k", y, P, y) + y @ q + r, atol=1e-12
    )


def test_clarabel_direct_cvxpy_clarabel_and_scs_agree():
    Y = np.vstack([_cloud(2, 40), box_points(-2.25, 2.25)])
    X = vehicle_points(0.2)
    direct = solve_clarabel(X, Y)
    via_cvxpy = solve_cvxpy(X, Y, "CLARABEL")
    scs = solve_cvxpy(X, Y, "SCS", eps_abs=1e-9, eps_rel=1e-9, max_iters=100000)
    assert direct.ok and via_cvxpy.ok and scs.ok
    c0, S0 = _normalised(direct)
    for other in (via_cvxpy, scs):
        c, S = _normalised(other)
        np.testing.assert_allclose(c, c0, atol=2e-3)
        np.testing.assert_allclose(S, S0, atol=2e-3 * np.abs(S0).max())
    # The solution satisfies its constraints and is optimal against a feasible competitor.
    z = np.concatenate(
        [
            [
                direct.P[0, 0],
                direct.P[1, 1],
                direct.P[2, 2],
                direct.P[0, 1],
                direct.P[0, 2],
                direct.P[1, 2],
            ],
            direct.q,
            [direct.r],
        ]
    )
    assert np.all(lift(X) @ z <= -1 + 1e-6) and np.all(lift(Y) @ z >= -1e-6)
    assert np.linalg.eigvalsh(direct.P)[0] >= 0.01 - 1e-7
    d_min = np.linalg.norm(Y, axis=1).min()
    sphere_trace = 3.0 / (d_min**2 - 0.2**2)  # the sphere through the nearest point, feasible
    assert np.trace(direct.P) <= sphere_trace + 1e-6


def test_the_optimum_moves_with_the_points():
    # trace P and the constraints do not change under a translation, so the optimum of the
    # translated problem is the translated ellipsoid (the literal thesis form has no unique
    # optimum).
    Y = np.vstack([_cloud(3, 30), box_points(-2.25, 2.25)])
    X = vehicle_points(0.2)
    shift = np.array([3.0, -1.0, 0.5])
    a = solve_clarabel(X, Y)
    b = solve_clarabel(X + shift, Y + shift)
    ca, Sa = _normalised(a)
    cb, Sb = _normalised(b)
    np.testing.assert_allclose(cb, ca + shift, atol=1e-4)
    np.testing.assert_allclose(Sb, Sa, atol=1e-4 * np.abs(Sa).max())


def test_cuts_reproduce_the_full_solve_and_separate_every_point():
    Y = _cloud(4, 600)
    X, V = vehicle_points(0.2), box_points(-2.25, 2.25)
    cut, rounds = separate_with_cuts(X, Y.T, V, near=nearest_first(Y.T, 16), k_cut=8)
    full = solve_clarabel(X, np.vstack([Y, V]))
    assert cut.ok and full.ok
    z = np.concatenate(
        [
            [cut.P[0, 0], cut.P[1, 1], cut.P[2, 2], cut.P[0, 1], cut.P[0, 2], cut.P[1, 2]],
            cut.q,
            [cut.r],
        ]
    )
    assert np.all(lift(Y) @ z >= -1e-6)
    c0, S0 = _normalised(full)
    c, S = _normalised(cut)
    np.testing.assert_allclose(c, c0, atol=1e-4)
    np.testing.assert_allclose(S, S0, atol=1e-4 * np.abs(S0).max())
    assert rounds >= 1  # 16 points were not enough here: the cuts did the work


def _z(sol):
    """(5.11) z of a solution."""
    P = sol.P
    return np.concatenate([[P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2]], sol.q, [sol.r]])


def test_when_clarabel_fails_scs_solves_the_same_sdp():
    """Clarabel capped at one iteration really fails (MaxIterations); solve() falls back to SCS,
    whose answer is the optimum Clarabel finds uncapped."""
    Y = np.vstack([_cloud(2, 40), box_points(-2.25, 2.25)])
    X = vehicle_points(0.2)
    assert solve_clarabel(X, Y, max_iter=1).status == "MaxIterations"
    fallback = solve(X, Y, clarabel_max_iter=1)
    assert fallback.ok and fallback.solver == "scs"
    ref = solve_clarabel(X, Y)
    # SCS stops at a duality gap of eps_abs + eps_rel (|primal| + |dual|), eps = 1e-7 (solve's
    # setting); Clarabel's default gap is 1e-8 relative: the optimal values trace P agree so.
    t = np.trace(ref.P)
    assert abs(np.trace(fallback.P) - t) <= 1e-7 * (1 + 2 * t) + 1e-8 * t
    # and SCS's answer separates (the cut loop's tolerance, 1e-6) with P >= eps I
    z = _z(fallback)
    assert np.all(lift(X) @ z <= -1 + 1e-6) and np.all(lift(Y) @ z >= -1e-6)
    assert np.linalg.eigvalsh(fallback.P)[0] >= 0.01 - 1e-6


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")  # SCS capped
def test_when_both_solvers_fail_the_reasons_of_both_are_given():
    """SCS capped at one iteration reports "optimal_inaccurate" for an iterate that does not
    separate (P indefinite, points far inside): that is a failure, not an answer."""
    Y = np.vstack([_cloud(2, 40), box_points(-2.25, 2.25)])
    X = vehicle_points(0.2)
    both = solve(X, Y, clarabel_max_iter=1, scs_max_iters=1)
    assert not both.ok and both.solver == "clarabel+scs"
    assert both.status == "clarabel: MaxIterations; scs: optimal_inaccurate"
