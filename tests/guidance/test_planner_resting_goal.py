"""Resting goals (guidance/planner/plan.py): the ACC lattice rests only on a 0.5 m grid anchored
at the start, whose covering radius (0.43 m) exceeds the goal tolerance (0.3 m). From a start
off the goal's grid the search over the goal's own region is exhausted without a plan (shown
here by searching the unsnapped graph); ``plan`` then ends at the nearest free resting point,
at rest, within sqrt(3) dp of the goal. A start on the goal's grid plans exactly as before."""

import numpy as np
import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.planner import PlannerConfig, PlanStatus, plan
from guidance.planner.astar import astar
from guidance.planner.plan import make_graph, resting_goal
from guidance.planner.primitives import make_primitives

WORLD = load_world("lwall_cage")
GOAL = WORLD.goal("hidden")


@pytest.fixture(scope="module")
def omap():
    return ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35,
                                  surface_spacing=0.05)


@pytest.mark.parametrize("offset", [(0.25, 0.25, 0.25), (0.25, 0.0, 0.25)])
def test_a_start_off_the_goals_grid_still_plans_to_rest_near_the_goal(omap, offset):
    cfg = PlannerConfig()
    dp = make_primitives(cfg.control, cfg.limits, cfg.tau, cfg.n_per_axis).dp
    start = WORLD.start + np.array(offset)
    unsnapped = astar(make_graph(omap, start, GOAL, cfg), epsilon=cfg.epsilon,
                      max_expansions=cfg.max_expansions)
    assert unsnapped.status is PlanStatus.NO_PATH  # no state rests in the goal's region
    r = plan(omap, start, GOAL, cfg)
    assert r.status is PlanStatus.OK, r.message
    tr = r.trajectory
    p, v, _ = tr.sample(np.array([tr.duration]))
    end = p[0]
    assert np.linalg.norm(end - GOAL) <= np.sqrt(3) * dp + 1e-9
    assert np.linalg.norm(v[0]) < 1e-9  # at rest
    assert float(omap.clearance(end)[0]) > 0.0
    steps = (end - start) / (2 * dp)  # a resting point of the start's own grid
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    np.testing.assert_allclose(resting_goal(omap, cfg, start, None, GOAL), end, atol=1e-9)


def test_a_start_on_the_goals_grid_keeps_the_goal(omap):
    cfg = PlannerConfig()
    assert np.array_equal(resting_goal(omap, cfg, WORLD.start, None, GOAL), GOAL)
    r = plan(omap, WORLD.start, GOAL, cfg)
    tr = r.trajectory
    np.testing.assert_allclose(tr.sample(np.array([tr.duration]))[0][0], GOAL, atol=1e-9)
