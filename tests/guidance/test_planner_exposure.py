"""The planner's exposure cost (cost.py (c)): w_seen int lambda dt on every edge.

References: today's planner (w_seen = 0 must not change a bit), brute-force Dijkstra over the
same lattice (optimality with the new cost), the trapezoid rule written out over scipy's
interpolation of the rate field (the edge's integral), and brute-force cost-to-go (the
heuristic, which now holds a lower bound of the exposure too, stays a lower bound).
"""

import numpy as np
import pytest
from scipy import ndimage

from common.world import Observer
from guidance.errors import InvalidInputError
from guidance.planner import (
    CoverCost,
    CoverMode,
    HeuristicKind,
    LPAStar,
    PlanStatus,
    cover_cost,
    make_graph,
    plan,
)
from guidance.planner.astar import astar
from guidance.planner.cost import SHORTEST_RHO_T
from guidance.planner.heuristic import GoalRegion, build_heuristic, exposure_floor
from guidance.planner.kernels import COVER_SAMPLES, heuristic_at
from guidance.planner.lpastar import ExposureReplanError
from guidance.planner.plan import sample_gap
from guidance.visibility import DetectionModel, Visibility, rate_field
from tests.guidance.brute_force import dijkstra
from tests.guidance.test_planner_heuristic import generated_nodes
from tests.guidance.test_planner_search import GOAL, START, config, small_map, trapezoid_weights

# in the south gap beside the box: the south route is in plain view, the north one behind it
SOUTH = Observer(np.array([2.0, 0.25, -0.5]), name="south")
NORTH = Observer(np.array([2.0, 2.75, -0.5]), name="north")


def sight(w_seen=30.0, rho_c=0.0):
    return CoverCost(rho_t=10, rho_c=rho_c, f_max=1.0, d_thr=1.0, w_seen=w_seen)


def test_w_seen_zero_plans_exactly_what_the_planner_planned_without_observers():
    omap = small_map()
    for cost in (config().cost, CoverCost(rho_t=10, rho_c=0.0)):
        before = plan(omap, START, GOAL, config(cost=cost))
        after = plan(omap, START, GOAL, config(cost=cost, observers=(SOUTH, NORTH)))
        assert before.ok and after.ok
        assert after.cost.total == before.cost.total  # bit for bit
        assert after.search.path == before.search.path
        assert after.expansions == before.expansions
        assert after.cost.j_seen == 0.0
    # observers with w_seen = 0 never even build the rate field
    graph = make_graph(omap, START, GOAL, config(observers=(SOUTH,)))
    assert graph.rate.shape == (1, 1, 1) and graph.fp[0]["w_seen"] == 0.0


def test_the_edge_term_is_the_trapezoid_rule_of_the_rate_field():
    omap = small_map()
    cfg = config(cost=sight(), observers=(SOUTH,))
    graph = make_graph(omap, START, GOAL, cfg)
    rate = Visibility.of(omap, (SOUTH,)).rate_field(DetectionModel())
    tau = graph.prims.tau
    w = trapezoid_weights(COVER_SAMPLES, tau)
    ts = np.linspace(0.0, tau, COVER_SAMPLES)
    s0 = graph.start_key
    valid, _, cost, jq, far, _, _, seen = graph.expand(s0)
    p0, v0, _ = graph.state(s0)
    checked = 0
    for m in np.flatnonzero(valid):
        u = graph.inputs(s0)[m]
        p = p0 + v0 * ts[:, None] + u * ts[:, None] ** 2 / 2  # ACC primitive, exact
        idx = ((p - omap.grid.origin) / omap.resolution - 0.5).T
        lam = ndimage.map_coordinates(rate, idx, order=1, mode="nearest")
        assert seen[m] == pytest.approx(float(w @ np.maximum(lam, 0.0)), rel=1e-9, abs=1e-12)
        c = graph.cost
        want = jq[m] + c.rho_time * tau + c.rho_c * far[m] + c.w_seen * seen[m]
        assert cost[m] == pytest.approx(want, rel=1e-12)
        checked += 1
    assert checked > 5 and seen[valid].max() > 0.0


@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
@pytest.mark.parametrize("rho_c", [0.0, 9.0])
def test_astar_with_exposure_is_optimal_against_brute_force_dijkstra(kind, rho_c):
    omap = small_map()
    cfg = config(heuristic=kind, cost=sight(rho_c=rho_c), observers=(SOUTH,))
    graph = make_graph(omap, START, GOAL, cfg)
    best, settled = dijkstra(graph)
    res = astar(graph, epsilon=1.0)
    assert res.status is PlanStatus.OK
    assert res.cost == pytest.approx(best, rel=1e-12)
    # and the cost terms of the trajectory add up to the searched cost
    out = plan(omap, START, GOAL, cfg)
    assert out.cost.total == pytest.approx(best, rel=1e-12)
    assert out.cost.total == pytest.approx(out.cost.tactical, rel=1e-12)
    assert out.cost.j_seen > 0.0


@pytest.mark.parametrize("observer, side", [(SOUTH, "north"), (NORTH, "south")])
def test_the_sight_plan_goes_round_the_side_the_observer_cannot_see(observer, side):
    omap = small_map()
    res = plan(omap, START, GOAL, config(cost=sight(), observers=(observer,)))
    assert res.ok
    p = res.trajectory.sample(res.trajectory.times(0.02))[0]
    y_at_box = p[np.abs(p[:, 0] - 2.0) < 0.25, 1]
    assert len(y_at_box) > 0
    assert np.all(y_at_box > 2.0) if side == "north" else np.all(y_at_box < 0.6)
    # and it is seen less than the plan that ignores the observer
    blind = plan(omap, START, GOAL, config(cost=sight(w_seen=0.0)))
    seen_blind = make_graph(omap, START, GOAL, config(cost=sight(), observers=(observer,)))
    assert res.cost.j_seen <= _path_exposure(seen_blind, blind) + 1e-12


