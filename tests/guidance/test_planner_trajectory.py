"""Trajectories are continuous; the MPC reference and the replanning policy; tunnel refinement."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import (
    CoverCost,
    Limits,
    PlannerConfig,
    ReplanPolicy,
    ReplanReason,
    Segment,
    Trajectory,
    cover_time,
    plan,
    reference,
    refine,
)
from guidance.planner.follow import plan_time_of

LO, HI = np.array([0.0, 0.0, -1.5]), np.array([6.0, 4.0, 0.0])
BOX = (np.array([2.8, 0.0, -1.5]), np.array([3.2, 2.4, 0.0]))
START, GOAL = np.array([0.8, 1.0, -0.8]), np.array([5.2, 1.0, -0.8])


@pytest.fixture(scope="module")
def planned():
    omap = ObstacleMap(sample_box_surface(*BOX, 0.05), LO, HI, resolution=0.1, vehicle_radius=0.2)
    cfg = PlannerConfig(
        limits=Limits(v_max=1.5, a_max=1.5),
        cost=CoverCost(rho_c=9.0, d_thr=1.0),
        epsilon=2.0,
        goal_tol_p=0.25,
    )
    res = plan(omap, START, GOAL, cfg)
    assert res.ok
    return omap, cfg, res


def test_samples_are_continuous_in_p_and_v_across_segments(planned):
    _, _, res = planned
    tr = res.trajectory
    for seg in tr.segments[1:]:
        before = tr.sample([seg.t0 - 1e-9])
        after = tr.sample([seg.t0 + 1e-9])
        np.testing.assert_allclose(before[0], after[0], atol=1e-8)
        np.testing.assert_allclose(before[1], after[1], atol=1e-8)
    p0, v0, _ = tr.sample([0.0])
    np.testing.assert_allclose(p0[0], START)
    np.testing.assert_allclose(v0[0], 0.0, atol=1e-12)
    _, v_end, _ = tr.sample([tr.duration])
    assert np.linalg.norm(v_end) <= 0.1 + 1e-9  # it stops at the goal


def test_cover_time_counts_seconds_near_obstacles():
    seg = Segment(
        0.0, 4.0, np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3), np.zeros(3)
    )
    tr = Trajectory((seg,))
    seconds, frac = cover_time(tr, lambda p: np.abs(p[:, 0] - 3.0), within=1.0)
    assert seconds == pytest.approx(2.0, abs=0.02) and frac == pytest.approx(0.5, abs=0.01)


def test_reference_follows_the_plan_over_the_horizon(planned):
    _, _, res = planned
    tr = res.trajectory
    ref = reference(tr, t0=10.0, now=11.0, horizon=20, dt=0.1)
    assert ref.pos_ned.shape == (20, 3) and ref.vel_ned.shape == (20, 3)
    expect, vexp, _ = tr.sample(1.0 + 0.1 * np.arange(1, 21))
    np.testing.assert_allclose(ref.pos_ned, expect)
    np.testing.assert_allclose(ref.vel_ned, vexp)
    late = reference(tr, t0=0.0, now=tr.duration + 5.0, horizon=5, dt=0.1)
    assert late.finished
    np.testing.assert_allclose(late.pos_ned, np.repeat(tr.end[None], 5, axis=0))
    with pytest.raises(InvalidInputError, match="dt"):
        reference(tr, 0.0, 0.0, 5, 0.0)


def test_reference_waits_for_a_lagging_vehicle(planned):
    _, _, res = planned
    tr = res.trajectory
    lagging = tr.sample([0.5])[0][0]  # the vehicle is where the plan was at 0.5 s
    ref = reference(
        tr, t0=0.0, now=2.0, horizon=3, dt=0.1, pos_ned=lagging, track_progress=True, s_prev=0.4
    )
    assert ref.plan_time == pytest.approx(0.5, abs=0.03)
    assert plan_time_of(tr, lagging, s_prev=1.0) >= 1.0  # never goes backwards


def test_replanning_policy_decisions(planned):
    _, _, res = planned
    tr = res.trajectory
    pol = ReplanPolicy(stray_threshold=0.5, map_margin=0.5, min_interval=1.0)
    here = tr.sample([1.0])[0][0]
    d = pol.decide(tr, 1.0, here, now=5.0, last_plan=0.0)
    assert not d.replan and d.reason is ReplanReason.NONE
    d = pol.decide(tr, 1.0, here + [0.0, 0.0, 0.8], now=5.0, last_plan=0.0)
    assert d.replan and d.reason is ReplanReason.STRAYED and d.distance == pytest.approx(0.8)
    d = pol.decide(tr, 1.0, here + [0.0, 0.0, 0.8], now=5.0, last_plan=4.5)
    assert not d.replan and d.reason is ReplanReason.TOO_SOON
    ahead = tr.sample([2.0])[0][0]
    d = pol.decide(
        tr, 1.0, here, now=5.0, last_plan=0.0, changed_boxes=[(ahead - 0.1, ahead + 0.1)]
    )
    assert d.replan and d.reason is ReplanReason.MAP_CHANGED_NEAR_PLAN
    behind = tr.sample([0.0])[0][0]  # a change the vehicle has already passed does not matter
    d = pol.decide(
        tr,
        tr.duration - 0.1,
        tr.end,
        now=5.0,
        last_plan=0.0,
        changed_boxes=[(behind - 0.05, behind + 0.05)],
    )
    assert not d.replan
    d = pol.decide(tr, tr.duration, tr.end, now=5.0, last_plan=0.0, goal_ned=tr.end + [2.0, 0, 0])
    assert d.replan and d.reason is ReplanReason.PLAN_ENDED_AWAY_FROM_GOAL


def test_tunnel_refinement_improves_a_greedy_plan_inside_the_tube(planned):
    omap, cfg, _ = planned
    greedy_cfg = PlannerConfig(**{**cfg.__dict__, "epsilon": 4.0})
    greedy = plan(omap, START, GOAL, greedy_cfg)
    out = refine(omap, START, GOAL, greedy_cfg, greedy, radius=0.6, epsilon=1.0, max_iters=3)
    assert out.best.ok
    # an iteration is accepted only if it is better
    assert all(b < a for a, b in zip(out.costs, out.costs[1:], strict=False))
    assert out.best.cost.total < greedy.cost.total
    optimum = plan(omap, START, GOAL, PlannerConfig(**{**cfg.__dict__, "epsilon": 1.0}))
    assert out.best.cost.total >= optimum.cost.total - 1e-9
    # the refined plan is collision-free (samples between the kernel's too)
    p, _, _ = out.best.trajectory.sample(out.best.trajectory.times(0.02))
    assert np.all(omap.is_free(p))
    with pytest.raises(InvalidInputError, match="initial"):
        refine(omap, START, GOAL, cfg, plan(omap, START, [9.0, 1.0, -0.8], cfg))
