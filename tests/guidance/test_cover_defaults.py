"""The cover-weight study's pieces, and its chosen weights on held-out seeds (issue 14).

The targets are computed by the planner on scenes the weights were not chosen on (seeds
1000.., benchmarks/bench_cover_study.py trains on 0..3): the median plan with the wall cost
spends >= 2 x the shortest path's time within 1 m of cover, and a route 1.3 m past a wall
>= 30 % of its time within 1 m of it, at <= 1.3 x the shortest path's time to goal. The
study's weights (``RECOMMENDED_WALL``, with the side distance of cover_field.py) are
CoverCost's default; they meet the second, not the first (xfail, strict; docs/decisions.md
"Cover from a wall's sides, and defaults from held-out scenes").
"""

import itertools

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.planner import CoverCost, CoverMode, PlannerConfig, cover_cost, cover_time, plan
from guidance.planner.cost import SIGHT_RHO_T, W_SEEN
from guidance.scenarios.cover_runs import make_problem
from guidance.scenarios.cover_study import (
    FACTORS,
    HELD_STUDY_WALL,
    LEVEL_SETS,
    LEVELS,
    RECOMMENDED_WALL,
    Candidate,
    Summary,
    choose,
    cover_ratio,
    design,
    l9,
    l27,
    neighbours,
    pareto,
)
from guidance.scenarios.generator import SceneKind, SceneSpec, generate

HELD_OUT = (1000, 1001, 1002, 1003)
# the defaults before the study, on the 3D distance as they were fitted
PREVIOUS = CoverCost(rho_t=10.0, rho_c=9.0, f_max=1.0, d_thr=2.0, k=1.0, sides_only=False)


def _balanced(arr, strength):
    """Every ``strength`` columns show every level combination equally often."""
    for cols in itertools.combinations(range(arr.shape[1]), strength):
        counts = {}
        for row in arr[:, cols]:
            counts[tuple(row)] = counts.get(tuple(row), 0) + 1
        if len(counts) != 3**strength or len(set(counts.values())) != 1:
            return False
    return True


def test_arrays_are_orthogonal():
    assert l9().shape == (9, 4) and _balanced(l9(), 2)
    assert l27().shape == (27, 4) and _balanced(l27(), 3)
    assert len({tuple(r) for r in l27()}) == 27


def test_design_rows_are_valid_costs_at_their_levels():
    for cand in design(27):
        c = cand.cost
        vals = dict(zip(FACTORS, (c.rho_c, c.f_max, c.d_thr, c.rho_time), strict=True))
        for f, lev in zip(FACTORS, cand.levels, strict=True):
            assert vals[f] == pytest.approx(LEVELS[f][lev])
        assert c.rho_t == pytest.approx(c.rho_time + c.rho_c * c.f_max)  # cost.py (b)
    assert len(design(5)) == 5
    with pytest.raises(InvalidInputError, match="budget"):
        design(1)
    for name, table in LEVEL_SETS.items():  # a table's fixed shape holds for all its rows
        for cand in design(27, table):
            assert (cand.cost.k, cand.cost.top_band) == (table["k"], table["top_band"]), name


def test_sight_trades_exposure_against_its_own_time_weight_whatever_the_wall_scale():
    # cost.cover_cost: SIGHT at SIGHT_RHO_T, BOTH's w_seen scaled with rho_t, so that an expected
    # detection weighs the same seconds of flight (w_seen / rho_t) at any wall-weight scale
    for base in (CoverCost(), HELD_STUDY_WALL):
        sight = cover_cost(CoverMode.SIGHT, base=base)  # with rho_c 0 only these enter (c)
        assert (sight.rho_c, sight.rho_time, sight.w_seen) == (0.0, SIGHT_RHO_T, W_SEEN)
        both = cover_cost(CoverMode.BOTH, base=base)
        assert both.w_seen / both.rho_t == pytest.approx(W_SEEN / SIGHT_RHO_T)
        assert (both.rho_c, both.rho_t, both.k) == (base.rho_c, base.rho_t, base.k)
        assert cover_cost(CoverMode.WALL, base=base) == base
    # at the default's scale both modes are what they were (the base's rho_t, W_SEEN itself)
    assert CoverCost().rho_t == SIGHT_RHO_T
    assert cover_cost(CoverMode.BOTH) == CoverCost(w_seen=W_SEEN)


def test_neighbours_are_the_finer_grid_round_a_choice_with_its_product_kept():
    c = CoverCost(rho_t=12.25, rho_c=9.0, f_max=1.25, d_thr=1.4)
    got = neighbours(Candidate("x", c), (-0.1, 0.0, 0.2), (-1.5, 0.0, 1.0))
    want = {(round(1.4 + dd, 6), round(1.0 + dr, 6)) for dd in (-0.1, 0.0, 0.2)
            for dr in (0.0, 1.0) if (dd, dr) != (0.0, 0.0)}  # rho_T' -0.5 < 0 left out
    assert {(n.cost.d_thr, n.cost.rho_time) for n in got} == want and len(got) == len(want)
    for n in got:
        assert (n.cost.rho_c, n.cost.f_max, n.cost.k) == (9.0, 1.25, 1.0)
        assert n.cost.rho_t == pytest.approx(n.cost.rho_time + 9.0 * 1.25)  # cost.py (b)
        assert n.levels is None  # not an array row: main effects leave it out


