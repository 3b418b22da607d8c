"""The effort tables' bound (effort.py) and the search that uses it (astar.EFFORT_EPSILON).

References: every input sequence of the one-axis lattice enumerated (the tables) and brute-force
Dijkstra's optimum (the weighted search's bound). That h with the tables stays below the
brute-force cost-to-go, and above the field's alone: test_planner_exposure.py.
"""

import itertools

import numpy as np
import pytest

from guidance.planner import PlanStatus, make_graph, plan
from guidance.planner.astar import EFFORT_EPSILON, astar
from guidance.planner.effort import axis_levels, axis_table, effort_tables
from guidance.planner.primitives import ControlSpace, Limits, make_primitives
from tests.guidance.brute_force import dijkstra
from tests.guidance.test_planner_exposure import SOUTH, sight
from tests.guidance.test_planner_search import GOAL, START, config, small_map


def _enumerated(prims, lo, hi, kv_max, goal, kp, kv, n):
    """Least sum of u^2 tau over every input sequence of at most n steps into ``goal``."""
    levels, cost = axis_levels(prims)
    best = 0.0 if goal(kp, kv) else np.inf
    for m in range(1, n + 1):
        for seq in itertools.product(range(len(levels)), repeat=m):
            p, v, c = kp, kv, 0.0
            for i in seq:
                p, v, c = p + 2 * v + levels[i], v + levels[i], c + cost[i]
                if not (lo <= p <= hi and abs(v) <= kv_max):
                    break
                if goal(p, v):
                    best = min(best, c)
                    break
    return best


@pytest.mark.parametrize("n_per_axis", [3, 5])
def test_axis_table_is_the_least_effort_over_every_input_sequence(n_per_axis):
    prims = make_primitives(ControlSpace.ACC, Limits(v_max=2.0, a_max=2.0), 0.5, n_per_axis)
    kv_max = int(np.floor(prims.limits.v_max / prims.dv + 1e-9))
    lo, hi = -4, 10
    kp = np.arange(lo, hi + 1)[:, None]
    kv = np.arange(-kv_max, kv_max + 1)[None, :]
    mask = (np.abs(kp - 5) <= 1) & (kv == 0)
    G = axis_table(prims, lo, hi, kv_max, mask)
    assert np.all(G[1:] <= G[:-1])  # more steps never cost more
    n_max = 5 if n_per_axis == 3 else 3
    rng = np.random.default_rng(1)
    for _ in range(12):
        p0, v0 = int(rng.integers(lo, hi + 1)), int(rng.integers(-kv_max, kv_max + 1))
        for n in range(min(n_max, len(G) - 1) + 1):
            want = _enumerated(prims, lo, hi, kv_max, lambda p, v: mask[p - lo, v + kv_max],
                               p0, v0, n)  # fmt: skip
            assert G[n, p0 - lo, v0 + kv_max] == want, (p0, v0, n)


def test_tables_are_for_acc_only_and_cover_the_flight_box():
    jrk = make_primitives(ControlSpace.JRK)
    assert effort_tables(jrk, np.zeros(3), np.ones(3), 0.3, 0.1, -np.ones(3), np.ones(3)) is None
    acc = make_primitives()
    t = effort_tables(acc, np.zeros(3), np.array([1.0, 0.5, 0.0]), 0.3, 0.1,
                      np.array([-1.0, -1.0, -1.0]), np.array([2.0, 1.0, 1.0]))  # fmt: skip
    assert np.all(t.lo * acc.dp <= -1.0) and np.all((t.lo + t.n_kp - 1) * acc.dp >= [2, 1, 1])
    assert t.table.shape[1] == t.n_kp.max() * (2 * t.kv_max + 1)


def test_the_weighted_search_stays_within_its_capped_epsilon():
    omap = small_map()
    cfg = config(cost=sight(w_seen=30.0, rho_c=9.0), observers=(SOUTH,))
    graph = make_graph(omap, START, GOAL, cfg)
    best, _ = dijkstra(graph)
    res = astar(graph, epsilon=2.0)
    assert res.status is PlanStatus.OK
    assert best - 1e-9 <= res.cost <= EFFORT_EPSILON * best + 1e-9
    # and plan() reports the same search
    out = plan(omap, START, GOAL, config(cost=cfg.cost, observers=(SOUTH,), epsilon=2.0))
    assert out.cost.total == pytest.approx(res.cost, rel=1e-12)


def test_the_kernels_read_the_tables_they_were_built_with():
    graph = make_graph(small_map(), START, GOAL, config(cost=sight(), observers=(SOUTH,)))
    ip, eff = graph.ip[0], graph._effort
    # ACC: the lattice term (relaxed_lattice.py) in place of the excess field W_x
    assert (ip["effort"], ip["excess"], ip["lattice"], ip["eff_kv"]) == (1, 0, 1, eff.kv_max)
    np.testing.assert_array_equal(ip["eff_lo"], eff.lo)
    np.testing.assert_array_equal(ip["eff_n"], eff.n_kp)
    assert graph.heuristic.excess is None and graph.heuristic.cell_rate is not None
    nv = 2 * eff.kv_max + 1
    assert graph.effort[0] is eff.table
    assert graph.effort[2].shape[0] == np.prod((eff.n_kp * nv + 1) // 2)  # state_index's range
