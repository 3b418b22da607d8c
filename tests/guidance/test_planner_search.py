"""A* on the lattice: optimal against brute-force Dijkstra; typed failures; thin walls."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import (
    CoverCost,
    HeuristicKind,
    Limits,
    PlannerConfig,
    PlanStatus,
    make_graph,
    plan,
)
from guidance.planner.astar import astar
from guidance.planner.kernels import COVER_SAMPLES
from tests.guidance.brute_force import dijkstra


def trapezoid_weights(n_samples: int, tau: float) -> np.ndarray:
    """The trapezoid rule over one primitive's samples (6.12), written out here: dt, ends halved."""
    dt = tau / (n_samples - 1)
    w = np.full(n_samples, dt)
    w[0] = w[-1] = dt / 2.0
    return w


# A 4 x 3 m room, one slab of 1 m wide box in the middle; the search is held in a thin
# horizontal slab (flight box) so the lattice is effectively 2-D and brute force is cheap.
LO, HI = np.array([0.0, 0.0, -1.0]), np.array([4.0, 3.0, 0.0])
BOX = (np.array([1.8, 0.6, -1.0]), np.array([2.2, 2.0, 0.0]))
SLAB = dict(box_min=(0.0, 0.0, -0.55), box_max=(4.0, 3.0, -0.45))
START, GOAL = np.array([0.6, 1.5, -0.5]), np.array([3.4, 1.5, -0.5])


def small_map(extra=()):
    boxes = [BOX, *extra]
    pts = np.concatenate([sample_box_surface(lo, hi, 0.05) for lo, hi in boxes])
    return ObstacleMap(pts, LO, HI, resolution=0.1, vehicle_radius=0.2)


def config(**kw):
    base = dict(
        limits=Limits(v_max=1.0, a_max=1.0),
        tau=0.5,
        cost=CoverCost(rho_t=10, rho_c=9, f_max=1.0, d_thr=1.0),
        epsilon=1.0,
        goal_tol_p=0.2,
        **SLAB,
    )
    base.update(kw)
    return PlannerConfig(**base)


@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
def test_astar_is_optimal_against_brute_force_dijkstra(kind):
    omap = small_map()
    cfg = config(heuristic=kind)
    graph = make_graph(omap, START, GOAL, cfg)
    best, settled = dijkstra(graph)
    res = astar(graph, epsilon=1.0)
    assert res.status is PlanStatus.OK
    assert res.cost == pytest.approx(best, rel=1e-12)
    assert res.expansions < settled
    inflated = astar(graph, epsilon=2.0)
    assert best - 1e-9 <= inflated.cost <= 2.0 * best + 1e-9
    assert inflated.expansions <= res.expansions


def test_plan_cost_terms_add_up_to_the_searched_cost():
    omap = small_map()
    res = plan(omap, START, GOAL, config())
    assert res.ok
    c = res.cost
    graph = make_graph(omap, START, GOAL, config())
    assert c.total == pytest.approx(astar(graph).cost, rel=1e-12)
    # (b) = (a) of cost.py: the non-negative form equals the thesis's negated form
    assert c.tactical == pytest.approx(c.total, rel=1e-12)
    # J_c = int F(d(p(t))) dt (6.9) recomputed from the trajectory alone: each segment's
    # polynomial at the (6.12) sample times, the map's interpolated distance (scipy), F of
    # (6.11) written out, trapezoid weights; the planner sums the same samples in its kernel.
    w = config().cost
    j_c = 0.0
    for seg in res.trajectory.segments:
        s = np.linspace(0.0, seg.dt, COVER_SAMPLES)[:, None]
        p = seg.p0 + seg.v0 * s + seg.a0 * s**2 / 2 + seg.j * s**3 / 6
        F = w.f_max * np.maximum(0.0, 1.0 - omap.distance_at(p) / w.d_thr) ** w.k
        j_c += float(trapezoid_weights(COVER_SAMPLES, seg.dt) @ F)
    assert j_c > 0.0  # the plan passes within d_thr of the box: the check is not 0 = 0
    # distance_at interpolates the float32 field in float32: each d is off by <= eps32 d, so
    # (k = 1) each F by <= f_max eps32 (d < d_thr where F > 0), and J_c by <= f_max eps32 T.
    assert w.k == 1.0
    assert abs(c.j_c - j_c) <= w.f_max * np.finfo(np.float32).eps * c.time
    # J_q = int |u|^2 dt: the held input of each segment (the jerk, or the acceleration of an
    # acceleration-input lattice) squared times its duration.
    held = [seg.j if np.any(seg.j) else seg.a0 for seg in res.trajectory.segments]
    j_q = sum(float(u @ u) * seg.dt for u, seg in zip(held, res.trajectory.segments, strict=True))
    assert c.j_q == pytest.approx(j_q, rel=1e-9)
    assert c.time == pytest.approx(res.trajectory.duration)
    end = res.trajectory.end
    assert np.linalg.norm(end - GOAL) <= 0.2 + 1e-9


