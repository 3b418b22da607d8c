"""FastMPC's per-tick data path: a problem whose references alone changed is refolded in place
(``layout.refresh_references``), not rebuilt; it must give what a full reload gives, and g must
be the stacked QP's (guidance.fmpc.qp, built apart from the kernel layout)."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.fmpc import FastMPC
from guidance.fmpc.examples import random_quadrotor_problem

TICKS = 30


def moving_references(problem, rng):
    """New x_ref, u_ref, q, r each call: a goal wandering around the problem's, hover nudged."""
    T, n, m = problem.T, problem.n, problem.m
    x_ref = problem.x_ref + rng.normal(scale=0.3, size=(T, n)) * (np.arange(n) < 3)
    u_ref = problem.u_ref + rng.normal(scale=0.05, size=(T, m))
    return {"x_ref": x_ref, "u_ref": u_ref, "q": rng.normal(scale=0.1, size=(T, n)),
            "r": rng.normal(scale=0.01, size=(T, m))}


@pytest.mark.parametrize("soft_margin", [None, 0.3])
def test_new_references_each_tick_fly_as_a_full_reload_does(soft_margin):
    """Two solvers on the same loop, references new every tick: one is handed them alone (the
    in-place refold), the other each tick a problem with a fresh copy of A as well (every
    structure rebuilt). Plans, statuses and step counts are the same bit for bit."""
    problem, x0 = random_quadrotor_problem(3, T=12, soft_margin=soft_margin)
    fast, full = FastMPC(problem), FastMPC(problem)
    data = fast._data
    rng = np.random.default_rng(0)
    x = x0.copy()
    for _ in range(TICKS):
        refs = moving_references(problem, rng)
        a = fast.solve(x, problem.replace(**refs))
        b = full.solve(x, problem.replace(A=problem.A.copy(), **refs))
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.x, b.x)
        assert (a.status, a.iterations, a.restarted) == (b.status, b.iterations, b.restarted)
        x = problem.A @ x + problem.B @ a.u[0] + problem.w
    assert fast._data is data  # refolded in place, never rebuilt
    assert full._data is not data and full._dyn is not fast._dyn  # the full reload rebuilt


def test_the_refolded_gradient_is_the_stacked_qps():
    """After ticks of new references, the solver's g (per stage, references folded in) laid out
    as z = (u_0, x_1, u_1, ..., x_T) equals g of the stacked QP (2.20) of the same problem."""
    problem, x0 = random_quadrotor_problem(1, T=9)
    solver = FastMPC(problem)
    rng = np.random.default_rng(1)
    for _ in range(3):
        p = problem.replace(**moving_references(problem, rng))
        solver.solve(x0, p)
        n, T, nz = p.n, p.T, p.n + p.m
        g = solver._cost.gc.ravel()[n:n + T * nz]
        want = p.stacked(x0).g
        np.testing.assert_allclose(g, want, rtol=1e-13, atol=1e-13 * np.abs(want).max())
        np.testing.assert_array_equal(solver._cost.u_ref, p.u_ref)


def test_a_problem_of_other_dimensions_is_refused_every_time():
    """The fast path compares the loaded problem's fields: a refused problem is never taken
    as the loaded one, so handing it again raises again."""
    problem, x0 = random_quadrotor_problem(0, T=8)
    other, _ = random_quadrotor_problem(0, T=9)
    solver = FastMPC(problem)
    solver.solve(x0)
    for _ in range(2):
        with pytest.raises(InvalidInputError, match="dimensions"):
            solver.solve(x0, other)
    assert solver.solve(x0).status.usable
