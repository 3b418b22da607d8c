"""The fast MPC's kernel structures: built by name, carried whole, read back by name."""

import dataclasses

import numpy as np
import pytest

from common.structs import StructFieldError, build
from guidance.errors import InvalidInputError
from guidance.fmpc import FastMPC, layout
from guidance.fmpc.diagnostics import newton_system, primal_dual_system
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.newton import newton_solve, solve_from
from guidance.fmpc.solver import FastMpcSettings
from guidance.fmpc.start import pull_inside, shift_plan


@pytest.fixture(scope="module", params=[True, False], ids=["primal_dual", "barrier"])
def flown(request):
    """A solver after a few closed-loop ticks of a soft-row problem (warm start in place)."""
    problem, x0 = random_quadrotor_problem(2, T=8, soft_margin=0.3)
    solver = FastMPC(problem, primal_dual=request.param)
    x = x0.copy()
    for _ in range(4):
        sol = solver.solve(x)
        x = problem.A @ x + problem.B @ sol.u[0] + problem.w
    return problem, solver, x


def test_the_plain_transport_keeps_every_field_of_the_data(flown):
    """newton_data rebuilds NewtonData inside numba from plain_data's tuples: each field of the
    rebuilt copy is the very array of the Python one (a swap would show here)."""
    _, solver, _ = flown
    data = solver._data
    carried = layout.newton_data(*layout.plain_data(data))
    for group in ("cost", "dyn", "hard", "soft"):
        ours, theirs = getattr(data, group), getattr(carried, group)
        assert type(theirs) is type(ours)
        for name in ours._fields:
            a, b = getattr(ours, name), getattr(theirs, name)
            assert np.shares_memory(a, b) and a.shape == b.shape, f"{group}.{name}"
    assert (carried.weight, carried.rho) == (data.weight, data.rho)


def test_the_structures_of_a_problem_meet_their_layouts(flown):
    """cost_rows and the solver build their structures unchecked (per tick): they must pass
    build's checks all the same."""
    _, solver, _ = flown
    data = solver._data
    for group in (data.cost, data.dyn, data.hard, data.soft):
        checked = build(type(group), group._asdict())
        assert all(a is b for a, b in zip(checked, group, strict=True))
    assert build(layout.NewtonData, data._asdict()) is not None


def test_the_workspace_has_the_documented_shapes():
    n, m, T, L, Ls = 5, 2, 4, 3, 6
    ws = layout.workspace(n, m, T, L, Ls)
    nz = n + m
    want = {"rd": (T + 1, nz), "rp": (T, n), "s": (T + 1, L), "ss": (T + 1, Ls),
            "Phi": (T + 1, nz, nz), "Ps": (T + 1, n, n), "Ks": (T, m, n), "Lw": (T, m, m),
            "dY": (T + 1, nz), "dnu": (T, n), "h": (T + 1, L), "Y0": (T + 1, nz)}
    for name, shape in want.items():
        assert getattr(ws, name).shape == shape, name
    with pytest.raises(StructFieldError, match="missing fields \\['dnu'\\]"):
        build(layout.Workspace, {k: v for k, v in ws._asdict().items() if k != "dnu"})


def test_one_entry_call_equals_the_steps_called_by_name(flown):
    """solve_from (the start, the pull inside, the Newton loop in one call, data carried)
    gives bit for bit what the three kernels give called one by one with the structures."""
    problem, solver, x = flown
    s = solver.settings
    if s.primal_dual:
        pytest.skip("the kernels by name below are the barrier's")
    Y0, nu0 = solver._Y.copy(), solver._nu.copy()
    kappas, budgets = solver._warm_schedule
    Y, nu = Y0.copy(), nu0.copy()
    relaxed, out, _ = solve_from(Y, nu, x, True, solver._data_plain, solver._statics_box, kappas,
                              budgets, np.inf)
    Yb, nub = Y0.copy(), nu0.copy()
    data = solver._data
    shift_plan(Yb, nub, data.dyn, x)
    work = data.hard._replace(h=data.hard.h.copy())
    relaxed_b = pull_inside(Yb, work, problem.n, s.interior_margin, s.sweeps)
    ws = layout.workspace(problem.n, problem.m, problem.T, work.h.shape[1],
                          data.soft.h.shape[1])
    out_b = newton_solve(Yb, nub, data._replace(hard=work), solver._warm_schedule,
                         solver._newton_settings, np.inf, ws)
    assert relaxed == relaxed_b
    np.testing.assert_array_equal(Y, Yb)
    np.testing.assert_array_equal(nu, nub)
    assert out == out_b


def test_the_outcome_read_by_name_is_the_residual_of_the_plan(flown):
    """NewtonOutcome's residuals, by name, against the plan's own residuals computed apart:
    r_p from the dynamics, r~_d from the dense Newton system at the returned iterate."""
    problem, solver, x = flown
    sol = solver.solve(x)
    assert sol.n_relaxed == 0
    xs = np.vstack([x, sol.x])
    r_p = xs[1:] - (xs[:-1] @ problem.A.T + sol.u @ problem.B.T + problem.w)
    assert sol.residual_primal == pytest.approx(np.linalg.norm(r_p), rel=1e-6, abs=1e-12)
    if solver.settings.primal_dual:
        ws, active = solver._ws, solver._data.hard.nnz > 0
        pd = primal_dual_system(solver, x, sol.u, sol.x, solver._nu, ws.sv[active],
                                ws.lam[active], sol.kappa)
        r_d = np.concatenate([pd.r_d, pd.r_i, pd.r_c])
    else:
        r_d = newton_system(solver, x, sol.u, sol.x, solver._nu, sol.kappa).r_d
    assert sol.residual_dual == pytest.approx(np.linalg.norm(r_d), rel=1e-6, abs=1e-12)
    assert 0 < sol.iterations <= solver.settings.iterations


def test_settings_object_and_keywords_build_the_same_solver():
    problem, x0 = random_quadrotor_problem(3, T=6)
    settings = FastMpcSettings(kappa=1e-4, iterations=8, restart_ratio=6.0)
    a = FastMPC(problem, settings)
    b = FastMPC(problem, kappa=1e-4, iterations=8, restart_ratio=6.0)
    c = FastMPC(problem, FastMpcSettings(kappa=1e-4), iterations=8, restart_ratio=6.0)
    assert a.settings == b.settings == c.settings
    sa, sb = a.solve(x0), b.solve(x0)
    np.testing.assert_array_equal(sa.u, sb.u)
    assert FastMPC(problem).settings == FastMpcSettings()  # one source of the defaults


def test_settings_mistakes_are_named():
    problem, _ = random_quadrotor_problem(3, T=6)
    with pytest.raises(InvalidInputError, match="unknown settings \\['kapa'\\]"):
        FastMPC(problem, kapa=1e-4)
    with pytest.raises(InvalidInputError, match="settings: expected a FastMpcSettings"):
        FastMPC(problem, {"kappa": 1e-4})
    with pytest.raises(InvalidInputError, match="iterations"):
        FastMpcSettings(iterations=2.5)
    with pytest.raises(InvalidInputError, match="warm_decades"):
        dataclasses.replace(FastMpcSettings(), warm_decades=5)
