"""The planner kernels' parameters (fp, ip, geo records): each field, read by name, is the value
it was built from, and the kernels read the right one."""

import numpy as np
import pytest

from common.structs import StructFieldError, record
from guidance.planner import HeuristicKind, make_graph
from guidance.planner import kernels as K
from tests.guidance.test_planner_search import GOAL, SLAB, START, config, small_map


@pytest.fixture(scope="module")
def graph():
    g = make_graph(small_map(), START, GOAL, config(heuristic=HeuristicKind.OBSTACLE_AWARE,
                                                       goal_tol_v=0.15))
    return g


def test_edge_params_are_their_sources(graph):
    fp = graph.fp[0]
    pr, c, goal, hz = graph.prims, graph.cost, graph.goal, graph.heuristic
    want = {"tau": pr.tau, "res": graph.omap.resolution, "d_min": graph.d_min,
            "v_max": pr.limits.v_max, "a_max": pr.limits.a_max, "f_max": c.f_max,
            "d_thr": c.d_thr, "k": c.k, "rho_c": c.rho_c, "rho_time": c.rho_time,
            "w_seen": c.w_seen, "dp": pr.dp,
            "dv": pr.dv, "da": 1.0, "tol_p": goal.tol_p, "tol_v": goal.tol_v,
            "tol_a": goal.tol_a, "slack": hz.slack, "ratio": hz.ratio, "h_rate": hz.rate,
            "h_res": hz.resolution, "x_slack": hz.excess_slack,
            "lat_floor": 0.0, "lat_rate": 0.0, "lat_reach": 0.0}  # no exposure: no lattice term
    assert set(want) | {"lat_start"} == set(K.EDGE_PARAMS.names)
    for name, value in want.items():
        assert fp[name] == value, name


def test_the_lattice_terms_params_are_its_own():
    """With the exposure term: F, h_b's rate and reach and the start (relaxed_lattice.py)."""
    from tests.guidance.test_planner_exposure import SOUTH, sight

    g = make_graph(small_map(), START, GOAL, config(cost=sight(), observers=(SOUTH,)))
    L, stop, rate, reach = g._lattice
    fp, ip = g.fp[0], g.ip[0]
    assert (fp["lat_floor"], fp["lat_rate"], fp["lat_reach"]) == (stop, rate, reach)
    np.testing.assert_array_equal(fp["lat_start"], START)
    assert rate == g.heuristic.rate / g.heuristic.v_max and reach == 0.0  # at rest on it
    assert ip["lattice"] == 1 and g.effort[2] is L


def test_geometry_and_bits_are_their_sources(graph):
    geo, ip = graph.geo[0], graph.ip[0]
    om = graph.omap
    for name, value in {"origin": om.grid.origin, "lo": om.bounds_min, "hi": om.bounds_max,
                        "box_lo": SLAB["box_min"], "box_hi": SLAB["box_max"],
                        "anchor": graph.anchor, "goal": GOAL}.items():
        np.testing.assert_array_equal(geo[name], value, err_msg=name)
    assert (ip["jerk"], ip["field"], ip["tube"]) == (0, 1, 0)
    assert (ip["effort"], ip["excess"], ip["lattice"]) == (0, 0, 0)  # no exposure term: no
    # effort tables, no lattice term
    graph.set_tube(np.ones(om.distance.shape, bool))
    assert graph.ip[0]["tube"] == 1
    graph.set_tube(None)
    assert graph.ip[0]["tube"] == 0


def test_the_goal_test_reads_the_tolerances_by_name(graph):
    """tol_p = 0.2 m and tol_v = 0.15 m/s differ: a kernel reading one for the other fails."""
    zero = np.zeros(3)
    side = np.array([0.0, 1.0, 0.0])
    assert K.in_goal(GOAL + 0.19 * side, zero, zero, graph.fp, graph.geo)
    assert not K.in_goal(GOAL + 0.21 * side, zero, zero, graph.fp, graph.geo)
    assert K.in_goal(GOAL, 0.14 * side, zero, graph.fp, graph.geo)
    assert not K.in_goal(GOAL, 0.16 * side, zero, graph.fp, graph.geo)


def test_a_parameter_missing_is_named():
    fields = {name: 1.0 for name in K.EDGE_PARAMS.names if name != "tau"}
    with pytest.raises(StructFieldError, match="missing fields \\['tau'\\]"):
        record(K.EDGE_PARAMS, fields)
