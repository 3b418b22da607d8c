"""LPA*: after obstacles are added and removed, the replan equals a fresh A* and costs less;
the map-change machinery (repaired field, bound on how much an edge can get cheaper) is sound."""

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import (
    ControlSpace,
    CoverCost,
    HeuristicKind,
    Limits,
    LPAStar,
    PlannerConfig,
    PlanStatus,
    make_graph,
)
from guidance.planner import grid_dijkstra as G
from guidance.planner import kernels as K
from guidance.planner.astar import astar
from guidance.planner.cover_field import side_distance
from guidance.planner.heuristic import build_heuristic
from guidance.planner.lpastar_update import change_cap, fall_bound
from guidance.planner.plan import finish

LO, HI = np.array([0.0, 0.0, -1.0]), np.array([6.0, 3.0, 0.0])
BOX = (np.array([2.8, 0.0, -1.0]), np.array([3.2, 1.6, 0.0]))
SLAB = dict(box_min=(0.0, 0.0, -0.55), box_max=(6.0, 3.0, -0.45))
START, GOAL = np.array([0.6, 1.0, -0.5]), np.array([5.4, 1.0, -0.5])


def make_map(boxes):
    pts = np.concatenate([sample_box_surface(lo, hi, 0.05) for lo, hi in boxes])
    return ObstacleMap(pts, LO, HI, resolution=0.1, vehicle_radius=0.2)


def config(kind):
    return PlannerConfig(
        limits=Limits(v_max=1.0, a_max=1.0),
        cost=CoverCost(rho_t=12.25, rho_c=9.0, d_thr=0.6),  # rho_t: the scene is sized for it
        heuristic=kind,
        epsilon=1.0,
        goal_tol_p=0.2,
        **SLAB,
    )


def box_at(traj, frac, offset=(0.0, 0.0), half=0.15):
    """A tall box on (offset 0) or beside the plan at ``frac`` of its duration."""
    c = traj.sample([frac * traj.duration])[0][0] + [offset[0], offset[1], 0.0]
    return (c - [half, half, 0.5], c + [half, half, 0.5])


def assert_replan_matches_fresh(lpa, graph, m, cfg, fewer=True):
    re = lpa.compute()
    fresh = astar(make_graph(m, START, GOAL, cfg))
    assert re.status is PlanStatus.OK
    assert re.cost == pytest.approx(fresh.cost, rel=1e-9)
    if fewer:
        assert re.expansions < fresh.expansions
    # the path LPA* returns is valid on the new map and costs what it says
    assert finish(graph, re).cost.total == pytest.approx(re.cost, rel=1e-9)


@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
# A blocker early on the path (frac 0.3) makes both searches long: 4-26 s on two cores.
@pytest.mark.parametrize("frac", [pytest.param(0.3, marks=pytest.mark.slow), 0.8])
def test_lpastar_replans_equal_fresh_astar_with_fewer_expansions(kind, frac):
    cfg = config(kind)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph, cache_rows=16)  # the edge cache has to grow
    first = lpa.compute()
    assert len(lpa.C[0]) > 16
    fresh0 = astar(make_graph(m0, START, GOAL, cfg))
    assert first.status is PlanStatus.OK and first.cost == pytest.approx(fresh0.cost, rel=1e-9)
    blocker = box_at(finish(graph, first).trajectory, frac)
    for boxes in ([BOX, blocker], [BOX]):  # add (fall bound), then remove (space freed)
        m = make_map(boxes)
        lpa.update_map(m)
        assert_replan_matches_fresh(lpa, graph, m, cfg, fewer=frac > 0.5)


def test_lpastar_cover_beside_the_plan_and_two_changes_between_computes():
    """The benchmark's case: new cover beside the plan (cheaper edges, none blocked); then two
    changes queued before one compute (dirty nodes of the first meet the second)."""
    cfg = config(HeuristicKind.OBSTACLE_AWARE)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    traj = finish(graph, lpa.compute()).trajectory
    side = box_at(traj, 0.5, offset=(0.0, 0.5), half=0.1)
    m1 = make_map([BOX, side])
    assert lpa.update_map(m1) > 0
    assert_replan_matches_fresh(lpa, graph, m1, cfg, fewer=False)
    other = box_at(traj, 0.85, offset=(0.0, -0.45), half=0.1)
    lpa.update_map(make_map([BOX, side, other]))
    m3 = make_map([BOX, other])
    lpa.update_map(m3)
    assert_replan_matches_fresh(lpa, graph, m3, cfg, fewer=False)


