"""The heuristic's lattice term (relaxed_lattice.py): a lower bound of every node's cost-to-go.

Reference: the exact cost-to-go of every lattice node the search can reach, by an exhaustive
Dijkstra backward over the real graph (its own successors and edge costs, no heuristic), on
the small map of test_planner_search.py with an observer; and brute-force forward Dijkstra for
the search's optimality.
"""

import heapq
import math
from dataclasses import replace

import numpy as np
import pytest

from guidance.planner import PlanStatus, make_graph
from guidance.planner.astar import LATTICE_EPSILON, astar
from guidance.planner.bound_kernels import state_index
from guidance.planner.kernels import decode, heuristic_at
from tests.guidance.brute_force import dijkstra
from tests.guidance.test_planner_exposure import SOUTH, sight
from tests.guidance.test_planner_search import GOAL, START, config, small_map


def cost_to_go(graph) -> dict:
    """Exact cost to the goal region of every node reachable from the start (Dijkstra backward
    from every goal node over the reversed successor edges)."""
    into: dict = {}
    seen, todo = {graph.start_key}, [graph.start_key]
    while todo:
        key = todo.pop()
        for s, c, _, _, _ in zip(*graph.successors(key), strict=True):
            into.setdefault(int(s), []).append((key, float(c)))
            if s not in seen:
                seen.add(int(s))
                todo.append(int(s))
    best = {k: 0.0 for k in seen if graph.is_goal(k)}
    heap = [(0.0, k) for k in best]
    heapq.heapify(heap)
    while heap:
        d, key = heapq.heappop(heap)
        if d > best[key]:
            continue
        for pred, c in into.get(key, ()):
            if d + c < best.get(pred, math.inf):
                best[pred] = d + c
                heapq.heappush(heap, (d + c, pred))
    return {k: best.get(k, math.inf) for k in seen}


# a box 0.2 m tall under the flight slab (0.5 m up): its top is cover with a top band
LOW_BOX = (np.array([2.6, 2.2, -0.2]), np.array([3.0, 2.8, 0.0]))


@pytest.mark.parametrize(("rho_c", "top_band"), [(0.0, 0.0), (9.0, 0.0), (9.0, 0.5)])
@pytest.mark.parametrize("start_v", [None, (0.3, 0.1, 0.0)])  # at rest; off the lattice
def test_the_lattice_term_is_a_lower_bound_of_every_nodes_cost_to_go(rho_c, top_band, start_v):
    """sight, both, and both reading the banded cover distance (cover_field.py)."""
    omap = small_map() if top_band == 0.0 else small_map(extra=[LOW_BOX])
    cost = replace(sight(w_seen=60.0, rho_c=rho_c), top_band=top_band)
    cfg = config(cost=cost, observers=(SOUTH,))
    graph = make_graph(omap, START, GOAL, cfg,
                       start_v=None if start_v is None else np.array(start_v))
    assert graph.ip[0]["lattice"] == 1 and graph.ip[0]["excess"] == 0
    true = cost_to_go(graph)
    L = graph.effort[2][:, 0, 0]
    closed = open_ = 0
    ratios, closed_ratios, field_ratios = [], [], []
    for key, c in true.items():
        if key == graph.start_key or not math.isfinite(c):
            continue
        h = graph.h(key)
        assert h <= c + 1e-9, (graph.state(key), h, c)
        p, _, _ = graph.state(key)
        field = float(heuristic_at(p, graph.fp, graph.ip, graph.geo, graph.field))
        assert field <= h + 1e-12
        kp, kv, _ = decode(key, graph.ip)
        s = state_index(*kp, *kv, graph.ip[0]["eff_lo"], graph.ip[0]["eff_n"],
                        graph.ip[0]["eff_kv"])
        ratios.append(h / c if c > 0 else 1.0)
        field_ratios.append(max(field, 0.0) / c if c > 0 else 1.0)
        if math.isfinite(L[s]):
            closed += 1
            closed_ratios.append(ratios[-1])
        else:
            open_ += 1
    assert closed > 50 and open_ > 50  # both readings of the term were checked
    # and it adds to the field's bound (measured: mean h / cost-to-go 0.36-0.51 against the
    # field's 0.24 and below; 0.62 on the closed states)
    assert np.mean(ratios) > np.mean(field_ratios) + 0.1
    assert np.mean(closed_ratios) > np.mean(ratios)


@pytest.mark.parametrize("rho_c", [0.0, 9.0])
def test_the_search_with_the_lattice_term_is_optimal_and_within_epsilon(rho_c):
    omap = small_map()
    cfg = config(cost=sight(w_seen=60.0, rho_c=rho_c), observers=(SOUTH,))
    graph = make_graph(omap, START, GOAL, cfg)
    best, _ = dijkstra(graph)
    exact = astar(graph, epsilon=1.0)
    assert exact.status is PlanStatus.OK and exact.cost == pytest.approx(best, rel=1e-12)
    weighted = astar(graph, epsilon=2.0)  # capped at astar.LATTICE_EPSILON
    assert best - 1e-9 <= weighted.cost <= LATTICE_EPSILON * best + 1e-9


def test_with_the_lattice_term_the_search_is_exact_among_near_ties():
    """In ``suspected`` at the stack's 0.35 m radius plans of very different exposure lie within
    0.2-2 % in cost (the west gap 112.89, others 113.12 and 115.19): the search at the
    stack's epsilon 2 returns the optimum, the plan A* returns at epsilon 1."""
    from dataclasses import replace as with_

    from common.world import load_world
    from guidance.obstacle_map import ObstacleMap
    from guidance.planner import CoverMode, plan
    from guidance.stack import StackSettings

    world = load_world("suspected")
    s = StackSettings(cover=CoverMode.SIGHT, vehicle_radius=0.35)
    omap = ObstacleMap.from_world(world, vehicle_radius=s.vehicle_radius)
    cfg = s.planner_config(tuple(world.observers))
    assert cfg.epsilon == 2.0
    fast = plan(omap, world.start, world.goal("beyond"), cfg)
    exact = plan(omap, world.start, world.goal("beyond"), with_(cfg, epsilon=1.0))
    assert fast.ok and exact.ok
    assert fast.cost.total == pytest.approx(exact.cost.total, rel=1e-12)
