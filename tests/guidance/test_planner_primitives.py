"""Primitives: the integrator chain is exact, the lattice keys are exact, the limits hold."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import ControlSpace, Limits, PlannerConfig, make_graph, make_primitives, plan
from guidance.planner.primitives import evaluate, lattice_step, lattice_unstep, start_step


def test_chain_derivatives_match_the_held_input():
    rng = np.random.default_rng(0)
    p0, v0, a0, j = rng.normal(size=(4, 3))
    t = np.linspace(0.0, 0.5, 101)
    p, v, a = evaluate(p0, v0, a0, j, t)
    h = 1e-6
    pp, vp, ap = evaluate(p0, v0, a0, j, t + h)
    np.testing.assert_allclose((pp - p) / h, v, atol=1e-5)
    np.testing.assert_allclose((vp - v) / h, a, atol=1e-5)
    np.testing.assert_allclose((ap - a) / h, np.broadcast_to(j, a.shape), atol=1e-5)


@pytest.mark.parametrize("control", [ControlSpace.ACC, ControlSpace.JRK])
def test_lattice_step_is_the_exact_primitive_end_and_unstep_inverts_it(control):
    prims = make_primitives(control, Limits(v_max=3.0, a_max=2.0, j_max=4.0), tau=0.5)
    rng = np.random.default_rng(1)
    for _ in range(20):
        kp, kv, ka = rng.integers(-5, 6, size=(3, 3))
        if control is ControlSpace.ACC:
            ka = np.zeros(3, int)
        m = rng.integers(len(prims.k_u))
        ku, u = prims.k_u[m], prims.u[m]
        p, v, a = prims.dp * kp, prims.dv * kv, prims.da * ka
        if control is ControlSpace.ACC:
            p1, v1, a1 = evaluate(p, v, u, np.zeros(3), [prims.tau])
            a1 = np.zeros((1, 3))
        else:
            p1, v1, a1 = evaluate(p, v, a, u, [prims.tau])
        kp1, kv1, ka1 = lattice_step(prims, kp, kv, ka, ku)
        np.testing.assert_allclose(p1[0], prims.dp * kp1, atol=1e-12)
        np.testing.assert_allclose(v1[0], prims.dv * kv1, atol=1e-12)
        np.testing.assert_allclose(a1[0], prims.da * ka1, atol=1e-12)
        back = lattice_unstep(prims, kp1, kv1, ka1, ku)
        for x, y in zip(back, (kp, kv, ka), strict=True):
            np.testing.assert_array_equal(x, y)


def test_moving_start_lands_on_one_lattice_within_the_limits():
    prims = make_primitives(ControlSpace.ACC, Limits(a_max=2.0), tau=0.5)
    p0, v0 = np.array([1.0, 2.0, -1.0]), np.array([0.73, -0.41, 0.2])
    st = start_step(prims, p0, v0)
    assert not st.on_lattice and len(st.u) >= 8
    assert np.all(np.abs(st.u) <= prims.limits.a_max + 1e-12)
    for u, kp, kv in zip(st.u, st.k_p, st.k_v, strict=True):
        p1, v1, _ = evaluate(p0, v0, u, np.zeros(3), [prims.tau])
        np.testing.assert_allclose(p1[0], st.anchor + prims.dp * kp, atol=1e-12)
        np.testing.assert_allclose(v1[0], prims.dv * kv, atol=1e-12)


def test_every_valid_edge_obeys_the_limits():
    omap = ObstacleMap(np.zeros((0, 3)), [0, 0, -3], [8, 8, 0], resolution=0.1)
    lim = Limits(v_max=2.0, a_max=2.0)
    graph = make_graph(omap, [4, 4, -1.5], [7, 7, -1.5], PlannerConfig(limits=lim))
    rng = np.random.default_rng(2)
    t = np.linspace(0, graph.prims.tau, 50)
    checked = 0
    frontier = [graph.start_key]
    while frontier and checked < 300:
        key = frontier.pop(rng.integers(len(frontier)))
        keys, _, _, _, idx = graph.successors(key)
        p, v, a = graph.state(key)
        for i in idx:
            u = graph.inputs(key)[i]
            _, vs, _ = evaluate(p, v, u, np.zeros(3), t)
            assert np.all(np.linalg.norm(vs, axis=1) <= lim.v_max + 1e-9)
            assert np.all(np.abs(u) <= lim.a_max + 1e-12)
            checked += 1
        frontier.extend(keys[:5])
        # and the invalid ones are exactly those that break a limit or leave the room
        valid = graph.expand(key)[0]
        for i, u in enumerate(graph.inputs(key)):
            ps, vs, _ = evaluate(p, v, u, np.zeros(3), t)
            ok = np.all(np.linalg.norm(vs, axis=1) <= lim.v_max + 1e-9) and np.all(omap.is_free(ps))
            assert bool(valid[i]) == ok
    assert checked >= 300


def test_bad_primitive_arguments_are_named():
    with pytest.raises(InvalidInputError, match="tau"):
        make_primitives(tau=0.0)
    with pytest.raises(InvalidInputError, match="n_per_axis"):
        make_primitives(n_per_axis=4)
    with pytest.raises(InvalidInputError, match="v_max"):
        Limits(v_max=-1.0)
    prims = make_primitives(ControlSpace.JRK, Limits(j_max=4.0), tau=0.5)
    with pytest.raises(InvalidInputError, match="JRK"):
        start_step(prims, np.zeros(3), [0.3, 0, 0])


def test_jerk_lattice_plan_is_smooth_and_within_limits():
    omap = ObstacleMap(np.zeros((0, 3)), [0, 0, -1], [3, 2, 0], resolution=0.1)
    lim = Limits(v_max=1.5, a_max=1.0, j_max=2.0)
    cfg = PlannerConfig(
        control=ControlSpace.JRK,
        limits=lim,
        tau=0.5,
        epsilon=3.0,
        goal_tol_p=0.3,
        goal_tol_v=0.2,
        box_min=(0, 0, -0.55),
        box_max=(3, 2, -0.45),
    )
    res = plan(omap, [0.5, 1.0, -0.5], [2.3, 1.0, -0.5], cfg)
    assert res.ok
    tr = res.trajectory
    for seg in tr.segments[1:]:
        before, after = tr.sample([seg.t0 - 1e-9]), tr.sample([seg.t0 + 1e-9])
        for x, y in zip(before, after, strict=True):  # p, v and a are all continuous
            np.testing.assert_allclose(x, y, atol=1e-7)
    _, v, a = tr.sample(tr.times(0.01))
    assert np.all(np.linalg.norm(v, axis=1) <= lim.v_max + 1e-9)
    assert np.all(np.abs(a) <= lim.a_max + 1e-9)
    assert all(np.all(np.abs(s.j) <= lim.j_max + 1e-12) for s in tr.segments)
