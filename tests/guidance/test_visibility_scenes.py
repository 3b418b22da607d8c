"""The scenes with observers: the fields' "seen" against exact segment-box geometry (slabs, no
voxels), what each scene is meant to show, and the clutter generator."""

import json
from importlib import resources

import numpy as np
import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.scenarios.clutter import clutter_room, to_json
from guidance.visibility import DetectionModel, Visibility, seen_by

SCENES = ["lwall_watched", "crossfire", "doorway", "clutter_room"]


def segment_hits_box(a, b, lo, hi) -> bool:
    """The closed segment a-b meets the closed box [lo, hi] (slab method)."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for ax in range(3):
        if abs(d[ax]) < 1e-12:
            if a[ax] < lo[ax] or a[ax] > hi[ax]:
                return False
            continue
        ta, tb = sorted(((lo[ax] - a[ax]) / d[ax], (hi[ax] - a[ax]) / d[ax]))
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return False
    return True


def seen_exactly(world, p) -> np.ndarray:
    """(K, N): observer k sees point n (no box on the segment, in range and cone)."""
    los = np.array(
        [
            [
                not any(segment_hits_box(ob.position, q, b.min, b.max) for b in world.obstacles)
                for q in p
            ]
            for ob in world.observers
        ],
        float,
    )
    return seen_by(world.observers, p, los)


@pytest.mark.parametrize("name", SCENES)
def test_fields_see_what_exact_geometry_sees(name):
    world = load_world(name)
    omap = ObstacleMap.from_world(world, vehicle_radius=0.0)
    vis = Visibility.of(omap, world.observers)
    rng = np.random.default_rng(11)
    p = rng.uniform(world.bounds.min + 0.2, world.bounds.max - 0.2, (4000, 3))
    p = p[omap.distance_at(p) > 0.2][:1500]  # off the boxes by two voxels
    exact = seen_exactly(world, p)
    ours = seen_by(world.observers, p, vis.at(p))
    assert exact.any() and not exact.all()
    # measured 0.7 / 0.4 / 3.5 / 2.6 %: with the shadow edges cast exactly the errors left are
    # the voxel map's (boxes rasterised conservatively: the doorway is narrower in voxels)
    assert (ours != exact).mean() <= 0.04


def test_lwall_watched_sentry_sees_the_east_side_not_the_pocket():
    world = load_world("lwall_watched")
    p = np.array([[4.5, 5.3, -1.0], [8.5, 5.3, -1.0], [7.5, 2.5, -1.0], [9.0, 1.0, -1.0]])
    np.testing.assert_array_equal(seen_exactly(world, p)[0], [True, True, False, False])
    omap = ObstacleMap.from_world(world)
    v = Visibility.of(omap, world.observers).at(p)
    np.testing.assert_array_equal(seen_by(world.observers, p, v)[0], [True, True, False, False])


def test_crossfire_south_lane_is_seen_by_both_north_lane_by_neither():
    world = load_world("crossfire")
    p = np.array([[6.0, 1.0, -1.0], [6.0, 4.0, -1.0]])
    np.testing.assert_array_equal(seen_exactly(world, p), [[True, False], [True, False]])


def test_doorway_cone_sees_the_door_not_the_goal():
    world = load_world("doorway")
    door, goal = np.array([6.0, 3.0, -1.5]), world.goal("inner")
    p = np.stack([door, goal, [2.0, 1.0, -1.0]])
    np.testing.assert_array_equal(seen_exactly(world, p)[0], [True, False, False])
    # the goal is in line of sight, only the cone hides it
    ob = world.observers[0]
    assert not any(segment_hits_box(ob.position, goal, b.min, b.max) for b in world.obstacles)
    assert DetectionModel().fov_factor(ob, goal[None])[0] == 0.0


def test_the_shipped_clutter_room_is_what_the_generator_makes(tmp_path):
    shipped = (resources.files("common") / "worlds" / "clutter_room.json").read_text()
    assert shipped == to_json(clutter_room(2, name="clutter_room"))
    path = tmp_path / "room.json"
    path.write_text(to_json(clutter_room(5)))
    assert json.loads(path.read_text()) == clutter_room(5)  # to_json is plain JSON
    assert clutter_room(5) != clutter_room(6)
    world = load_world(path)
    assert len(world.observers) == 4 and len(world.obstacles) == 18
    assert (
        not world.collides(world.start, 0.5)[0]
        and not world.collides(world.goal("far_end"), 0.5)[0]
    )
