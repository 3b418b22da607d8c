"""The seeded scene generator: determinism, free and reachable ends, geometry as asked."""

import numpy as np
import pytest

from common.world import Box
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import PlannerConfig, plan
from guidance.scenarios.generator import (
    SceneKind,
    SceneSpec,
    connected,
    generate,
    scene_set,
)


def _same(a, b):
    wa, wb = a.world, b.world
    assert len(wa.obstacles) == len(wb.obstacles)
    for x, y in zip(wa.obstacles, wb.obstacles, strict=True):
        np.testing.assert_array_equal(x.min, y.min)
        np.testing.assert_array_equal(x.max, y.max)
    np.testing.assert_array_equal(a.start, b.start)
    np.testing.assert_array_equal(a.goal, b.goal)
    for x, y in zip(wa.observers, wb.observers, strict=True):
        np.testing.assert_array_equal(x.position, y.position)


@pytest.mark.parametrize("kind", list(SceneKind))
def test_same_seed_same_scene_other_seed_other_scene(kind):
    a = generate(SceneSpec(kind, 7, observers=2))
    _same(a, generate(SceneSpec(kind, 7, observers=2)))
    b = generate(SceneSpec(kind, 8, observers=2))
    assert not np.allclose(a.start, b.start) or not np.allclose(a.goal, b.goal)


@pytest.mark.parametrize("kind", list(SceneKind))
def test_start_and_goal_are_clear_and_in_the_world(kind):
    for scene in scene_set([kind], range(8)):
        spec = scene.spec
        ends = np.array([scene.start, scene.goal])
        # World.collides: the ball of radius + clearance touches no box (an independent check)
        assert not scene.world.collides(ends, spec.vehicle_radius + spec.min_clearance
                                        - 1e-9).any()
        assert scene.world.in_bounds(ends, spec.vehicle_radius).all()
        np.testing.assert_array_equal(scene.world.start, scene.start)
        np.testing.assert_array_equal(scene.world.goal("goal"), scene.goal)
        # snapped to the planner's 0.5 m rest lattice from the start
        steps = (scene.goal - scene.start) / spec.snap
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)


@pytest.mark.parametrize("kind", list(SceneKind))
def test_the_planner_reaches_every_goal(kind):
    # reachability by the planner itself (the lattice search), not by the generator's fill
    for scene in scene_set([kind], range(4)):
        omap = ObstacleMap.from_world(scene.world, resolution=0.1,
                                      vehicle_radius=scene.spec.vehicle_radius)
        res = plan(omap, scene.start, scene.goal, PlannerConfig().baseline())
        assert res.ok, (scene.name, res.message)


@pytest.mark.parametrize("offset", [0.8, 1.3, 2.0])
def test_lwall_route_runs_parallel_to_a_leg_at_the_offset(offset):
    for seed in range(10):
        scene = generate(SceneSpec(SceneKind.LWALL, seed, route_offset=offset))
        leg = scene.leg
        ext = (leg.max - leg.min)[:2]
        along = int(np.argmax(ext))  # the leg's long axis
        d = scene.goal - scene.start
        assert abs(d[1 - along]) < 1e-9 and abs(d[2]) < 1e-9  # parallel to the leg, level
        lo, hi = sorted([scene.start[along], scene.goal[along]])
        assert lo < leg.min[along] and hi > leg.max[along]  # past the whole leg
        line = scene.start + np.linspace(0, 1, 2001)[:, None] * d
        # the leg's face lies ``offset`` from the route's centre line; the other leg no nearer
        assert leg.distance(line).min() == pytest.approx(offset, abs=1e-9)
        others = [b for b in scene.world.obstacles if b is not leg]
        assert min(b.distance(line).min() for b in others) >= offset - 1e-9
        # the route runs on the L's open side: the straight line hits nothing
        assert not scene.world.collides(line, offset - 1e-6).any()
        assert scene.world.start[2] > -min(b.max[2] - b.min[2] for b in scene.world.obstacles)


def test_room_start_and_goal_are_on_either_side_of_the_door():
    for seed in range(10):
        scene = generate(SceneSpec(SceneKind.ROOM, seed))
        boxes = {b.name: b for b in scene.world.obstacles}
        a, b, lintel = boxes["partition_a"], boxes["partition_b"], boxes["lintel"]
        ax = int(np.argmin((a.max - a.min)[:2]))  # the partition is thin along its axis
        cut = (a.min[ax] + a.max[ax]) / 2
        assert (scene.start[ax] - cut) * (scene.goal[ax] - cut) < 0
        door = b.min[1 - ax] - a.max[1 - ax]
        assert 1.5 - 1e-9 <= door <= 2.2 + 1e-9
        np.testing.assert_allclose([lintel.min[1 - ax], lintel.max[1 - ax]],
                                   [a.max[1 - ax], b.min[1 - ax]])


def test_observers_are_free_and_away_from_the_ends():
    for kind in SceneKind:
        scene = generate(SceneSpec(kind, 3, observers=3))
        assert len(scene.world.observers) == 3
        for ob in scene.world.observers:
            assert not scene.world.collides(ob.position, 0.3).any()
            assert np.linalg.norm(ob.position - scene.start) >= 2.0
            assert np.linalg.norm(ob.position - scene.goal) >= 2.0


def test_flood_fill_sees_a_wall_with_and_without_a_gap():
    bounds = Box("bounds", np.array([0.0, 0.0, -2.0]), np.array([4.0, 3.0, 0.0]))
    a, b = np.array([1.0, 1.5, -1.0]), np.array([3.0, 1.5, -1.0])
    wall = [Box("w", np.array([1.9, 0.0, -2.0]), np.array([2.1, 3.0, 0.0]))]
    assert not connected(wall, bounds, 0.25, a, b)
    gap = [Box("w1", np.array([1.9, 0.0, -2.0]), np.array([2.1, 1.0, 0.0])),
           Box("w2", np.array([1.9, 1.7, -2.0]), np.array([2.1, 3.0, 0.0]))]
    assert connected(gap, bounds, 0.25, a, b)  # a 0.7 m gap passes a 0.25 m ball
    assert not connected(gap, bounds, 0.4, a, b)  # ... but not a 0.4 m one


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(kind=SceneKind.LWALL, seed=-1), "seed"),
        (dict(kind=SceneKind.LWALL, seed=1.5), "seed"),
        (dict(kind="maze", seed=0), "kind"),
        (dict(kind=SceneKind.LWALL, seed=0, route_offset=0.3), "route_offset"),
        (dict(kind=SceneKind.LWALL, seed=0, observers=-1), "observers"),
        (dict(kind=SceneKind.LWALL, seed=0, snap=-0.5), "snap"),
    ],
)
def test_bad_specs_are_named(kw, word):
    with pytest.raises(InvalidInputError, match=word):
        SceneSpec(**kw)