def test_edge_cost_falls_no_more_than_the_touch_bound():
    """rhs_new >= rhs_old - delta rests on: every edge into a node gets cheaper by at most
    min(dcap, dscale dmax) at that node's voxel when obstacles are only added."""
    cfg = config(HeuristicKind.EUCLIDEAN)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    traj = finish(graph, lpa.compute()).trajectory
    m1 = make_map([BOX, box_at(traj, 0.5, offset=(0.0, 0.45), half=0.1)])
    old, new = graph.dist.copy(), np.asarray(m1.distance, float)
    whole = tuple(slice(0, n) for n in old.shape)
    sides = (graph.cover.copy(), side_distance(m1))  # the potential's field (cost.sides_only)
    dmax, dlo, dscale, dcap = fall_bound(lpa, old, new, whole, change_cap(graph), sides)
    assert dscale > 0 and dmax.max() > 0
    nodes = [k for k, g in lpa.g.items() if k >= 0 and np.isfinite(g)]
    g1 = make_graph(m1, START, GOAL, cfg)
    checked = fell = 0
    res, o = m1.resolution, m1.grid.origin
    for s in nodes[:: max(len(nodes) // 400, 1)]:
        before = {(p, i): c for p, c, i in graph.predecessors(s)}
        after = {(p, i): c for p, c, i in g1.predecessors(s)}
        assert set(after) <= set(before)  # adding obstacles never makes an edge flyable
        ix = np.floor((graph.state(s)[0] - o) / res).astype(int) - dlo
        inside = np.all(ix >= 0) and np.all(ix < dmax.shape)
        delta = min(dcap, dscale * dmax[tuple(ix)]) if inside else dcap
        for e, c in after.items():
            assert before[e] - c <= delta + 1e-9
            checked += 1
            fell += before[e] - c > 1e-9
    assert checked > 100 and fell > 0


def test_grid_dijkstra_decrease_equals_a_fresh_dijkstra():
    rng = np.random.default_rng(7)
    shape = (14, 11, 6)
    trav = rng.random(shape) > 0.25
    rate = rng.uniform(1.0, 3.0, shape)
    src = np.array([[1, 1, 1], [12, 9, 4]], np.int64)
    trav[1, 1, 1] = trav[12, 9, 4] = True
    out = G.grid_dijkstra(trav, src, 0.2, rate)
    lo, hi = np.array([5, 3, 1]), np.array([9, 7, 4])
    blk = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
    trav2, rate2 = trav.copy(), rate.copy()
    trav2[blk] = True  # freed space
    rate2[blk] *= rng.uniform(0.3, 1.0, rate2[blk].shape)  # new cover: cheaper
    repaired = G.grid_dijkstra_decrease(out.copy(), trav2, rate2, lo, hi, 0.2)
    fresh = G.grid_dijkstra(trav2, src, 0.2, rate2)
    assert np.array_equal(np.isfinite(repaired), np.isfinite(fresh))
    fin = np.isfinite(fresh)
    np.testing.assert_allclose(repaired[fin], fresh[fin], rtol=1e-12)
    assert np.any(repaired[fin] < out[fin] - 1e-9)


def test_repaired_field_never_exceeds_a_rebuilt_one():
    """Admissibility of the repaired goal field: below the field rebuilt on the new map."""
    cfg = config(HeuristicKind.OBSTACLE_AWARE)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    lpa.compute()
    m1 = make_map([BOX, (np.array([1.6, 1.8, -1.0]), np.array([2.0, 2.2, 0.0]))])
    lpa.update_map(m1)
    m2 = make_map([(np.array([1.6, 1.8, -1.0]), np.array([2.0, 2.2, 0.0]))])  # wall removed
    lpa.update_map(m2)
    for m in (m1, m2):
        fresh = build_heuristic(m, graph.goal, HeuristicKind.OBSTACLE_AWARE, cfg.cost, 1.0)
        fin = np.isfinite(fresh.field)
        assert np.all(np.isfinite(graph.field[fin]))
        assert np.all(graph.field[fin] <= fresh.field[fin] + 1e-9)
    assert_replan_matches_fresh(lpa, graph, m2, cfg, fewer=False)


def test_lpastar_follows_in_place_map_updates_and_the_policy_sees_them():
    from guidance.planner import ReplanPolicy, ReplanReason
    from guidance.planner.follow import voxel_box_ned

    cfg = config(HeuristicKind.EUCLIDEAN)
    m = make_map([BOX])
    graph = make_graph(m, START, GOAL, cfg)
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
    fresh = astar(make_graph(m, START, GOAL, cfg))
    assert re.cost == pytest.approx(fresh.cost, rel=1e-9)


def test_cached_edges_match_a_fresh_evaluation_after_changes():
    """The edge cache keeps only rows the map change cannot have touched: each cached row
    equals the kernel's evaluation on the new map (after an addition, then a removal)."""
    cfg = config(HeuristicKind.OBSTACLE_AWARE)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    traj = finish(graph, lpa.compute()).trajectory
    side = box_at(traj, 0.4, offset=(0.0, 0.5), half=0.1)
    for boxes in ([BOX, side], [BOX]):
        lpa.update_map(make_map(boxes))
        crow, CK, CC, CG, _ = lpa.C
        assert len(crow) > 0
        for u, r in crow.items():
            valid, keys, cost, _, _, _, isg, _ = graph.expand(u)
            assert np.array_equal(np.where(valid, keys, -1), CK[r])
            assert np.array_equal(np.where(valid, cost, 0.0), np.where(CK[r] >= 0, CC[r], 0.0))
            assert np.array_equal(isg[valid], CG[r][valid])
        lpa.compute()


@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
@pytest.mark.parametrize("bound", [1.05, 1.5, 3.0])
def test_bounded_replan_is_proved_within_its_bound_and_can_go_on_to_the_optimum(kind, bound):
    """compute(bound=b) stops once the back-pointer path costs at most b x a lower bound of
    the optimum: the path it returns is flyable on the new map, costs what it says, within
    b of a fresh A*'s optimum, never below it; a later compute() reaches the optimum."""
    cfg = config(kind)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    first = lpa.compute()
    traj = finish(graph, first).trajectory
    early = []
    for boxes in (
        [BOX, box_at(traj, 0.3, offset=(0.0, 0.45))],  # new cover beside the plan
        [BOX, box_at(traj, 0.5)],  # the plan blocked
    ):
        m = make_map(boxes)
        lpa = LPAStar(make_graph(m0, START, GOAL, cfg))
        lpa.compute()
        lpa.update_map(m)
        rb = lpa.compute(bound=bound)
        opt = astar(make_graph(m, START, GOAL, cfg))
        assert rb.status is PlanStatus.OK and opt.status is PlanStatus.OK
        assert opt.cost * (1 - 1e-9) <= rb.cost <= bound * opt.cost * (1 + 1e-9)
        assert finish(lpa.graph, rb).cost.total == pytest.approx(rb.cost, rel=1e-9)
        exact = lpa.compute()
        assert exact.cost == pytest.approx(opt.cost, rel=1e-9)
        early.append(exact.expansions > 0)  # the bounded call stopped before the optimum
    assert any(early) or bound < 1.5


def test_bounded_replan_rejects_a_bound_it_cannot_prove():
    graph = make_graph(make_map([BOX]), START, GOAL, config(HeuristicKind.EUCLIDEAN))
    with pytest.raises(InvalidInputError, match="bound: expected a finite number >= 1"):
        LPAStar(graph).compute(bound=0.9)
    with pytest.raises(InvalidInputError, match="epsilon 1"):
        LPAStar(graph, epsilon=2.0).compute(bound=1.5)


@pytest.mark.parametrize("kind", [HeuristicKind.EUCLIDEAN, HeuristicKind.OBSTACLE_AWARE])
def test_changes_after_a_bounded_compute_still_replan_to_the_optimum(kind):
    """A bounded compute leaves deferred bounds unpushed; the next map change must carry them
    (they become plainly dirty) so that an exact compute on the map after it equals a fresh
    A*. Two rounds: cover added beside the plan, then a blocker added and the cover removed."""
    cfg = config(kind)
    m0 = make_map([BOX])
    graph = make_graph(m0, START, GOAL, cfg)
    lpa = LPAStar(graph)
    traj = finish(graph, lpa.compute()).trajectory
    side = box_at(traj, 0.4, offset=(0.0, 0.45), half=0.1)
    blocker = box_at(traj, 0.6)
    lpa.update_map(make_map([BOX, side]))
    assert lpa.compute(bound=3.0).status is PlanStatus.OK
    left = int(np.sum(~lpa.D[5][int(lpa.D[6][0]) :]))  # deferred bounds never reached
    m2 = make_map([BOX, blocker])
    lpa.update_map(m2)
    assert_replan_matches_fresh(lpa, graph, m2, cfg, fewer=False)
    assert left > 0  # the case this test is about did arise


def test_key_position_equals_key_state_on_every_lattice():
    """The allocation-free position decoder agrees with key_state bit for bit, acceleration
    and jerk lattices, moving states included."""

    rng = np.random.default_rng(5)
    for control in ControlSpace:
        cfg = PlannerConfig(**{**config(HeuristicKind.EUCLIDEAN).__dict__, "control": control})
        graph = make_graph(make_map([BOX]), START, GOAL, cfg)
        frontier, seen = [graph.start_key], []
        while frontier and len(seen) < 300:
            key = frontier.pop(rng.integers(len(frontier)))
            seen.append(key)
            frontier.extend(graph.successors(key)[0])
        for key in seen:
            if key < 0:
                continue
            p, _, _ = K.key_state(key, graph.fp, graph.ip, graph.geo)
            assert K.key_position(key, graph.fp, graph.ip, graph.geo) == tuple(p)
