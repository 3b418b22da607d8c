"""Heuristics never exceed the true cost-to-go; the obstacle-aware one is much tighter."""

import numpy as np
import pytest

from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import CoverCost, HeuristicKind, Limits, PlannerConfig, make_graph
from guidance.planner.heuristic import CHAMFER_RATIO
from tests.guidance.brute_force import dijkstra

LO, HI = np.array([0.0, 0.0, -1.0]), np.array([4.0, 3.0, 0.0])
WALL = (np.array([1.8, 0.0, -1.0]), np.array([2.2, 2.2, 0.0]))  # open only at the top end
SLAB = dict(box_min=(0.0, 0.0, -0.55), box_max=(4.0, 3.0, -0.45))
GOAL = np.array([3.2, 0.8, -0.5])


def test_chamfer_ratio_bounds_every_direction():
    d = np.abs(np.random.default_rng(0).normal(size=(20000, 3)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = -np.sort(-d, axis=1)
    cham = (d[:, 0] - d[:, 1]) + np.sqrt(2) * (d[:, 1] - d[:, 2]) + np.sqrt(3) * d[:, 2]
    assert cham.max() <= CHAMFER_RATIO
    assert cham.max() > CHAMFER_RATIO - 0.01  # and it is tight


def generated_nodes(graph, n: int, rng) -> list:
    """Up to n lattice nodes the search generates (moving ones included), drawn at random from
    the frontier as it grows from the start."""
    frontier, out = [graph.start_key], []
    while frontier and len(out) < n:
        key = frontier.pop(rng.integers(len(frontier)))
        out.append(key)
        frontier.extend(graph.successors(key)[0])
    return out


@pytest.mark.slow  # twelve brute-force searches: 5-8 s each kind
@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
def test_heuristic_never_exceeds_the_cost_to_go_on_sampled_nodes(kind):
    omap = ObstacleMap(sample_box_surface(*WALL, 0.05), LO, HI, resolution=0.1, vehicle_radius=0.2)
    cfg = PlannerConfig(
        limits=Limits(v_max=1.0, a_max=1.0),
        cost=CoverCost(rho_c=9.0, d_thr=1.0),
        heuristic=kind,
        epsilon=1.0,
        goal_tol_p=0.2,
        **SLAB,
    )
    graph = make_graph(omap, [0.6, 0.8, -0.5], GOAL, cfg)
    rng = np.random.default_rng(3)
    seen = generated_nodes(graph, 400, rng)
    ratios, gain = [], []
    blind = make_graph(
        omap,
        [0.6, 0.8, -0.5],
        GOAL,
        PlannerConfig(**{**cfg.__dict__, "heuristic": HeuristicKind.EUCLIDEAN}),
    )
    for key in rng.choice(seen, size=12, replace=False):
        p, v, _ = graph.state(int(key))
        sub = make_graph(omap, p, GOAL, cfg, start_v=v)
        true, _ = dijkstra(sub)  # brute force: no heuristic to loosen its own check
        h = graph.h(int(key))
        assert h <= true + 1e-9, (p, v, h, true)
        ratios.append(h / true if true > 0 else 1.0)
        gain.append(h - blind.h(int(key)))
    assert max(ratios) > 0.1  # not the trivial h = 0
    if kind is HeuristicKind.OBSTACLE_AWARE:
        assert min(gain) >= 0.0 and np.mean(gain) > 0.0  # it knows about the wall


def test_map_derived_pieces_are_kept_with_the_map_until_it_changes():
    """build_heuristic keeps the map's labels and rate blocks (ObstacleMap.memo); a field
    built after an in-place update equals one built on a fresh map with the same points, and
    another cost gets its own blocks."""
    from guidance.planner.heuristic import GoalRegion, build_heuristic

    wall = sample_box_surface(*WALL, 0.05)
    omap = ObstacleMap(wall, LO, HI, resolution=0.1, vehicle_radius=0.2)
    cost, goal = CoverCost(rho_c=9.0, d_thr=1.0), GoalRegion(GOAL, tol_p=0.2)
    kind = HeuristicKind.OBSTACLE_AWARE
    first = build_heuristic(omap, goal, kind, cost, 1.0)
    assert omap._memo  # kept
    again = build_heuristic(omap, goal, kind, cost, 1.0)
    np.testing.assert_array_equal(first.field, again.field)
    other = build_heuristic(omap, goal, kind, CoverCost(rho_c=3.0, d_thr=1.0), 1.0)
    assert not np.array_equal(first.field, other.field)

    block = sample_box_surface(np.array([2.8, 1.2, -1.0]), np.array([3.0, 3.0, 0.0]), 0.05)
    omap.add_points(block)
    assert not omap._memo  # dropped with the change
    updated = build_heuristic(omap, goal, kind, cost, 1.0)
    fresh_map = ObstacleMap(np.vstack([wall, block]), LO, HI, resolution=0.1, vehicle_radius=0.2)
    fresh = build_heuristic(fresh_map, goal, kind, cost, 1.0)
    np.testing.assert_array_equal(updated.field, fresh.field)
    assert not np.array_equal(updated.field, first.field)
