"""The thesis scenarios on the L-wall cage (figures 6.3, 7.1-7.3)."""

from dataclasses import replace

import numpy as np
import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.planner import PlannerConfig, cover_time, make_graph, plan
from guidance.scenarios.window import plan_window_s

WALL_TOP = -1.5  # NED z of the L's top


@pytest.fixture(scope="module")
def cage():
    world = load_world("lwall_cage")
    return world, ObstacleMap.from_world(world, resolution=0.1)


def test_open_goal_keeps_near_the_wall(cage):
    world, omap = cage
    goal = world.goal("open")
    line = world.start + np.linspace(0, 1, 200)[:, None] * (goal - world.start)
    assert not world.collides(line, radius=0.3).any()  # the goal is in plain view
    cover = plan(omap, world.start, goal, PlannerConfig())
    base = plan(omap, world.start, goal, PlannerConfig().baseline())
    assert cover.ok and base.ok
    t_cover, _ = cover_time(cover.trajectory, omap.distance_at, within=1.0)
    t_base, _ = cover_time(base.trajectory, omap.distance_at, within=1.0)
    assert t_cover >= 2.0 * t_base and t_cover >= 1.0
    assert cover.trajectory.duration <= 1.3 * base.trajectory.duration + 1e-9  # issue 12
    # and as the demo measures it: departure to within 0.25 m of the goal (the plans end
    # anywhere within 0.3 m of it and come to rest slowly, so the two ratios differ)
    windows = [plan_window_s(r.trajectory, world.start, goal) for r in (cover, base)]
    assert windows[0] <= 1.3 * windows[1] + 1e-9, windows
    # the detour takes longer but is cheaper in the tactical cost than the baseline's path
    # priced with the cover cost (both paths live on the same lattice)
    assert cover.cost.time >= base.cost.time
    graph = make_graph(omap, world.start, goal, PlannerConfig())
    base_priced = sum(graph.edge_cost(k, i) for k, i in base.search.path[:-1])
    assert cover.cost.total <= base_priced + 1e-9


def test_hidden_goal_is_reached_around_the_wall(cage):
    world, omap = cage
    res = plan(omap, world.start, world.goal("hidden"), PlannerConfig())
    assert res.ok
    p, _, _ = res.trajectory.sample(res.trajectory.times(0.02))
    assert np.all(omap.is_free(p))
    assert p[:, 2].min() > WALL_TOP  # never above the wall's top: around it
    assert np.linalg.norm(p[-1] - world.goal("hidden")) <= 0.3 + 1e-9


def test_the_3d_distance_would_take_the_hidden_goal_over_the_wall(cage):
    """Why the potential reads a wall's sides (cost.py, cover_field.py): with the same weights
    and the thesis's 3D distance, flying over the top counts as cover and the hidden goal is
    planned over the wall; with the side distance (the default) round it."""
    world, omap = cage
    cfg = PlannerConfig()
    assert cfg.cost.sides_only
    tops = {}
    for sides in (True, False):
        res = plan(omap, world.start, world.goal("hidden"),
                   replace(cfg, cost=replace(cfg.cost, sides_only=sides)))
        assert res.ok
        tops[sides] = res.trajectory.sample(res.trajectory.times(0.02))[0][:, 2].min()
    assert tops[True] > WALL_TOP > tops[False]


def test_goal_behind_goes_over_the_wall_when_that_is_cheaper(cage):
    world, omap = cage
    goal = world.goal("behind")
    free = plan(omap, world.start, goal, PlannerConfig())
    capped = plan(omap, world.start, goal, PlannerConfig(box_min=(0.0, 0.0, -1.4)))
    assert free.ok and capped.ok
    zf = free.trajectory.sample(free.trajectory.times(0.02))[0][:, 2]
    zc = capped.trajectory.sample(capped.trajectory.times(0.02))[0][:, 2]
    assert zf.min() < WALL_TOP - omap.vehicle_radius  # over the top
    assert zc.min() >= -1.4 - 1e-9  # the cap holds, so it must go around
    assert free.cost.total < capped.cost.total


def test_plan_from_a_moving_start_keeps_its_velocity(cage):
    world, omap = cage
    v0 = np.array([0.7, -0.35, 0.1])
    res = plan(omap, world.start, world.goal("hidden"), PlannerConfig(), start_v=v0)
    assert res.ok
    p, v, _ = res.trajectory.sample([0.0])
    np.testing.assert_allclose(p[0], world.start)
    np.testing.assert_allclose(v[0], v0)
    pts = res.trajectory.sample(res.trajectory.times(0.02))[0]
    assert np.all(omap.is_free(pts))