def test_goal_in_obstacle_out_of_bounds_and_start_in_collision_are_typed():
    omap = small_map()
    inside = (BOX[0] + BOX[1]) / 2
    inside[2] = -0.5
    assert plan(omap, START, inside, config()).status is PlanStatus.GOAL_IN_COLLISION
    assert plan(omap, START, [9.0, 1.0, -0.5], config()).status is PlanStatus.GOAL_OUT_OF_BOUNDS
    assert plan(omap, inside, GOAL, config()).status is PlanStatus.START_IN_COLLISION
    r = plan(omap, START, inside, config())
    assert "collision" in r.message and r.trajectory is None


def test_goal_in_a_closed_box_fails_quickly():
    shell_lo, shell_hi = np.array([2.8, 0.9, -1.0]), np.array([3.9, 2.1, 0.0])
    pts = np.concatenate(
        [sample_box_surface(*BOX, 0.05), sample_box_surface(shell_lo, shell_hi, 0.05)]
    )
    omap = ObstacleMap(pts, LO, HI, resolution=0.1, vehicle_radius=0.2)
    goal = np.array([3.35, 1.5, -0.5])
    aware = plan(omap, START, goal, config(heuristic=HeuristicKind.OBSTACLE_AWARE))
    assert aware.status is PlanStatus.NO_PATH and aware.expansions == 0
    blind = plan(omap, START, goal, config(heuristic=HeuristicKind.EUCLIDEAN, max_expansions=500))
    assert blind.status in (PlanStatus.NO_PATH, PlanStatus.EXPANSION_CAP)
    assert blind.expansions <= 500


def test_time_cap_uses_the_callers_clock():
    omap = small_map()
    ticks = iter(np.arange(0.0, 1e6, 1.0))  # every reading is one second later
    res = plan(
        omap,
        START,
        GOAL,
        config(heuristic=HeuristicKind.EUCLIDEAN, time_budget=0.5),
        now=lambda: float(next(ticks)),
    )
    assert res.status is PlanStatus.TIME_CAP


def test_collision_check_catches_a_thin_wall_between_knots():
    # a 1 cm wall at x = 2.0: fast primitives cross it with their end points clear of it
    wall = np.array(
        [[2.0, y, z] for y in np.arange(0, 3.01, 0.05) for z in np.arange(-1, 0.01, 0.05)]
    )
    omap = ObstacleMap(wall, LO, HI, resolution=0.1, vehicle_radius=0.2)
    cfg = config(limits=Limits(v_max=3.0, a_max=2.0), box_min=None, box_max=None)
    graph = make_graph(omap, [1.2, 1.5, -0.5], [3.0, 1.5, -0.5], cfg, start_v=[2.8, 0, 0])
    valid, keys, *_ = graph.expand(graph.start_key)
    crossing = 0
    for i, u in enumerate(graph.inputs(graph.start_key)):
        p_end = graph.start_p + graph.start_v * 0.5 + u * 0.125
        if p_end[0] > 2.5 and omap.is_free(p_end[None])[0]:
            crossing += 1
            assert not valid[i]
    assert crossing > 0
    res = plan(omap, [1.2, 1.5, -0.5], [3.0, 1.5, -0.5], cfg)
    assert res.status is PlanStatus.NO_PATH  # the wall spans the room


def test_bad_weights_are_rejected_with_the_reason():
    with pytest.raises(InvalidInputError, match="loiter"):
        CoverCost(rho_t=1.0, rho_c=2.0, f_max=1.0)
    with pytest.raises(InvalidInputError, match="epsilon"):
        plan(small_map(), START, GOAL, config(epsilon=0.5))