def test_pareto_against_brute_force():
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 5, 40).astype(float), rng.integers(0, 5, 40).astype(float)
    want = [not any(x[j] <= x[i] and y[j] >= y[i] and (x[j], y[j]) != (x[i], y[i])
                    for j in range(40)) for i in range(40)]
    np.testing.assert_array_equal(pareto(x, y), want)


def test_cover_ratio_edges():
    assert cover_ratio(2.0, 1.0) == 2.0
    assert cover_ratio(0.0, 0.0) == 1.0  # as the shortest path
    assert cover_ratio(1.0, 0.0) == float("inf")


def _figures(scene):
    """Cover seconds and time to goal of the previous and the study's weights and of the
    shortest path (the same baseline for both: rho_c = 0 at the previous rho_t)."""
    prob = make_problem(scene.world, scene.start, scene.goal, scene.spec.kind.value)
    out = {}
    for name, cost in (("base", PREVIOUS.baseline()), ("previous", PREVIOUS),
                       ("study", RECOMMENDED_WALL), ("held", HELD_STUDY_WALL)):
        res = plan(prob.omap, prob.start, prob.goal, PlannerConfig(cost=cost))
        assert res.ok, (scene.name, name, res.message)
        out[name] = (cover_time(res.trajectory, prob.omap.distance_at, 1.0)[0],
                     res.trajectory.duration)
    return out


@pytest.fixture(scope="module")
def held_out():
    return {(k, s): _figures(generate(SceneSpec(k, s))) for k in SceneKind for s in HELD_OUT}


def _median_ratio(held_out, name):
    return float(np.median([cover_ratio(f[name][0], f["base"][0]) for f in held_out.values()]))


def test_the_default_is_the_study_choice_read_from_the_sides():
    assert CoverCost() == RECOMMENDED_WALL and CoverCost().sides_only


@pytest.mark.xfail(strict=True, reason="median cover x 1.76 on held-out seeds: the planner does "
                   "not trade the time doubling needs in rooms and clutter at any weight that "
                   "keeps the cage's goals at the default's scale; the 'held' array's choice "
                   "meets 2 on training, 1.78 here (docs/decisions.md, 'Held-out cover x 2')")
def test_study_weights_double_the_median_cover_on_held_out_seeds(held_out):
    assert _median_ratio(held_out, "study") >= 2.0


def test_a_low_top_keeps_the_cover_plan_above_the_shortest_path_on_clutter(held_out):
    # the metric counts a box's top within 1 m; the side distance alone does not reward it, and
    # the default's plan on clutter_1000 has none of the shortest path's 2.4 s; with the top band
    # (HELD_STUDY_WALL) every held-out clutter plan has at least the shortest path's cover
    ratios = {s: cover_ratio(held_out[(SceneKind.CLUTTER, s)]["held"][0],
                             held_out[(SceneKind.CLUTTER, s)]["base"][0]) for s in HELD_OUT}
    assert min(ratios.values()) >= 1.0, ratios
    assert min(cover_ratio(held_out[(SceneKind.CLUTTER, s)]["study"][0],
                           held_out[(SceneKind.CLUTTER, s)]["base"][0]) for s in HELD_OUT) < 1.0


def test_study_weights_take_more_cover_than_the_previous_on_held_out_seeds(held_out):
    assert _median_ratio(held_out, "study") > _median_ratio(held_out, "previous")


def test_study_weights_take_cover_past_a_wall_1_3_m_away_on_held_out_seeds(held_out):
    for seed in HELD_OUT:
        f = held_out[(SceneKind.LWALL, seed)]
        cover, time_to_goal = f["study"]
        assert cover >= 0.3 * time_to_goal, seed
        assert time_to_goal <= 1.3 * f["base"][1] + 1e-9, seed


def test_previous_weights_missed_the_route_past_a_wall(held_out):
    # the finding: the weights fitted to the shipped scenes plan the straight line
    # 1.3 m from the wall on some of these held-out L-walls, like the shortest path
    missed = [seed for seed in HELD_OUT
              if held_out[(SceneKind.LWALL, seed)]["previous"][0]
              < 0.3 * held_out[(SceneKind.LWALL, seed)]["previous"][1]]
    assert missed


def _summary(margin, route_margin, time_ratio=1.0):
    nan = float("nan")
    return Summary(n_scenes=1, all_ok=True, median_cover_ratio=nan, median_time_ratio=time_ratio,
                   max_time_ratio=nan, lwall_min_fraction=None, lwall_median_fraction=None,
                   lwall_max_time_ratio=None, lwall_median_time_ratio=None,
                   median_exposure_ratio=None, median_plan_s=None, max_plan_s=None,
                   max_expansions=0, margin=margin, route_margin=route_margin)


def test_choice_puts_the_route_targets_and_the_gate_before_the_cover_margin():
    # 0: widest margin but misses the route; 1, 2: meet all but the cover ratio, 2 passes more
    # gate checks; 3: meets everything
    s = [_summary(-0.1, -0.5), _summary(-0.3, 0.2), _summary(-0.4, 0.1), _summary(0.05, 0.05)]
    assert choose(s[:3], [4, 3, 4]) == 2  # gate first among those meeting the route targets
    assert choose(s[:3]) == 1  # no gate: the margin among them
    assert choose(s[:1] + s[3:], [4, 0]) == 1  # meeting all wins whatever the gate
    assert choose(s[:1]) == 0  # none meets the route targets: the widest margin
