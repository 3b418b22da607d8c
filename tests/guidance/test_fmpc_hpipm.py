"""HPIPM through CasADi (the benchmark's structured peer) against Clarabel on the same QP."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.reference_mpc import ExactMPC

casadi = pytest.importorskip("casadi")
if not casadi.has_conic("hpipm"):
    pytest.skip("casadi has no hpipm plugin", allow_module_level=True)

from guidance.fmpc.reference_hpipm import HpipmMPC  # noqa: E402


@pytest.mark.parametrize(("seed", "T"), [(0, 10), (4, 20)])
def test_hpipm_plans_are_clarabels_in_closed_loop(seed, T):
    problem, x0 = random_quadrotor_problem(seed, T=T)
    hp, ex = HpipmMPC(problem, eps=1e-9), ExactMPC(problem, "clarabel", eps=1e-10)
    x = x0.copy()
    for _ in range(10):
        a, b = hp.solve(x), ex.solve(x)
        assert a.status.usable
        scale = np.abs(b.u).max()
        np.testing.assert_allclose(a.u, b.u, atol=1e-6 * scale)
        np.testing.assert_allclose(a.x, b.x, atol=1e-6 * max(1.0, np.abs(b.x).max()))
        assert a.residual_primal < 1e-8
        x = problem.A @ x + problem.B @ b.u[0] + problem.w


def test_soft_rows_are_refused_by_name():
    problem, _ = random_quadrotor_problem(0, T=5, soft_margin=0.2)
    with pytest.raises(InvalidInputError, match="soft"):
        HpipmMPC(problem)