def _path_exposure(graph, res) -> float:
    """int lambda dt of ``res``'s searched path, priced on ``graph`` (same lattice)."""
    total = 0.0
    for key, i in res.search.path[:-1]:
        total += float(graph.expand(key)[7][i])
    return total


def test_heuristic_never_exceeds_the_cost_to_go_with_exposure():
    omap = small_map()
    cfg = config(cost=sight(w_seen=60.0, rho_c=9.0), observers=(SOUTH,))
    graph = make_graph(omap, START, GOAL, cfg)
    assert graph.ip[0]["effort"] == 1 and graph.ip[0]["lattice"] == 1  # effort.py, L in h
    rng = np.random.default_rng(5)
    nodes = generated_nodes(graph, 300, rng)
    ratios, gain = [], []
    for key in rng.choice(nodes, size=6, replace=False):
        p, v, _ = graph.state(int(key))
        true, _ = dijkstra(make_graph(omap, p, GOAL, cfg, start_v=v))
        h = graph.h(int(key))
        field = float(heuristic_at(p, graph.fp, graph.ip, graph.geo, graph.field))
        assert field <= h <= true + 1e-9, (p, v, field, h, true)
        ratios.append(h / true if true > 0 else 1.0)
        gain.append((h - field) / true if true > 0 else 0.0)
    assert max(ratios) > 0.05  # not the trivial h = 0
    assert np.mean(gain) > 0.05  # and the effort tables add to the field's bound


def test_the_heuristic_field_holds_a_lower_bound_of_the_exposure():
    omap = small_map()
    cost = sight(w_seen=60.0, rho_c=9.0)
    cfg = config(cost=cost)
    goal = GoalRegion(GOAL, tol_p=cfg.goal_tol_p, tol_v=cfg.goal_tol_v)

    def field(observers):  # W as the JRK lattice builds it (on ACC the lattice term L holds
        # the exposure and W is only the reachability test: heuristic.py, cell_rate)
        return build_heuristic(omap, goal, HeuristicKind.OBSTACLE_AWARE, cost, cfg.limits.v_max,
                               observers=observers, sample_gap=sample_gap(cfg), lattice=False)

    seen, blind = field((SOUTH,)), field(())
    # the exposure bound raises h where the cheapest relaxed way to the goal crosses the
    # observer's view (that it stays below the cost-to-go: the brute-force test above)
    assert np.array_equal(np.isfinite(seen.field), np.isfinite(blind.field))
    rng = np.random.default_rng(2)
    p = rng.uniform(omap.bounds_min, omap.bounds_max, (2000, 3))
    p = p[omap.clearance(p) > 0.0]
    hs, hb = seen.value(p), blind.value(p)
    ok = np.isfinite(hb)
    assert np.mean(hs[ok] > hb[ok] + 1e-6) > 0.2
    # the rate floor it adds is below the rate wherever a sample near a voxel could fall
    lam = rate_field(omap, (SOUTH,), DetectionModel())
    low = exposure_floor(lam, 1.25)
    assert np.all(low <= lam)
    i, j, k = 5, 5, 3
    assert low[i, j, k] == lam[i - 3:i + 4, j - 3:j + 4, k - 3:k + 4].min()


def test_w_seen_is_validated_and_modes_set_the_weights():
    with pytest.raises(InvalidInputError, match="w_seen"):
        CoverCost(w_seen=-1.0)
    with pytest.raises(InvalidInputError, match="w_seen"):
        CoverCost(w_seen=float("nan"))
    base = CoverCost()
    assert cover_cost(CoverMode.WALL, 5.0) == base
    assert cover_cost(CoverMode.SIGHT, 5.0) == CoverCost(rho_c=0.0, w_seen=5.0)
    assert cover_cost(CoverMode.BOTH, 5.0) == CoverCost(w_seen=5.0)
    # the shortest-time baseline: no cover, at the thesis's time weight whatever base's rho_t
    assert cover_cost(CoverMode.NONE, 5.0) == CoverCost(rho_t=SHORTEST_RHO_T, rho_c=0.0)
    assert CoverCost(w_seen=5.0).baseline() == CoverCost(rho_t=SHORTEST_RHO_T, rho_c=0.0)
    assert CoverCost(rho_t=20.0, rho_c=9.0).baseline().rho_t == SHORTEST_RHO_T
    with pytest.raises(InvalidInputError, match="mode"):
        cover_cost("sight")


def test_lpastar_refuses_to_repair_an_exposure_plan_after_a_map_change():
    omap = small_map()
    graph = make_graph(omap, START, GOAL, config(cost=sight(), observers=(SOUTH,)))
    lpa = LPAStar(graph)
    first = lpa.compute()
    assert first.status is PlanStatus.OK
    assert first.cost == pytest.approx(astar(graph, epsilon=1.0).cost, rel=1e-12)
    with pytest.raises(ExposureReplanError, match="plan fresh"):
        lpa.update_map(small_map(extra=[(np.array([3.0, 2.2, -1.0]), np.array([3.2, 2.4, 0.0]))]))
    # without the exposure term the same repair is still allowed
    plain = LPAStar(make_graph(omap, START, GOAL, config(observers=(SOUTH,))))
    plain.compute()
    plain.update_map(small_map(extra=[(np.array([3.0, 2.2, -1.0]), np.array([3.2, 2.4, 0.0]))]))
