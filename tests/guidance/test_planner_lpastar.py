"""LPA*: after obstacles are added and removed, the replan equals a fresh A* and costs less."""

import numpy as np
import pytest

from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import (
    CoverCost,
    HeuristicKind,
    Limits,
    LPAStar,
    PlannerConfig,
    PlanStatus,
    make_graph,
)
from guidance.planner.astar import astar
from guidance.planner.plan import finish

LO, HI = np.array([0.0, 0.0, -1.0]), np.array([6.0, 3.0, 0.0])
BOX = (np.array([2.8, 0.0, -1.0]), np.array([3.2, 1.6, 0.0]))
SLAB = dict(box_min=(0.0, 0.0, -0.55), box_max=(6.0, 3.0, -0.45))
START, GOAL = np.array([0.6, 1.0, -0.5]), np.array([5.4, 1.0, -0.5])


def make_map(boxes):
    pts = np.concatenate([sample_box_surface(lo, hi, 0.05) for lo, hi in boxes])
    return ObstacleMap(pts, LO, HI, resolution=0.1, vehicle_radius=0.2)


@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
def test_lpastar_replans_equal_fresh_astar_with_fewer_expansions(kind):
    cfg = PlannerConfig(
        limits=Limits(v_max=1.0, a_max=1.0),
        cost=CoverCost(rho_c=9.0, d_thr=0.6),
        heuristic=kind,
        epsilon=1.0,
        goal_tol_p=0.2,
        **SLAB,
    )
    m0 = make_map([BOX])
    graph, _ = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    first = lpa.compute()
    fresh0 = astar(make_graph(m0, START, GOAL, cfg)[0])
    assert first.status is PlanStatus.OK and first.cost == pytest.approx(fresh0.cost, rel=1e-9)
    # a box appears on the plan, near its end
    traj = finish(graph, first).trajectory
    mid = traj.sample([0.8 * traj.duration])[0][0]
    blocker = (mid - [0.15, 0.15, 0.5], mid + [0.15, 0.15, 0.5])
    for boxes in ([BOX, blocker], [BOX]):  # add, then remove again
        m = make_map(boxes)
        lpa.update_map(m)
        re = lpa.compute()
        fresh = astar(make_graph(m, START, GOAL, cfg)[0])
        assert re.status is PlanStatus.OK
        assert re.cost == pytest.approx(fresh.cost, rel=1e-9)
        assert re.expansions < fresh.expansions
        # the path LPA* returns is valid on the new map and costs what it says
        assert finish(graph, re).cost.total == pytest.approx(re.cost, rel=1e-9)


def test_lpastar_follows_in_place_map_updates_and_the_policy_sees_them():
    if not hasattr(ObstacleMap, "add_points"):
        pytest.skip("ObstacleMap has no incremental updates yet")
    from guidance.planner import ReplanPolicy, ReplanReason
    from guidance.planner.follow import voxel_box_ned

    cfg = PlannerConfig(
        limits=Limits(v_max=1.0, a_max=1.0),
        cost=CoverCost(rho_c=9.0, d_thr=0.6),
        heuristic=HeuristicKind.EUCLIDEAN,
        epsilon=1.0,
        goal_tol_p=0.2,
        **SLAB,
    )
    m = make_map([BOX])
    graph, _ = make_graph(m, START, GOAL, cfg)
    lpa = LPAStar(graph)
    traj = finish(graph, lpa.compute()).trajectory
    mid = traj.sample([0.7 * traj.duration])[0][0]
    changed = m.add_points(
        sample_box_surface(mid - [0.15, 0.15, 0.5], mid + [0.15, 0.15, 0.5], 0.05)
    )
    lo_hi = voxel_box_ned(m, changed)
    assert lo_hi is not None
    decision = ReplanPolicy().decide(
        traj, 0.0, START, now=10.0, last_plan=0.0, changed_boxes=[lo_hi]
    )
    assert decision.replan and decision.reason is ReplanReason.MAP_CHANGED_NEAR_PLAN
    assert lpa.update_map(m) > 0
    re = lpa.compute()
    fresh = astar(make_graph(m, START, GOAL, cfg)[0])
    assert re.cost == pytest.approx(fresh.cost, rel=1e-9)
